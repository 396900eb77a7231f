//! What the pipeline gives out: the estimate at each sample, footfalls and stances, and the
//! [`Sink`] they go to. Its own module so that the pipeline and the smoother, which both
//! produce estimates, depend on it rather than on each other.

use crate::align::Alignment;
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

/// Where the pipeline's output goes. Every method has a no-op default.
pub trait Sink {
    fn aligned(&mut self, _alignment: &Alignment) {}
    fn estimate(&mut self, _estimate: &Estimate) {}
    fn footfall(&mut self, _footfall: &Footfall) {}
    fn stance(&mut self, _stance: &Stance) {}
}

impl Sink for () {}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn aligned(&mut self, a: &Alignment) {
        (**self).aligned(a);
    }
    fn estimate(&mut self, e: &Estimate) {
        (**self).estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        (**self).footfall(f);
    }
    fn stance(&mut self, s: &Stance) {
        (**self).stance(s);
    }
}

/// An output that may be switched off.
impl<S: Sink> Sink for Option<S> {
    fn aligned(&mut self, a: &Alignment) {
        if let Some(s) = self {
            s.aligned(a);
        }
    }
    fn estimate(&mut self, e: &Estimate) {
        if let Some(s) = self {
            s.estimate(e);
        }
    }
    fn footfall(&mut self, f: &Footfall) {
        if let Some(s) = self {
            s.footfall(f);
        }
    }
    fn stance(&mut self, st: &Stance) {
        if let Some(s) = self {
            s.stance(st);
        }
    }
}

/// A sink that fans out to two.
impl<A: Sink, B: Sink> Sink for (A, B) {
    fn aligned(&mut self, a: &Alignment) {
        self.0.aligned(a);
        self.1.aligned(a);
    }
    fn estimate(&mut self, e: &Estimate) {
        self.0.estimate(e);
        self.1.estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        self.0.footfall(f);
        self.1.footfall(f);
    }
    fn stance(&mut self, s: &Stance) {
        self.0.stance(s);
        self.1.stance(s);
    }
}
