//! The bench's walk (`benches/pipeline.rs`: two rounds of the simulated office loop, a fixed
//! IMU) through the pipeline N times in one process, printing samples per second: a loop to
//! run under callgrind or to alternate with another build's, where criterion's own timing is
//! too long or too noisy to pair.
//!
//! `cargo run --release -p nav --example tput -- [N] [s]` (N passes, 20 by default; `s` with
//! smoothing).

use nav::config::Config;
use nav::imu::ImuSample;
use nav::pipeline::{Estimate, Pipeline, Sink};
use nav::rotation::Rotation;
use nav::sim::{SimConfig, Simulator};
use std::hint::black_box;

/// Keeps a sum of the estimates so the work cannot be optimised away.
#[derive(Default)]
struct Last(f64);

impl Sink for Last {
    fn estimate(&mut self, e: &Estimate) {
        self.0 += e.p.x;
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let passes: usize = match args.next() {
        None => 20,
        Some(n) => n.parse().unwrap_or_else(|_| {
            eprintln!("tput: N must be a count of passes, not {n:?}");
            std::process::exit(2)
        }),
    };
    let smoothing = args.next().is_some_and(|s| s == "s");
    let sim = SimConfig {
        rounds: 2,
        rotation: Rotation::None,
        ..SimConfig::default()
    };
    let samples: Vec<ImuSample> = Simulator::new(sim)
        .expect("valid simulation")
        .map(|s| s.imu)
        .collect();
    let t0 = std::time::Instant::now();
    let mut sum = 0.0;
    for _ in 0..passes {
        let cfg = Config {
            rotation: Rotation::Auto,
            smoothing,
            ..Config::default()
        };
        let mut p = Pipeline::new(cfg).expect("valid config");
        let mut sink = Last::default();
        p.push_slice(black_box(&samples), &mut sink)
            .expect("walk runs");
        p.finish(&mut sink).expect("walk ends");
        sum += black_box(sink.0);
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{:.3} M samples/s ({passes} passes of {}; checksum {sum})",
        (passes * samples.len()) as f64 / secs / 1e6,
        samples.len()
    );
}
