//! Stride-wise fixed-interval smoothing, for batch processing.
//!
//! The forward filter learns at each stance what the velocity error was during the swing
//! before it, but the estimates of that swing have already gone out. The smoother holds the
//! samples of one segment (up to the end of a stance) and, when the segment ends, runs the
//! Rauch–Tung–Striebel smoother backwards over it in the modified Bryson–Frazier form
//! (Bierman, *Factorization Methods for Discrete Sequential Estimation*, 1977, §X), which
//! needs no matrix inverse:
//!
//! ```text
//! λ̃_k = Hᵀ S_k⁻¹ y_k + (I − K_k H)ᵀ λ_k     at an update (λ̃_k = λ_k otherwise)
//! δx_k = P_k⁻ λ̃_k                            smoothed error, about the prior nominal state
//! λ_{k−1} = Φ_{k−1}ᵀ λ̃_k
//! ```
//!
//! starting from `λ = 0` after the segment's last sample. Information from later segments is
//! not used (each segment is smoothed on its own), which keeps memory bounded by one segment,
//! capped at [`MAX_SEGMENT`] samples. Live tracking does not smooth: its track is the forward
//! filter's.

use crate::attitude::exp;
use crate::ekf::{Cov, Ekf, State, idx};
use crate::mechanization::StepTerms;
use crate::pipeline::Estimate;
use nalgebra::{SMatrix, UnitQuaternion, Vector3};

/// Most samples held for one segment (10 s at 200 Hz); a longer segment is smoothed in parts.
pub const MAX_SEGMENT: usize = 2048;

/// One update as the backward pass needs it: the gains and weighted innovations of its three
/// scalar updates, and the block `H` measures (see [`crate::ekf::Update`]).
pub(crate) type Applied = (SMatrix<f64, 15, 3>, Vector3<f64>, usize);

/// What the forward filter knew at one sample, for the backward pass.
#[derive(Debug, Clone)]
pub(crate) struct Record {
    /// The forward estimate (after this sample's update); the smoother rewrites its state.
    pub est: Estimate,
    /// The nominal state before this sample's update.
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub q: UnitQuaternion<f64>,
    pub accel_bias: Vector3<f64>,
    pub gyro_bias: Vector3<f64>,
    /// `P` before this sample's update.
    pub p_prior: Cov,
    /// The step from the previous sample into this one.
    pub transition: Option<(StepTerms, f64)>,
    /// The updates at this sample in the order made (a ZUPT, a zero-angular-rate update).
    pub updates: [Option<Applied>; 2],
}

#[derive(Debug, Clone, Default)]
pub(crate) struct Smoother {
    buf: Vec<Record>,
}

impl Smoother {
    pub fn push(&mut self, r: Record) {
        self.buf.push(r);
    }

    pub fn is_full(&self) -> bool {
        self.buf.len() >= MAX_SEGMENT
    }

    /// Smooth the segment held, hand its estimates out in time order, and start a new one.
    pub fn flush(&mut self, mut emit: impl FnMut(&Estimate)) {
        use idx::*;
        let mut lambda = State::zeros();
        for r in self.buf.iter_mut().rev() {
            let mut lt = lambda;
            // Updates at one sample are steps with no time between them: undone last first.
            for (k, s_inv_y, block) in r.updates.iter().rev().flatten() {
                // Hᵀ S⁻¹ y + (I − K H)ᵀ λ, H the identity on the three states from `block`.
                lt = Ekf::update_transpose(k, s_inv_y, *block, &lt);
            }
            let dx = r.p_prior * lt;
            r.est.p = r.p + dx.fixed_rows::<3>(P);
            r.est.v = r.v + dx.fixed_rows::<3>(V);
            let dth: Vector3<f64> = dx.fixed_rows::<3>(TH).into_owned();
            r.est.q = UnitQuaternion::new_normalize((exp(&dth) * r.q).into_inner());
            r.est.accel_bias = r.accel_bias + dx.fixed_rows::<3>(BA);
            r.est.gyro_bias = r.gyro_bias + dx.fixed_rows::<3>(BG);
            lambda = match &r.transition {
                Some((terms, dt)) => Ekf::transition_transpose(terms, *dt, &lt),
                None => State::zeros(),
            };
        }
        for r in &self.buf {
            emit(&r.est);
        }
        self.buf.clear();
    }
}
