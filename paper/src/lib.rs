//! The paper's experiments, run in-process on the simulator through the one [`Pipeline`].
//!
//! Each experiment is a list of independent cases (one simulated recording and one filter
//! setting each) and a function that runs one case; the caller decides how to run them (the
//! `pednav experiment` command runs them on every core) and how to show them. Nothing here
//! reads a file or a clock.
//!
//! - [`convergence`]: a stationary IMU on a turning platform, the z-gyro bias estimate
//!   against time and its time to converge (paper §3.2–3.3, Figs. 4 and 5);
//! - [`walks`]: the office walks, turning and fixed, with the paper's Table 1 metrics against
//!   the simulated truth (§4, Table 1, Figs. 6 and 7);
//! - [`heading`]: how the alignment and the start of the gyro bias set the heading at the
//!   start of the walk (§4, the heading-initialisation discussion).
//!
//! Every setting the paper does not publish is a named constant or field with its reason;
//! `docs/paper-reproduction.md` lists them with the results.

pub mod args;
pub mod command;
pub mod convergence;
mod data;
pub mod heading;
pub mod report;
pub mod svg;
pub mod walks;

pub use data::{HeadingOut, RatesOut, SchemesOut, WalksOut};

use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};

use nav::config::Config;
use nav::error::Error;
use nav::pipeline::{Estimate, Footfall, Pipeline, Sink};
use nav::sim::{SimConfig, SimSample, Simulator};

pub(crate) const DEG: f64 = std::f64::consts::PI / 180.0;

/// What an experiment's sink sees: each estimate with the simulated truth of the same sample.
pub(crate) trait TruthSink {
    fn estimate(&mut self, e: &Estimate, truth: &SimSample);
    fn footfall(&mut self, _f: &Footfall) {}
}

/// Pairs the pipeline's estimates with the truth. The pipeline gives exactly one estimate per
/// sample, in order, but late (the detector's half window, the replayed standstill), so the
/// truth waits in a queue: at most the alignment's buffer, `max_alignment_s` of samples.
struct Paired<'a, S> {
    queue: VecDeque<SimSample>,
    inner: &'a mut S,
}

impl<S: TruthSink> Sink for Paired<'_, S> {
    fn estimate(&mut self, e: &Estimate) {
        while let Some(truth) = self.queue.pop_front() {
            if truth.imu.t == e.t {
                self.inner.estimate(e, &truth);
                return;
            }
        }
    }
    fn footfall(&mut self, f: &Footfall) {
        self.inner.footfall(f);
    }
}

/// The filter settings for a simulated recording: the experiment's own, at the simulation's
/// site, so that gravity and Earth rate agree with the simulated sensor (as `pednav process
/// --latitude-deg --height-m` would be told).
pub(crate) fn at_site(sim: &SimConfig, mut cfg: Config) -> Config {
    cfg.latitude = sim.latitude_rad;
    cfg.height = sim.height_m;
    cfg
}

/// Simulates `sim` and runs the pipeline over it sample by sample, as `pednav process` runs
/// it over the file `pednav simulate` writes, handing every estimate to `sink` with its
/// truth and every estimate to `extra` alone (the metric accumulators of `metrics`).
pub(crate) fn run(
    sim: &SimConfig,
    cfg: Config,
    sink: &mut impl TruthSink,
    extra: &mut impl Sink,
) -> Result<Pipeline, Error> {
    let mut pipeline = Pipeline::new(cfg)?;
    let mut paired = Paired {
        queue: VecDeque::new(),
        inner: sink,
    };
    for s in Simulator::new(sim.clone())? {
        paired.queue.push_back(s);
        pipeline.push(s.imu, &mut (&mut paired, &mut *extra))?;
    }
    pipeline.finish(&mut (&mut paired, &mut *extra))?;
    Ok(pipeline)
}

/// Runs `f` on every job, on as many threads as there are cores, and returns the results in
/// the jobs' order. Jobs are handed out one at a time, so long and short ones balance.
pub fn parallel<J: Sync, R: Send>(jobs: &[J], f: impl Fn(&J) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(jobs.len())
        .max(1);
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, R)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(job) = jobs.get(i) else { break };
                        mine.push((i, f(job)));
                    }
                    mine
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| match w.join() {
                Ok(v) => v,
                Err(panic) => std::panic::resume_unwind(panic),
            })
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_keeps_the_order() {
        let jobs: Vec<u64> = (0..50).collect();
        let out = parallel(&jobs, |&j| j * j);
        assert_eq!(out, jobs.iter().map(|j| j * j).collect::<Vec<_>>());
        assert!(parallel(&[] as &[u8], |_| 0).is_empty());
    }
}
