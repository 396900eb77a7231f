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
//! starting from `λ = 0` after the segment's last sample.
//!
//! `P_k⁻` is not kept for every sample (225 numbers, most of a sample's record): only for the
//! segment's first. From there `δx` is carried forward. With `P_{k+1}⁻ = Φ_k P_k⁺ Φ_kᵀ + Q_k`,
//! `P_k⁻ λ̃_k = K_k y_k + P_k⁺ λ_k` (because `P_k⁻ (I − K_k H)ᵀ = P_k⁺` for the optimal gain,
//! which the filter's update makes) and `λ_k = Φ_kᵀ λ̃_{k+1}`:
//!
//! ```text
//! δx_{k+1} = P_{k+1}⁻ λ̃_{k+1} = Φ_k P_k⁺ λ_k + Q_k λ̃_{k+1} = Φ_k (δx_k − K_k y_k) + Q_k λ̃_{k+1}
//! ```
//!
//! (`K_k y_k` the correction the forward filter made at `k`, all its updates together; the
//! same identity holds for each of the sequential scalar updates in turn). This is the same
//! smoother, exactly in exact arithmetic; it costs `Φ x` and `Q x` a sample (`Q` diagonal
//! but where deferred steps end) instead of a 15×15 product, and a record a third the size.
//! `Q_k` is the noise the filter added to `P` at `k + 1`, as it reports it
//! ([`Ekf::take_noise`]): a step's `Q dt`, none while the filter defers a swing's steps, and
//! their carried noise where it propagates them together ([`Ekf::defer`]); the identity holds
//! for the filter as run either way.
//!
//! Information from later segments is not used (each segment is smoothed on its own), which
//! keeps memory bounded by one segment, capped at [`MAX_SEGMENT`] samples. Live tracking does
//! not smooth: its track is the forward filter's.

use crate::attitude::{exp, renormalize};
use crate::ekf::{Added, Cov, Ekf, State, Update, idx};
use crate::estimate::Estimate;
use crate::mechanization::StepTerms;
use crate::sink::Sink;
use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};
use std::ops::AddAssign;

/// Most samples held for one segment (10 s at 200 Hz); a longer segment is smoothed in parts.
pub const MAX_SEGMENT: usize = 2048;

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
    /// `P` before this sample's update, where [`Smoother::needs_prior_cov`] asks for it.
    pub p_prior: Option<Box<Cov>>,
    /// The step from the previous sample into this one.
    pub transition: Option<(StepTerms, f64)>,
    /// The process noise the filter added to `P` at this sample: a step's, several deferred
    /// steps', or none while a step is deferred (see [`Ekf::defer`]).
    pub noise: Added,
    /// Attitude noise the step added besides the process noise (a clipped gyro's), NED.
    pub extra_att: Option<Matrix3<f64>>,
}

/// A record as held, 368 bytes where it was 696: its updates and their summed
/// correction are kept apart (most samples have none), and of the forward estimate only what
/// the smoother does not rewrite (the last sample's, which it hands out as it stands, is kept
/// whole in [`Segment::last`]). The filter's thread writes one a sample into memory the cache
/// has mostly lost since the segment was last used, so its size is that thread's time
/// (`memmove` was 15 % of it at 700 bytes).
#[derive(Debug, Clone)]
struct Held {
    t: f64,
    stationary: bool,
    /// How many of [`Segment::updates`] are this sample's (the next ones after the previous
    /// sample's); if any, the next of [`Segment::corrections`] is theirs too.
    updates: u8,
    zupt_statistic: f64,
    steps: u64,
    accel_bias_sigma: Vector3<f64>,
    gyro_bias_sigma: Vector3<f64>,
    /// The nominal state before this sample's update.
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    accel_bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
    transition: Option<(StepTerms, f64)>,
    noise: Added,
    /// Rare (a clipped gyro's), so boxed.
    extra_att: Option<Box<Matrix3<f64>>>,
}

// Kept small on purpose (see `Held`): a field added here is paid for at every sample.
const _: () = assert!(std::mem::size_of::<Held>() <= 368);

/// One scalar-update triple as the backward pass needs it: the gains, the weighted
/// innovations, and the first state measured (see [`Update`]).
type Applied = (SMatrix<f64, 15, 3>, Vector3<f64>, usize);

/// One segment of the forward pass, held for the backward one: the samples up to the end of a
/// stance, with what the smoother needs of each. The pipeline hands it to its sink's
/// [`Sink::segment`](crate::sink::Sink::segment) when the segment ends; [`Segment::smooth`]
/// turns it into the segment's estimates, on whichever thread the sink chooses.
#[derive(Debug, Clone, Default)]
pub struct Segment {
    buf: Vec<Held>,
    updates: Vec<Applied>,
    /// `K y`: every update's correction at a sample, summed, for each sample with updates.
    corrections: Vec<State>,
    /// The forward estimate of the last sample held.
    last: Option<Estimate>,
    /// `P⁻` at the records that restart the forward pass (the segment's first), by index.
    covs: Vec<(usize, Box<Cov>)>,
    /// `λ̃` of each record, from the backward pass (kept to save its allocation).
    lambdas: Vec<State>,
}

/// The forward side of the smoother: it fills a [`Segment`] and hands it on.
#[derive(Debug, Clone, Default)]
pub(crate) struct Smoother {
    seg: Segment,
}

impl Smoother {
    /// Whether the next record must carry `P⁻`: it starts a segment, or it has no step from
    /// a previous sample to carry the smoothed error forward over.
    pub fn needs_prior_cov(&self, has_transition: bool) -> bool {
        self.seg.buf.is_empty() || !has_transition
    }

    /// Hold a record and the updates made at its sample, in the order made (a ZUPT, a
    /// zero-angular-rate update). The updates are lent, not moved in with the record: half a
    /// kilobyte each, and most samples have one or none.
    pub fn push(&mut self, r: Record, updates: &[Option<Update>; 2]) {
        let seg = &mut self.seg;
        let mut correction = State::zeros();
        let mut count = 0;
        for u in updates.iter().flatten() {
            correction += u.dx;
            seg.updates.push((u.k, u.s_inv_y, u.block));
            count += 1;
        }
        if count > 0 {
            seg.corrections.push(correction);
        }
        if let Some(p) = r.p_prior {
            seg.covs.push((seg.buf.len(), p));
        }
        let e = &r.est;
        seg.buf.push(Held {
            t: e.t,
            stationary: e.stationary,
            updates: count,
            zupt_statistic: e.zupt_statistic,
            steps: e.steps,
            accel_bias_sigma: e.accel_bias_sigma,
            gyro_bias_sigma: e.gyro_bias_sigma,
            p: r.p,
            v: r.v,
            q: r.q,
            accel_bias: r.accel_bias,
            gyro_bias: r.gyro_bias,
            transition: r.transition,
            noise: r.noise,
            extra_att: r.extra_att.map(Box::new),
        });
        seg.last = Some(r.est);
    }

    /// End the segment held: hand it to `sink`, and start the next one.
    pub fn flush(&mut self, sink: &mut impl Sink) {
        if self.seg.buf.is_empty() {
            return;
        }
        sink.segment(&mut self.seg);
        // Whatever the sink left in its place (its own smoothed segment back, for the
        // allocations), the next segment starts empty.
        self.seg.clear();
    }
}

impl Segment {
    /// Samples held.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Drop the samples held, unsmoothed.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.updates.clear();
        self.corrections.clear();
        self.covs.clear();
        self.last = None;
    }

    /// Smooth the segment, hand its estimates to `emit` in time order, and leave it empty
    /// (its allocations kept for another segment).
    pub fn smooth(&mut self, mut emit: impl FnMut(&Estimate)) {
        use idx::*;
        // Backward: λ̃ of every record.
        self.lambdas.clear();
        let mut lambda = State::zeros();
        let mut next_update = self.updates.len();
        for r in self.buf.iter().rev() {
            let mut lt = lambda;
            // Updates at one sample are steps with no time between them: undone last first.
            let first = next_update - usize::from(r.updates);
            for (k, s_inv_y, block) in self.updates[first..next_update].iter().rev() {
                // Hᵀ S⁻¹ y + (I − K H)ᵀ λ, H the identity on the three states from `block`.
                lt = Ekf::update_transpose(k, s_inv_y, *block, &lt);
            }
            next_update = first;
            self.lambdas.push(lt);
            lambda = match &r.transition {
                Some((terms, dt)) => Ekf::transition_transpose(terms, *dt, &lt),
                None => State::zeros(),
            };
        }
        self.lambdas.reverse();
        // Forward: δx_k, from P⁻ where held, else carried over the step (see the module doc).
        let mut covs = self.covs.iter().peekable();
        let mut after = State::zeros(); // δx_{k−1} − K_{k−1} y_{k−1}
        // The segment's last record is its forward estimate as it stands: with λ = 0 after
        // it, δx = P⁻ Hᵀ S⁻¹ y = K y, the forward filter's own correction. Carried forward,
        // it would come out a few units in the last place off, and the walk's final
        // estimates (what the metrics report) would not be the track's last row.
        let smoothed = self.buf.len().saturating_sub(1);
        let mut corrections = self.corrections.iter();
        for (i, (r, lt)) in self.buf[..smoothed].iter().zip(&self.lambdas).enumerate() {
            let dx = match (covs.next_if(|(at, _)| *at == i), &r.transition) {
                (Some((_, p)), _) => **p * lt,
                (None, Some((terms, dt))) => {
                    let mut dx = Ekf::transition(terms, *dt, &after) + r.noise.times(lt);
                    if let Some(m) = &r.extra_att {
                        let add = **m * lt.fixed_rows::<3>(TH);
                        dx.fixed_rows_mut::<3>(TH).add_assign(&add);
                    }
                    dx
                }
                // `needs_prior_cov` asks for `P⁻` here: not reached.
                (None, None) => State::zeros(),
            };
            after = dx;
            if r.updates > 0
                && let Some(c) = corrections.next()
            {
                after -= c;
            }
            let dth: Vector3<f64> = dx.fixed_rows::<3>(TH).into_owned();
            emit(&Estimate {
                t: r.t,
                p: r.p + dx.fixed_rows::<3>(P),
                v: r.v + dx.fixed_rows::<3>(V),
                q: renormalize((exp(&dth) * r.q).into_inner()),
                stationary: r.stationary,
                zupt_statistic: r.zupt_statistic,
                steps: r.steps,
                accel_bias: r.accel_bias + dx.fixed_rows::<3>(BA),
                accel_bias_sigma: r.accel_bias_sigma,
                gyro_bias: r.gyro_bias + dx.fixed_rows::<3>(BG),
                gyro_bias_sigma: r.gyro_bias_sigma,
            });
        }
        if let Some(last) = &self.last {
            emit(last);
        }
        self.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ekf::ProcessNoise;

    /// The forward carry of `δx` from the segment's one `P⁻` gives what `P_k⁻ λ̃_k` with every
    /// sample's own `P⁻` gives (the form it replaces), over a segment of swing and stance
    /// steps with ZUPTs, zero-angular-rate updates and clipped-gyro attitude noise. The swings
    /// are deferred as the pipeline defers them (`Ekf::defer`), so `P_k⁻` there is what the
    /// filter's model makes it, `Φ P Φᵀ` a step and the noise where the filter added it,
    /// carried densely here; where the filter propagates `P` itself (before each update), the
    /// two must agree.
    #[test]
    fn the_forward_carry_equals_every_samples_own_covariance() {
        let q = ProcessNoise {
            vel: 1e-3,
            att: 1e-6,
            accel_bias: 1e-8,
            gyro_bias: 1e-10,
        };
        let mut p0 = Cov::zeros();
        for i in 0..15 {
            p0[(i, i)] = [1e-6, 1e-4, 1e-4, 1e-3, 1e-7][i / 3];
        }
        let mut ekf = Ekf::new(p0, q, 0.01);
        let mut sm = Smoother::default();
        let mut priors = Vec::new();
        let mut virt = p0;
        let dense = |f: &dyn Fn(&State) -> State| {
            Cov::from_columns(&std::array::from_fn::<_, 15, _>(|j| f(&State::ith(j, 1.0))))
        };
        let mut records = Vec::new();
        let dt = 0.005;
        let est = Estimate {
            t: 0.0,
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            stationary: false,
            zupt_statistic: 0.0,
            steps: 0,
            accel_bias: Vector3::zeros(),
            accel_bias_sigma: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
            gyro_bias_sigma: Vector3::zeros(),
        };
        for k in 0..400 {
            let x = k as f64 * 0.05;
            let terms = StepTerms {
                f_n: Vector3::new(3.0 * x.sin(), 2.0 * (1.3 * x).cos(), -9.8 + x.cos()),
                c_nb: *nalgebra::Rotation3::from_euler_angles(0.3 * x, -0.2, 0.7 * x.sin())
                    .matrix(),
            };
            let transition = (k > 0).then_some((terms, dt));
            let mut extra_att = None;
            // Stances of 30 samples every 100, a zero-angular-rate update in some.
            let stance = k % 100 >= 70;
            if k > 0 {
                if stance {
                    ekf.predict(&terms, dt);
                } else {
                    ekf.defer(&terms, dt);
                }
                if k % 37 == 5 {
                    let m = Matrix3::from_diagonal(&Vector3::new(2e-5, 7e-5, 1e-6));
                    let m = terms.c_nb * m * terms.c_nb.transpose();
                    let mut th = ekf.p_mut().fixed_view_mut::<3, 3>(idx::TH, idx::TH);
                    th += m;
                    extra_att = Some(m);
                }
            }
            let p_prior = sm
                .needs_prior_cov(transition.is_some())
                .then(|| Box::new(*ekf.p()));
            let settled = (stance || p_prior.is_some()).then(|| *ekf.p());
            let mut updates = [None, None];
            if stance {
                let v = Vector3::new(0.01 * x.sin(), -0.02, 0.005 * x.cos());
                updates[0] = Some(*ekf.zupt_weighted(&v, 1.0 + (k % 3) as f64, 0.0).unwrap());
                if k % 10 == 0 {
                    let y = Vector3::new(1e-4, -2e-4, 5e-5);
                    updates[1] = Some(*ekf.zaru(&y, &Vector3::repeat(1e-6), 0.0).unwrap());
                }
            }
            let noise = ekf.take_noise();
            if k > 0 {
                let phi = dense(&|x| Ekf::transition(&terms, dt, x));
                virt = phi * virt * phi.transpose() + dense(&|x| noise.times(x));
                if let Some(m) = extra_att {
                    let mut th = virt.fixed_view_mut::<3, 3>(idx::TH, idx::TH);
                    th += m;
                }
            }
            if let Some(p) = settled {
                let scale = p.abs().max();
                assert!(
                    (p - virt).abs().max() < 1e-12 * scale,
                    "sample {k}: the filter's P⁻ is the model's"
                );
            }
            priors.push(virt);
            if stance {
                virt = *ekf.p();
            }
            // The forward estimate is the prior nominal state (zero here) plus the updates'
            // corrections: what the smoother hands out as it stands at a segment's end.
            let mut est = est;
            for u in updates.iter().flatten() {
                est.p += u.dx.fixed_rows::<3>(idx::P);
            }
            let r = Record {
                est,
                p: Vector3::zeros(),
                v: Vector3::zeros(),
                q: UnitQuaternion::identity(),
                accel_bias: Vector3::zeros(),
                gyro_bias: Vector3::zeros(),
                p_prior,
                transition,
                noise,
                extra_att,
            };
            records.push((r.clone(), updates));
            sm.push(r, &updates);
        }
        assert_eq!(sm.seg.covs.len(), 1, "one P⁻ held for the segment");
        let mut got = Vec::new();
        sm.seg.smooth(|e| got.push(e.p));
        // The form replaced: δx_k = P_k⁻ λ̃_k, every sample's P⁻ held.
        let mut want = vec![Vector3::zeros(); records.len()];
        let mut lambda = State::zeros();
        for (k, (r, updates)) in records.iter().enumerate().rev() {
            let mut lt = lambda;
            for u in updates.iter().rev().flatten() {
                lt = Ekf::update_transpose(&u.k, &u.s_inv_y, u.block, &lt);
            }
            want[k] = (priors[k] * lt).fixed_rows::<3>(idx::P).into_owned();
            lambda = match &r.transition {
                Some((terms, dt)) => Ekf::transition_transpose(terms, *dt, &lt),
                None => State::zeros(),
            };
        }
        let scale = want.iter().map(|w| w.norm()).fold(0.0, f64::max);
        assert!(scale > 1e-6, "the smoother moves the track: {scale}");
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g - w).norm() < 1e-9 * scale, "sample {k}: {g:?} vs {w:?}");
        }
    }
}
