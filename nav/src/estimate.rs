//! What the pipeline gives out: the estimate at each sample, footfalls and stances (they go to
//! a [`Sink`](crate::sink::Sink)). Its own module so that the pipeline and the smoother, which
//! both produce estimates, depend on it rather than on each other.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// The estimate at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub t: f64,
    /// Position [m], NED from the start.
    pub p: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v: Vector3<f64>,
    /// Attitude `q_nb`.
    pub q: UnitQuaternion<f64>,
    /// The detector's decision for this sample.
    pub stationary: bool,
    /// The detector's noise-scaled statistic (stance below the threshold).
    pub zupt_statistic: f64,
    /// Footfalls so far (the initial standstill is the first).
    pub steps: u64,
    /// Accelerometer bias estimate [m/s²] and its 1σ, sensor frame.
    pub accel_bias: Vector3<f64>,
    pub accel_bias_sigma: Vector3<f64>,
    /// Gyro bias estimate [rad/s] and its 1σ, sensor frame.
    pub gyro_bias: Vector3<f64>,
    pub gyro_bias_sigma: Vector3<f64>,
}

/// One footfall: the foot came to rest here.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Footfall {
    /// Counts from 0 (the initial standstill).
    pub index: u64,
    /// When the stance began [s].
    pub t: f64,
    /// Where the foot rests, once the stance has lasted `min_stance_s` [m, NED].
    pub position: [f64; 3],
}

/// A stance interval, reported when it ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stance {
    pub start: f64,
    pub end: f64,
}
