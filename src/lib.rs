//! pednav: the positioning service around the pure navigation crate [`nav`].
//!
//! This library holds what touches the outside world around the file formats (the [`ingest`]
//! crate, re-exported): the processing job ([`process`]) and its file output ([`output`]), the
//! simulator's file writer ([`simulate`]), the command line ([`cli`]) and the HTTP service:
//! storage ([`store`]), the job queue ([`jobs`]), the routes ([`api`]), WGS84 coordinates
//! ([`geo`]) and [`serve`], which `main` and the tests both call. `main.rs` only wires these
//! together.

#![forbid(unsafe_code)]

pub mod api;
pub mod cli;
pub mod clock;
pub mod evaluate;
pub mod geo;
pub use ingest;
pub mod jobs;
pub mod label;
pub mod limits;
pub mod live;
pub mod output;
pub mod process;
pub mod readiness;
pub mod replay;
pub mod revocation;
pub mod server;
pub mod settings;
pub mod simulate;
pub mod store;
pub mod telemetry;
pub mod web;

pub use nav;
pub use server::{Config, serve};
