-- The gyro bias estimates over each walk with their 1σ (jobs::run::BiasSeries as JSON), for
-- the page's plot. NULL for results stored before this column: reprocessing fills it.
ALTER TABLE results ADD COLUMN biases TEXT;
