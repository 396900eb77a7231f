//! The navigation crate's integration tests, in one binary (one link instead of six).

mod filter_sim;
mod sim_config;
mod sim_errors;
mod sim_strapdown;
mod sim_walk;
mod timing;
