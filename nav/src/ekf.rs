//! The 15-state error-state Kalman filter (paper §2.1–2.2; the phi-angle error model of
//! Eq. 1–2 with the low-cost simplification of Eq. 3).
//!
//! State `δx = x_true − x̂` (see the crate primer): `δp, δv, δθ, δb_a, δb_g`. Continuous-time
//! error dynamics, walking speeds and metre-scale distances (transport rate, Coriolis on the
//! error and `δg` dropped, as Eq. 3 drops them for the attitude):
//!
//! ```text
//! δṗ  = δv
//! δv̇  = −[f_n×] δθ − C_b^n δb_a − C_b^n n_a        (Eq. 1: C_b^n f^b × ε and C_b^n δf^b)
//! δθ̇  = −C_b^n δb_g − C_b^n n_g                     (Eq. 3)
//! δḃ_a = w_a,   δḃ_g = w_g                          (random walks)
//! ```
//!
//! `F` is this system matrix, `Φ = I + F dt` its transition over one sample, `Q` the process
//! noise (diagonal: `C_b^n` is orthogonal and the noises isotropic), `H = [0 I 0 0 0]` the
//! zero-velocity measurement with noise `R = σ_v² I`. Because `C_b^n` turns with the platform,
//! the z-gyro bias enters `δθ̇` through the north and east attitude errors, which the ZUPTs
//! observe (Eq. 4–5): that coupling in `F` is all the rotation needs.
//!
//! Cost per sample is constant; the products below exploit the block structure of `F` and
//! `H`, so a prediction is ~1,000 multiplications instead of two dense 15×15 products.

use crate::attitude::skew;
use crate::error::Error;
use crate::mechanization::StepTerms;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use std::ops::AddAssign;

/// Named index ranges of the state blocks.
pub mod idx {
    pub const P: usize = 0;
    pub const V: usize = 3;
    pub const TH: usize = 6;
    pub const BA: usize = 9;
    pub const BG: usize = 12;
    pub const N: usize = 15;
}

pub type Cov = SMatrix<f64, 15, 15>;
pub type State = SVector<f64, 15>;

/// What a ZUPT did: the error estimate to feed back, and what the smoother needs of it.
#[derive(Debug, Clone, Copy)]
pub struct Update {
    /// `δx̂ = K y`.
    pub dx: State,
    /// The gain `K`.
    pub k: SMatrix<f64, 15, 3>,
    /// `S⁻¹ y`, the innovation weighted by its covariance.
    pub s_inv_y: Vector3<f64>,
    /// The first of the three states measured (`H` is the identity there): `idx::V` for a
    /// ZUPT, `idx::BG` for a zero-angular-rate update.
    pub block: usize,
}

/// Process noise densities (variance per second) on the diagonal of `Q`.
#[derive(Debug, Clone, Copy)]
pub struct ProcessNoise {
    pub vel: f64,
    pub att: f64,
    pub accel_bias: f64,
    pub gyro_bias: f64,
}

#[derive(Debug, Clone)]
pub struct Ekf {
    /// The error covariance `P`.
    pub p: Cov,
    q: ProcessNoise,
    r: f64,
}

impl Ekf {
    pub fn new(p0: Cov, q: ProcessNoise, zupt_sigma: f64) -> Self {
        Self {
            p: p0,
            q,
            r: zupt_sigma * zupt_sigma,
        }
    }

    /// Propagate `P` over one mechanization step: `P ← Φ P Φᵀ + Q dt` with `Φ = I + F dt`.
    ///
    /// Done in place, block by block. `Φ P` changes only the row blocks p, v and θ:
    /// `P_p ← P_p + dt P_v`, `P_v ← P_v + dt (A P_θ + B P_a)`, `P_θ ← P_θ + dt B P_g` with
    /// `A = −[f_n×]` and `B = −C_b^n`; taken in that order each reads only rows not yet
    /// overwritten. `(Φ P) Φᵀ` does the same to the column blocks with `Aᵀ` and `Bᵀ`.
    pub fn predict(&mut self, terms: &StepTerms, dt: f64) {
        use idx::*;
        let a = -skew(&terms.f_n) * dt;
        let b = -terms.c_nb * dt;
        let p = &mut self.p;
        // Row blocks of Φ P.
        let v_rows: SMatrix<f64, 3, 15> = p.fixed_view::<3, 15>(V, 0).into_owned();
        p.fixed_view_mut::<3, 15>(P, 0).add_assign(&(v_rows * dt));
        let th_rows: SMatrix<f64, 3, 15> = p.fixed_view::<3, 15>(TH, 0).into_owned();
        let dv = a * th_rows + b * p.fixed_view::<3, 15>(BA, 0);
        p.fixed_view_mut::<3, 15>(V, 0).add_assign(&dv);
        let dth = b * p.fixed_view::<3, 15>(BG, 0);
        p.fixed_view_mut::<3, 15>(TH, 0).add_assign(&dth);
        // Column blocks of (Φ P) Φᵀ.
        let v_cols: SMatrix<f64, 15, 3> = p.fixed_view::<15, 3>(0, V).into_owned();
        p.fixed_view_mut::<15, 3>(0, P).add_assign(&(v_cols * dt));
        let th_cols: SMatrix<f64, 15, 3> = p.fixed_view::<15, 3>(0, TH).into_owned();
        let dv = th_cols * a.transpose() + p.fixed_view::<15, 3>(0, BA) * b.transpose();
        p.fixed_view_mut::<15, 3>(0, V).add_assign(&dv);
        let dth = p.fixed_view::<15, 3>(0, BG) * b.transpose();
        p.fixed_view_mut::<15, 3>(0, TH).add_assign(&dth);
        for i in 0..3 {
            p[(V + i, V + i)] += self.q.vel * dt;
            p[(TH + i, TH + i)] += self.q.att * dt;
            p[(BA + i, BA + i)] += self.q.accel_bias * dt;
            p[(BG + i, BG + i)] += self.q.gyro_bias * dt;
        }
        symmetrize(p);
    }

    /// Zero-velocity update with the predicted velocity `v`: returns the error estimate `δx̂`
    /// to feed back into the nominal state. Joseph form, so `P` stays symmetric positive
    /// semi-definite whatever the round-off.
    pub fn zupt(&mut self, v: &Vector3<f64>, t: f64) -> Result<State, Error> {
        self.zupt_weighted(v, 1.0, t).map(|u| u.dx)
    }

    /// A zero-velocity update whose noise variance is `scale` (≥ 1) times the configured one.
    pub fn zupt_weighted(&mut self, v: &Vector3<f64>, scale: f64, t: f64) -> Result<Update, Error> {
        // Innovation: measured zero minus predicted velocity, y = 0 − v̂ = H δx + noise.
        self.update_block(idx::V, &-v, &(Matrix3::identity() * (self.r * scale)), t)
    }

    /// A zero-angular-rate update (field note 10): the foot is still, so the gyro's mean
    /// reading less the bias estimate, `y = ω̄ − b̂_g = δb_g + noise`, measures the bias error,
    /// with noise covariance `r` [rad²/s²].
    pub fn zaru(&mut self, y: &Vector3<f64>, r: &Matrix3<f64>, t: f64) -> Result<Update, Error> {
        self.update_block(idx::BG, y, r, t)
    }

    /// The update of a measurement `y = H δx + noise`, `H` the identity on the three states
    /// from `block`, noise covariance `r`.
    fn update_block(
        &mut self,
        block: usize,
        y: &Vector3<f64>,
        r: &Matrix3<f64>,
        t: f64,
    ) -> Result<Update, Error> {
        let pv: SMatrix<f64, 15, 3> = self.p.fixed_view::<15, 3>(0, block).into_owned();
        let s = pv.fixed_view::<3, 3>(block, 0) + r;
        let s_inv = s.try_inverse().ok_or(Error::Singular { t })?;
        let k = pv * s_inv;
        let dx = k * y;
        // Joseph: (I − K H) P (I − K H)ᵀ + K R Kᵀ, with H P = P[block, :] = pvᵀ.
        // X (I − K H)ᵀ + K R Kᵀ = X − (X[:, block] − K R) Kᵀ: the Joseph form with its last
        // two outer products merged (for the optimal gain X[:, block] − K R is zero up to
        // round-off, which is exactly what the Joseph form keeps from corrupting P).
        self.p -= k * pv.transpose();
        let d = self.p.fixed_view::<15, 3>(0, block) - k * r;
        self.p -= d * k.transpose();
        symmetrize(&mut self.p);
        Ok(Update {
            dx,
            k,
            s_inv_y: s_inv * y,
            block,
        })
    }

    /// `Φᵀ λ` for the transition of one mechanization step (`Φ = I + F dt`), without forming
    /// `Φ`: the backward step of the smoother. `Fᵀ λ` has `λ_p` in the v rows, `Aᵀ λ_v` in the θ
    /// rows, `Bᵀ λ_v` in the a rows and `Bᵀ λ_θ` in the g rows (`A = −[f_n×]`, `B = −C_b^n`).
    pub fn transition_transpose(terms: &StepTerms, dt: f64, lambda: &State) -> State {
        use idx::*;
        let at = skew(&terms.f_n) * dt; // Aᵀ dt = [f_n×] dt
        let bt = -terms.c_nb.transpose() * dt;
        let lp = lambda.fixed_rows::<3>(P).into_owned();
        let lv = lambda.fixed_rows::<3>(V).into_owned();
        let lth = lambda.fixed_rows::<3>(TH).into_owned();
        let mut out = *lambda;
        out.fixed_rows_mut::<3>(V).add_assign(&(lp * dt));
        out.fixed_rows_mut::<3>(TH).add_assign(&(at * lv));
        out.fixed_rows_mut::<3>(BA).add_assign(&(bt * lv));
        out.fixed_rows_mut::<3>(BG).add_assign(&(bt * lth));
        out
    }

    /// 1σ of a state block, from the diagonal of `P`.
    pub fn sigma(&self, block: usize) -> Vector3<f64> {
        Vector3::new(
            self.p[(block, block)].max(0.0).sqrt(),
            self.p[(block + 1, block + 1)].max(0.0).sqrt(),
            self.p[(block + 2, block + 2)].max(0.0).sqrt(),
        )
    }
}

/// Average `P` with its transpose in place: round-off must not make it asymmetric. Over the
/// column-major storage as a fixed-size array, so the compiler drops the bounds checks (the
/// whole-matrix `(P + Pᵀ)/2` measured 15 % slower in the pipeline benchmark).
#[inline]
fn symmetrize(p: &mut Cov) {
    const N: usize = idx::N;
    let a: &mut [f64; N * N] = p
        .as_mut_slice()
        .try_into()
        .expect("a 15×15 matrix has 225 entries");
    for j in 0..N {
        for i in 0..j {
            let m = 0.5 * (a[j * N + i] + a[i * N + j]);
            a[j * N + i] = m;
            a[i * N + j] = m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The system matrix `F` written out densely, to check the structured products against.
    fn dense_f(f_n: &Vector3<f64>, c: &Matrix3<f64>) -> Cov {
        use idx::*;
        let mut f = Cov::zeros();
        f.fixed_view_mut::<3, 3>(P, V)
            .copy_from(&Matrix3::identity());
        f.fixed_view_mut::<3, 3>(V, TH).copy_from(&(-skew(f_n)));
        f.fixed_view_mut::<3, 3>(V, BA).copy_from(&(-c));
        f.fixed_view_mut::<3, 3>(TH, BG).copy_from(&(-c));
        f
    }

    fn noise() -> ProcessNoise {
        ProcessNoise {
            vel: 1e-3,
            att: 1e-6,
            accel_bias: 1e-8,
            gyro_bias: 1e-10,
        }
    }

    fn p0() -> Cov {
        let mut p = Cov::zeros();
        for i in 0..15 {
            p[(i, i)] = if i < 6 {
                1e-6
            } else if i < 9 {
                1e-4
            } else if i < 12 {
                1e-2
            } else {
                1e-5
            };
        }
        p
    }

    /// The structured product must equal the dense Φ P Φᵀ + Q dt.
    #[test]
    fn structured_prediction_equals_the_dense_one() {
        use idx::*;
        let f_n = Vector3::new(0.3, -0.2, -9.8);
        let c = *nalgebra::Rotation3::from_euler_angles(0.3, -1.2, 2.0).matrix();
        let dt = 0.005;
        let mut ekf = Ekf::new(p0(), noise(), 0.01);
        // Give P some correlations first.
        ekf.zupt(&Vector3::new(0.01, 0.0, -0.02), 0.0).unwrap();
        let p_before = ekf.p;
        ekf.predict(&StepTerms { f_n, c_nb: c }, dt);
        let f = dense_f(&f_n, &c);
        let phi = Cov::identity() + f * dt;
        let mut want = phi * p_before * phi.transpose();
        let q = noise();
        for i in 0..3 {
            want[(V + i, V + i)] += q.vel * dt;
            want[(TH + i, TH + i)] += q.att * dt;
            want[(BA + i, BA + i)] += q.accel_bias * dt;
            want[(BG + i, BG + i)] += q.gyro_bias * dt;
        }
        assert!(
            (ekf.p - want).norm() < 1e-15 * want.norm().max(1.0),
            "{}",
            (ekf.p - want).norm()
        );
    }

    /// The Joseph update must equal the textbook one for an optimal gain.
    #[test]
    fn joseph_update_matches_the_textbook_form() {
        use idx::*;
        let mut ekf = Ekf::new(p0(), noise(), 0.01);
        ekf.predict(
            &StepTerms {
                f_n: Vector3::new(0.0, 0.0, -9.8),
                c_nb: Matrix3::identity(),
            },
            0.01,
        );
        let p = ekf.p;
        let mut h = SMatrix::<f64, 3, 15>::zeros();
        h.fixed_view_mut::<3, 3>(0, V)
            .copy_from(&Matrix3::identity());
        let s = h * p * h.transpose() + Matrix3::identity() * 1e-4;
        let k = p * h.transpose() * s.try_inverse().unwrap();
        let want = (Cov::identity() - k * h) * p;
        let v = Vector3::new(0.1, -0.05, 0.02);
        let dx = ekf.zupt(&v, 0.0).unwrap();
        assert!((ekf.p - want).norm() < 1e-12);
        assert!((dx - k * (-v)).norm() < 1e-15);
    }

    /// The smoother's backward step equals the dense `Φᵀ λ`.
    #[test]
    fn transition_transpose_equals_the_dense_product() {
        let f_n = Vector3::new(1.3, -0.4, -9.7);
        let c = *nalgebra::Rotation3::from_euler_angles(0.7, 0.2, -2.5).matrix();
        let dt = 0.004;
        let f = dense_f(&f_n, &c);
        let phi = Cov::identity() + f * dt;
        let lambda = State::from_fn(|i, _| (i as f64 * 0.37).sin());
        let got = Ekf::transition_transpose(&StepTerms { f_n, c_nb: c }, dt, &lambda);
        assert!((got - phi.transpose() * lambda).norm() < 1e-14);
    }

    proptest! {
        /// P stays symmetric positive semi-definite over random predictions and updates.
        #[test]
        fn covariance_stays_symmetric_psd(
            steps in proptest::collection::vec((-20.0..20.0f64, -20.0..20.0f64, -20.0..20.0f64, -3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64, any::<bool>()), 1..200)
        ) {
            let mut ekf = Ekf::new(p0(), noise(), 0.01);
            for (fx, fy, fz, r, p, y, update) in steps {
                let c = *nalgebra::Rotation3::from_euler_angles(r, p, y).matrix();
                ekf.predict(&StepTerms { f_n: Vector3::new(fx, fy, fz), c_nb: c }, 0.005);
                if update {
                    ekf.zupt(&(Vector3::new(fx, fy, fz) * 0.01), 0.0).unwrap();
                }
                prop_assert!((ekf.p - ekf.p.transpose()).norm() == 0.0);
                let eig = ekf.p.symmetric_eigenvalues();
                let scale = ekf.p.norm();
                prop_assert!(eig.min() > -1e-12 * scale, "min eigenvalue {}", eig.min());
            }
        }
    }
}
