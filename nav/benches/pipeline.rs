//! Throughput of the navigation core: samples per second through the whole streaming pipeline
//! (detector, strapdown, 15-state prediction, ZUPT updates, footfall bookkeeping), on one core,
//! for a fixed IMU, a rotating one, and with the batch smoother on.
//! The target (issue 17) is ≥ 3,000,000 samples/s for `fixed`. Run with `cargo bench -p nav`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nav::config::Config;
use nav::imu::ImuSample;
use nav::pipeline::{Estimate, Pipeline, Sink};
use nav::rotation::Rotation;
use nav::sim::{SimConfig, Simulator};
use std::hint::black_box;

/// Keeps the last estimate so the work cannot be optimised away.
#[derive(Default)]
struct Last(f64);

impl Sink for Last {
    fn estimate(&mut self, e: &Estimate) {
        self.0 += e.p.x;
    }
}

fn walk(rotation: Rotation) -> Vec<ImuSample> {
    let cfg = SimConfig {
        rounds: 2,
        rotation,
        ..SimConfig::default()
    };
    Simulator::new(cfg)
        .expect("valid simulation")
        .map(|s| s.imu)
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("pipeline");
    let scheme2 = Rotation::scheme(2, 6f64.to_radians()).expect("scheme 2");
    for (name, rotation, cfg_rotation, smoothing) in [
        ("fixed", Rotation::None, Rotation::Auto, false),
        ("scheme2_6dps", scheme2, scheme2, false),
        ("fixed_smoothed", Rotation::None, Rotation::Auto, true),
    ] {
        let samples = walk(rotation);
        group.throughput(Throughput::Elements(samples.len() as u64));
        group.bench_function(name, |b| {
            b.iter(|| {
                let cfg = Config {
                    rotation: cfg_rotation,
                    smoothing,
                    ..Config::default()
                };
                let mut p = Pipeline::new(cfg).expect("valid config");
                let mut sink = Last::default();
                p.push_slice(black_box(&samples), &mut sink)
                    .expect("walk runs");
                p.finish(&mut sink).expect("walk ends");
                black_box(sink.0)
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
