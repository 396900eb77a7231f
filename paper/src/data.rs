//! What `pednav experiment … --json` prints, in display units (°/s, degrees, metres, seconds),
//! built from the core's results.

use crate::convergence::{self, Convergence, MIN_HOLD_S, TOLERANCES_RAD_S, median_ttc};
use crate::heading::{self, Case, Outcome};
use crate::walks::{self, Method, Row, WalkResult, reduction_percent};
use nav::config::GyroBiasInit;
use nav::rotation::Rotation;
use serde::Serialize;

/// The stationary runs' settings.
#[derive(Debug, Clone, Serialize)]
pub struct ConvergenceSetupOut {
    pub duration_s: f64,
    pub seeds: u32,
    pub gyro_bias_deg_s: [f64; 3],
    /// The gyro white noise of the simulated sensor and the filter alike [°/√s].
    pub gyro_noise_deg_rt_s: f64,
    /// The accelerometer white noise, likewise [m/s/√s].
    pub accel_noise_m_s_rt_s: f64,
    pub tolerances_deg_s: [f64; 2],
    pub min_hold_s: f64,
    pub gyro_bias_start: &'static str,
    pub gyro_bias_start_sigma_deg_s: f64,
    pub sample_rate_hz: f64,
}

/// One case of Fig. 4 or 5: the medians over the seeds, and each seed.
#[derive(Debug, Clone, Serialize)]
pub struct TtcOut {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scheme: Option<u8>,
    pub rate_deg_s: f64,
    /// Sweep of a back-and-forth scheme; `null` for continuous rotation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub span_deg: Option<Option<f64>>,
    pub ttc_0_1_s: Option<f64>,
    pub ttc_0_01_s: Option<f64>,
    pub ttc_0_1_s_per_seed: Vec<Option<f64>>,
    pub ttc_0_01_s_per_seed: Vec<Option<f64>>,
    /// From when the filter's own 1σ of the z bias stays below each tolerance (median over
    /// the seeds; it hardly depends on them).
    pub sigma_below_0_1_s: Option<f64>,
    pub sigma_below_0_01_s: Option<f64>,
    pub final_error_deg_s_per_seed: Vec<f64>,
    pub final_sigma_deg_s_per_seed: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RatesOut {
    pub setup: ConvergenceSetupOut,
    pub rates: Vec<TtcOut>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SchemesOut {
    pub setup: ConvergenceSetupOut,
    pub schemes: Vec<TtcOut>,
}

fn deg3(v: [f64; 3]) -> [f64; 3] {
    v.map(f64::to_degrees)
}

fn convergence_setup(s: &convergence::Setup) -> ConvergenceSetupOut {
    let f = convergence::filter(s, Rotation::None);
    ConvergenceSetupOut {
        duration_s: s.duration_s,
        seeds: s.seeds,
        gyro_bias_deg_s: deg3(s.gyro_bias_rad_s),
        // Degrees from radians from degrees: round off the last bits, as `rate_deg_s`.
        gyro_noise_deg_rt_s: (f.filter.gyro_noise.to_degrees() * 1e9).round() / 1e9,
        accel_noise_m_s_rt_s: f.filter.accel_noise,
        tolerances_deg_s: TOLERANCES_RAD_S.map(f64::to_degrees),
        min_hold_s: MIN_HOLD_S,
        gyro_bias_start: "zero",
        gyro_bias_start_sigma_deg_s: f.filter.gyro_bias_calibrated.to_degrees(),
        sample_rate_hz: convergence::simulation(s, Rotation::None, 1).rate_hz,
    }
}

fn ttc_out(runs: &[Convergence], scheme: Option<u8>) -> TtcOut {
    let per = |k: usize| runs.iter().map(|r| r.ttc_s[k]).collect::<Vec<_>>();
    let sigma = |k: usize| median_ttc(&runs.iter().map(|r| r.sigma_below_s[k]).collect::<Vec<_>>());
    let rotation = runs.first().map_or(Rotation::None, |r| r.rotation);
    let span = match rotation {
        Rotation::BackAndForth { span_rad, .. } => Some(span_rad.to_degrees()),
        _ => None,
    };
    TtcOut {
        scheme,
        // Degrees from radians from degrees: round off the last bits (6.000000000000001).
        rate_deg_s: (rotation.rate().unwrap_or(0.0).to_degrees() * 1e9).round() / 1e9,
        span_deg: scheme.map(|_| span),
        ttc_0_1_s: median_ttc(&per(0)),
        ttc_0_01_s: median_ttc(&per(1)),
        ttc_0_1_s_per_seed: per(0),
        ttc_0_01_s_per_seed: per(1),
        sigma_below_0_1_s: sigma(0),
        sigma_below_0_01_s: sigma(1),
        final_error_deg_s_per_seed: runs
            .iter()
            .map(|r| r.final_error_rad_s.to_degrees())
            .collect(),
        final_sigma_deg_s_per_seed: runs
            .iter()
            .map(|r| r.final_sigma_rad_s.to_degrees())
            .collect(),
    }
}

pub fn rates(setup: &convergence::Setup, runs: &[Vec<Convergence>]) -> RatesOut {
    RatesOut {
        setup: convergence_setup(setup),
        rates: runs.iter().map(|r| ttc_out(r, None)).collect(),
    }
}

pub fn schemes(
    setup: &convergence::Setup,
    cases: &[(u8, Rotation)],
    runs: &[Vec<Convergence>],
) -> SchemesOut {
    SchemesOut {
        setup: convergence_setup(setup),
        schemes: cases
            .iter()
            .zip(runs)
            .map(|((n, _), r)| ttc_out(r, Some(*n)))
            .collect(),
    }
}

/// The walks' settings.
#[derive(Debug, Clone, Serialize)]
pub struct WalksSetupOut {
    pub trials: u32,
    pub rounds: u32,
    pub standstill_s: f64,
    pub office_m: [f64; 2],
    pub stride_m: f64,
    pub stance_s: f64,
    pub swing_s: f64,
    pub rimu: &'static str,
    pub gyro_bias_start: &'static str,
    pub smoothing: bool,
}

/// One walk: the keys of `pednav process --json` that Table 1 uses, and the truth beside them.
#[derive(Debug, Clone, Serialize)]
pub struct TrialOut {
    pub trial: u32,
    pub method: &'static str,
    pub seed: u64,
    pub samples: u64,
    pub duration_s: f64,
    pub distance_m: f64,
    pub rpe_m: f64,
    pub rpe_percent: Option<f64>,
    pub mean_hpe_m: f64,
    pub max_hpe_m: f64,
    pub max_pe_north_m: f64,
    pub max_pe_east_m: f64,
    pub steps: u64,
    pub zupt_fraction: f64,
    pub gyro_bias_deg_s: [f64; 3],
    pub gyro_bias_sigma_deg_s: [f64; 3],
    /// The simulated unit's true gyro bias at the end of the walk, and its true distance.
    pub true_gyro_bias_deg_s: [f64; 3],
    pub true_distance_m: f64,
}

/// Table 1's MEAN row for one method.
#[derive(Debug, Clone, Serialize)]
pub struct MeanOut {
    pub duration_s: f64,
    pub distance_m: f64,
    pub max_pe_north_m: f64,
    pub max_pe_east_m: f64,
    pub rpe_m: f64,
    pub rpe_percent: f64,
    pub mean_hpe_m: f64,
    pub max_hpe_m: f64,
    /// The paper's "maximum HPE", √(max PE_N² + max PE_E²) of this row (§4).
    pub paper_max_hpe_m: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct MeansOut {
    pub rimu: MeanOut,
    pub fixed: MeanOut,
}

#[derive(Debug, Clone, Serialize)]
pub struct WalksOut {
    pub setup: WalksSetupOut,
    pub trials: Vec<TrialOut>,
    pub mean: MeansOut,
    /// 1 − mean RIMU max HPE / mean fixed max HPE [%].
    pub max_hpe_reduction_percent: f64,
    /// The same with the paper's maximum HPE of the MEAN rows (its "more than 85 %").
    pub paper_max_hpe_reduction_percent: f64,
    /// Each trial's own reduction of max HPE [%], trial 1 first.
    pub max_hpe_reduction_percent_per_trial: Vec<f64>,
    /// Whether every trial's RIMU walk had the smaller max HPE.
    pub rimu_smaller_max_hpe_in_every_trial: bool,
}

fn trial_out(r: &WalkResult) -> TrialOut {
    TrialOut {
        trial: r.trial,
        method: r.method.name(),
        seed: r.seed,
        samples: r.walk.samples,
        duration_s: r.walk.duration_s,
        distance_m: r.walk.distance_m,
        rpe_m: r.walk.rpe_m,
        rpe_percent: r.walk.rpe_percent,
        mean_hpe_m: r.reference.mean_hpe_m,
        max_hpe_m: r.reference.max_hpe_m,
        max_pe_north_m: r.reference.max_pe_north_m,
        max_pe_east_m: r.reference.max_pe_east_m,
        steps: r.walk.steps,
        zupt_fraction: r.walk.zupt_fraction,
        gyro_bias_deg_s: deg3(r.gyro_bias_rad_s),
        gyro_bias_sigma_deg_s: deg3(r.gyro_bias_sigma_rad_s),
        true_gyro_bias_deg_s: deg3(r.gyro_bias_true_rad_s),
        true_distance_m: r.meta.distance_m,
    }
}

fn mean_out(row: Row) -> MeanOut {
    MeanOut {
        duration_s: row.duration_s,
        distance_m: row.distance_m,
        max_pe_north_m: row.max_pe_north_m,
        max_pe_east_m: row.max_pe_east_m,
        rpe_m: row.rpe_m,
        rpe_percent: row.rpe_percent,
        mean_hpe_m: row.mean_hpe_m,
        max_hpe_m: row.max_hpe_m,
        paper_max_hpe_m: row.paper_max_hpe_m(),
    }
}

pub fn walks(setup: &walks::Setup, results: &[WalkResult]) -> WalksOut {
    let rows = |m: Method| -> Vec<Row> {
        results
            .iter()
            .filter(|r| r.method == m)
            .map(Row::of)
            .collect()
    };
    let (rimu, fixed) = (
        Row::mean(&rows(Method::Rimu)),
        Row::mean(&rows(Method::Fixed)),
    );
    let per_trial: Vec<f64> = (1..=setup.trials)
        .map(|t| {
            let hpe = |m: Method| {
                results
                    .iter()
                    .find(|r| r.trial == t && r.method == m)
                    .map_or(f64::NAN, |r| r.reference.max_hpe_m)
            };
            reduction_percent(hpe(Method::Rimu), hpe(Method::Fixed))
        })
        .collect();
    let sim = walks::simulation(setup, 1, Method::Rimu);
    let cfg = walks::filter(Method::Rimu);
    WalksOut {
        setup: WalksSetupOut {
            trials: setup.trials,
            rounds: setup.rounds,
            standstill_s: setup.standstill_s,
            office_m: [sim.office_length_m, sim.office_width_m],
            stride_m: sim.stride_length_m,
            stance_s: sim.stance_s,
            swing_s: sim.swing_s,
            rimu: "scheme 2: 360° back and forth at 6 °/s",
            gyro_bias_start: "standstill",
            smoothing: cfg.smoothing,
        },
        trials: results.iter().map(trial_out).collect(),
        max_hpe_reduction_percent: reduction_percent(rimu.max_hpe_m, fixed.max_hpe_m),
        paper_max_hpe_reduction_percent: reduction_percent(
            rimu.paper_max_hpe_m(),
            fixed.paper_max_hpe_m(),
        ),
        rimu_smaller_max_hpe_in_every_trial: !per_trial.is_empty()
            && per_trial.iter().all(|r| *r > 0.0),
        max_hpe_reduction_percent_per_trial: per_trial,
        mean: MeansOut {
            rimu: mean_out(rimu),
            fixed: mean_out(fixed),
        },
    }
}

/// One trial of one heading-initialisation case.
#[derive(Debug, Clone, Serialize)]
pub struct HeadingTrialOut {
    pub trial: u32,
    pub start_heading_error_deg: f64,
    pub final_heading_error_deg: f64,
    pub final_position_error_m: f64,
    pub max_hpe_m: f64,
    pub final_z_bias_error_deg_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct HeadingCaseOut {
    pub method: &'static str,
    pub gyro_bias_start: &'static str,
    pub standstill_s: f64,
    pub alignment_s: f64,
    pub mean_abs_start_heading_error_deg: f64,
    pub mean_abs_final_heading_error_deg: f64,
    pub mean_final_position_error_m: f64,
    pub mean_max_hpe_m: f64,
    pub trials: Vec<HeadingTrialOut>,
}

#[derive(Debug, Clone, Serialize)]
pub struct HeadingSetupOut {
    pub trials: u32,
    pub rounds: u32,
    pub zero_start_sigma_deg_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct HeadingOut {
    pub setup: HeadingSetupOut,
    pub cases: Vec<HeadingCaseOut>,
}

pub fn bias_start_name(b: GyroBiasInit) -> &'static str {
    match b {
        GyroBiasInit::Zero => "zero",
        GyroBiasInit::Standstill => "standstill",
    }
}

pub fn heading(setup: &walks::Setup, cases: &[Case], outcomes: &[Outcome]) -> HeadingOut {
    let per_case = setup.trials as usize;
    let mean = |v: &[HeadingTrialOut], f: fn(&HeadingTrialOut) -> f64| {
        v.iter().map(f).sum::<f64>() / v.len().max(1) as f64
    };
    let cases = cases
        .iter()
        .zip(outcomes.chunks(per_case.max(1)))
        .map(|(c, os)| {
            let trials: Vec<HeadingTrialOut> = os
                .iter()
                .map(|o| HeadingTrialOut {
                    trial: o.trial,
                    start_heading_error_deg: o.start_heading_error_rad.to_degrees(),
                    final_heading_error_deg: o.final_heading_error_rad.to_degrees(),
                    final_position_error_m: o.final_position_error_m,
                    max_hpe_m: o.max_hpe_m,
                    final_z_bias_error_deg_s: o.final_z_bias_error_rad_s.to_degrees(),
                })
                .collect();
            HeadingCaseOut {
                method: c.method.name(),
                gyro_bias_start: bias_start_name(c.bias_start),
                standstill_s: c.standstill_s,
                alignment_s: c.alignment_s,
                mean_abs_start_heading_error_deg: mean(&trials, |t| {
                    t.start_heading_error_deg.abs()
                }),
                mean_abs_final_heading_error_deg: mean(&trials, |t| {
                    t.final_heading_error_deg.abs()
                }),
                mean_final_position_error_m: mean(&trials, |t| t.final_position_error_m),
                mean_max_hpe_m: mean(&trials, |t| t.max_hpe_m),
                trials,
            }
        })
        .collect();
    HeadingOut {
        setup: HeadingSetupOut {
            trials: setup.trials,
            rounds: setup.rounds,
            zero_start_sigma_deg_s: heading::ZERO_START_SIGMA_RAD_S.to_degrees(),
        },
        cases,
    }
}
