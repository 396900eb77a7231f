//! Strapdown mechanization in the local NED frame (the nominal state the error-state filter
//! corrects).
//!
//! The walk covers metres, so a flat local frame is exact enough: transport rate and the change
//! of gravity with position are far below the sensor noise. Earth rate is optional (it is about
//! 0.004 °/s, a fifth of the GX3-25's bias).

use crate::attitude::{exp, renormalize, skew};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The navigation solution: position and velocity in NED, attitude `q_nb`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub q: UnitQuaternion<f64>,
}

/// What a mechanization step hands the filter for its transition matrix.
#[derive(Debug, Clone, Copy)]
pub struct StepTerms {
    /// Specific force in the navigation frame, `C_b^n f_b` (paper Eq. 1's `C_b^n f^b`).
    pub f_n: Vector3<f64>,
    /// `C_b^n` over the step (mid-interval attitude).
    pub c_nb: Matrix3<f64>,
}

/// The constant parts of the mechanization.
#[derive(Debug, Clone, Copy)]
pub struct Mechanization {
    /// Gravity in NED [m/s²].
    pub g_n: Vector3<f64>,
    /// Earth rate in NED [rad/s], or zero when it is not modelled.
    pub w_ie_n: Vector3<f64>,
}

impl Mechanization {
    /// Advance `s` over `dt` with the bias-corrected specific force averaged over the interval
    /// and the rotation vector `phi` of the sensor over it (see [`rotation_increment`]).
    ///
    /// Attitude: `q ← exp(−ω_ie^n dt) ⊗ q ⊗ exp(φ)`; velocity with the mid-interval
    /// attitude, `v ← v + (C_b^n f_b + g − 2 ω_ie × v) dt`; position by the trapezoid rule.
    #[inline]
    pub fn step(
        &self,
        s: &mut NavState,
        f_b: &Vector3<f64>,
        phi: &Vector3<f64>,
        dt: f64,
    ) -> StepTerms {
        let half = exp(&(phi * 0.5));
        let q_mid = s.q * half;
        let mut q_new = q_mid * half;
        if self.w_ie_n != Vector3::zeros() {
            q_new = exp(&(-self.w_ie_n * dt)) * q_new;
        }
        let c_nb = *q_mid.to_rotation_matrix().matrix();
        let f_n = c_nb * f_b;
        let coriolis = 2.0 * skew(&self.w_ie_n) * s.v;
        let v_new = s.v + (f_n + self.g_n - coriolis) * dt;
        s.p += (s.v + v_new) * (0.5 * dt);
        s.v = v_new;
        // Renormalise against round-off creep over millions of steps.
        s.q = renormalize(q_new.into_inner());
        StepTerms { f_n, c_nb }
    }
}

/// The rotation vector over an interval `dt` whose end samples read `w0` and `w1`, for a rate
/// that varies linearly between them: `φ = (ω₀ + ω₁) dt / 2 + (ω₀ × ω₁) dt² / 12`. The second
/// term is the coning correction (the Bortz equation to second order); a foot turns at up to
/// 10 rad/s at toe-off, where leaving it out costs a measurable heading drift.
#[inline]
pub fn rotation_increment(w0: &Vector3<f64>, w1: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    (w0 + w1) * (0.5 * dt) + w0.cross(w1) * (dt * dt / 12.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::level;

    fn mech() -> Mechanization {
        Mechanization {
            g_n: Vector3::new(0.0, 0.0, 9.81),
            w_ie_n: Vector3::zeros(),
        }
    }

    #[test]
    fn a_still_imu_stays_put() {
        let f_b = Vector3::new(0.3, -1.2, 9.7);
        let f_b = f_b * (9.81 / f_b.norm());
        let q = level(&f_b, 0.4).unwrap();
        let mut s = NavState {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q,
        };
        let m = mech();
        for _ in 0..200 * 600 {
            m.step(&mut s, &f_b, &Vector3::zeros(), 0.005);
        }
        assert!(s.p.norm() < 1e-6, "drifted {:?}", s.p);
        assert!(s.q.angle_to(&q) < 1e-12);
    }

    #[test]
    fn a_constant_rate_gives_the_closed_form_attitude() {
        let w = Vector3::new(0.4, -1.1, 2.3);
        let mut s = NavState {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
        };
        let m = mech();
        let dt = 0.0025;
        let n = 4000;
        for _ in 0..n {
            m.step(&mut s, &Vector3::zeros(), &(w * dt), dt);
        }
        let want = UnitQuaternion::from_scaled_axis(w * (dt * n as f64));
        assert!(s.q.angle_to(&want) < 1e-9, "{}", s.q.angle_to(&want));
    }

    #[test]
    fn free_fall_follows_the_parabola() {
        // Zero specific force: the sensor falls with g.
        let mut s = NavState {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
        };
        let m = mech();
        for _ in 0..1000 {
            m.step(&mut s, &Vector3::zeros(), &Vector3::zeros(), 0.001);
        }
        assert!((s.p.z - 0.5 * 9.81).abs() < 1e-9);
        assert!((s.v.z - 9.81).abs() < 1e-9);
    }
}
