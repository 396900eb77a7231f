//! The integration tests, in one binary: one link instead of one per file (the test build
//! is most of a fresh clone's test time on two cores).

mod biases;
mod cli;
mod common;
mod evaluate;
mod experiment;
mod export;
mod first_hour;
mod harden;
mod ingest_columns;
mod ingest_layouts;
mod ingest_multi;
mod ingest_props;
mod ingest_real;
mod ingest_sensorconnect;
mod live;
mod live_checks;
mod live_end;
mod live_spec;
mod real_walks;
mod service_bad_input;
mod service_binary;
mod service_keys;
mod service_openapi;
mod service_queue;
mod service_restart;
mod service_sessions;
mod service_uploads;
mod settings_stored;
mod store;
mod web;
