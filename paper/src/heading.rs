//! The paper's heading-initialisation discussion (§4) made concrete: how long the alignment
//! is, how long the walker then stands before walking, and where the gyro bias estimate
//! starts (zero, or the alignment's average) set the heading error at the start of the walk
//! and the position error at its end, with the platform turning and without.
//!
//! The paper's example: a horizontal alignment of 1 s (heading set by hand), the walk starting
//! after 20 s, the z bias zeroed at the start. Until the filter observes the bias the heading
//! drifts, and what it drifted before the walk is never undone, rotation or not: the
//! rotation makes the *bias* observable (§2.2), not the heading. With the bias started from
//! the alignment's average instead, what drifts is only that average's error. Each case here
//! is that walk: the office walks of [`super::walks`], with the case's standstill first.

use super::walks::{self, Method};
use super::{DEG, TruthSink, at_site, run};
use nav::config::GyroBiasInit;
use nav::error::Error;
use nav::metrics::{RefPoint, ReferenceComparison};
use nav::pipeline::Estimate;
use nav::sim::{SimSample, Simulator};

/// One setting: the standstill before the first step, the part of it the aligner may use,
/// and where the gyro bias starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Case {
    pub method: Method,
    pub bias_start: GyroBiasInit,
    /// Standing still before the first step [s].
    pub standstill_s: f64,
    /// Longest alignment [s] (`Config::max_alignment_s` when shorter than the standstill);
    /// the rest of the standstill is ZUPT-aided navigation.
    pub alignment_s: f64,
}

/// The (standstill, alignment) pairs: the walks' 1 s (§3.1), the paper's example of a 1 s
/// alignment and the walk after 20 s (§4), and the same 20 s all used for alignment.
pub const TIMINGS_S: [(f64, f64); 3] = [(1.0, 1.0), (20.0, 1.0), (20.0, 20.0)];

/// 1σ of a gyro bias started at zero: the GX3-25's ±0.2 °/s (§3.1), an uncalibrated unit.
pub const ZERO_START_SIGMA_RAD_S: f64 = 0.2 * DEG;

/// Every case: both methods, both starts, every timing.
pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    for method in Method::BOTH {
        for bias_start in [GyroBiasInit::Zero, GyroBiasInit::Standstill] {
            for (standstill_s, alignment_s) in TIMINGS_S {
                out.push(Case {
                    method,
                    bias_start,
                    standstill_s,
                    alignment_s,
                });
            }
        }
    }
    out
}

/// What one case gave on one trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub trial: u32,
    /// Estimated minus true heading when the first step starts, and at the end [rad].
    pub start_heading_error_rad: f64,
    pub final_heading_error_rad: f64,
    /// Horizontal distance of the final estimate from the true final position [m].
    pub final_position_error_m: f64,
    pub max_hpe_m: f64,
    /// Final z-gyro bias error [rad/s].
    pub final_z_bias_error_rad_s: f64,
}

struct Watch {
    walk_start: f64,
    start: Option<f64>,
    last: Option<(Estimate, SimSample)>,
}

/// Estimated minus true heading: the down component of the navigation-frame attitude error
/// `δθ` (crate primer: `C_true = (I + [δθ×]) Ĉ`), negated.
fn heading_error(e: &Estimate, s: &SimSample) -> f64 {
    -(s.attitude * e.q.inverse()).scaled_axis().z
}

impl TruthSink for Watch {
    fn estimate(&mut self, e: &Estimate, s: &SimSample) {
        if self.start.is_none() && e.t >= self.walk_start {
            self.start = Some(heading_error(e, s));
        }
        self.last = Some((*e, *s));
    }
}

/// Runs one case on trial `trial` (seed `trial`, the same units as the walks experiment).
pub fn run_case(setup: &walks::Setup, case: &Case, trial: u32) -> Result<Outcome, Error> {
    let walk_setup = walks::Setup {
        standstill_s: case.standstill_s,
        ..setup.clone()
    };
    let sim = walks::simulation(&walk_setup, u64::from(trial), case.method);
    let mut cfg = at_site(&sim, walks::filter(case.method));
    // A cap only when it cuts the standstill short; otherwise the aligner ends at the first
    // step, as it does for `pednav process` (so the 1 s case is the walks experiment's walk).
    if case.alignment_s < case.standstill_s {
        cfg.max_alignment_s = case.alignment_s;
    }
    cfg.filter.gyro_bias_init = case.bias_start;
    cfg.filter.gyro_bias_calibrated = ZERO_START_SIGMA_RAD_S;
    let reference: Vec<RefPoint> = Simulator::new(sim.clone())?
        .map(|s| RefPoint {
            t: s.imu.t,
            north: s.position.x,
            east: s.position.y,
        })
        .collect();
    let mut watch = Watch {
        walk_start: case.standstill_s,
        start: None,
        last: None,
    };
    let mut cmp = ReferenceComparison::new(reference);
    run(&sim, cfg, &mut watch, &mut cmp)?;
    let (e, s) = watch.last.ok_or(Error::Empty)?;
    let refm = cmp.metrics(false).ok_or(Error::Empty)?;
    Ok(Outcome {
        trial,
        start_heading_error_rad: watch.start.unwrap_or(f64::NAN),
        final_heading_error_rad: heading_error(&e, &s),
        final_position_error_m: (e.p - s.position).xy().norm(),
        max_hpe_m: refm.max_hpe_m,
        final_z_bias_error_rad_s: e.gyro_bias.z - s.gyro_bias.z,
    })
}
