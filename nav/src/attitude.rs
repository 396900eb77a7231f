//! Attitude helpers: quaternion steps, skew matrices and levelling from gravity.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// The skew-symmetric matrix `[v×]`, so that `[v×] w = v × w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `q` scaled back to unit length, for a product of unit quaternions that round-off has moved
/// a few units in the last place off it: one Newton step for `1/|q|`,
/// `q (3 − |q|²)/2`, which for `|q|² = 1 + δ` leaves `|q| = 1 − 3δ²/8`: unit to within the
/// product's own round-off for any `|δ|` round-off gives (a test holds it to 2 ulp), without
/// the square root and division of a normalization (their latency was a quarter of the
/// filter's correction in `perf`, and each sample's attitude waits on it). Anything further
/// off unit is normalized in full.
#[inline]
pub fn renormalize(q: Quaternion<f64>) -> UnitQuaternion<f64> {
    let n2 = q.norm_squared();
    if (n2 - 1.0).abs() < 1e-6 {
        UnitQuaternion::new_unchecked(q * (1.5 - 0.5 * n2))
    } else {
        UnitQuaternion::new_normalize(q)
    }
}

/// `1/(2n)!`, n = 0…7: the cosine's Taylor coefficients in `h²` (see [`exp`]).
const COS_TERMS: [f64; 8] = [
    1.0,
    1.0 / 2.0,
    1.0 / 24.0,
    1.0 / 720.0,
    1.0 / 40_320.0,
    1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    1.0 / 87_178_291_200.0,
];

/// `1/(2n+1)!`, n = 0…7: `sin h / h`'s.
const SIN_TERMS: [f64; 8] = [
    1.0,
    1.0 / 6.0,
    1.0 / 120.0,
    1.0 / 5_040.0,
    1.0 / 362_880.0,
    1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    1.0 / 1_307_674_368_000.0,
];

/// The rotation by the rotation vector `phi` (axis times angle), exact for any angle.
///
/// `q = (cos h, sin h · φ/|φ|)` with the half angle `h = |φ|/2`. A sample's turn is a few
/// hundredths of a radian (10 rad/s at 200 Hz is 0.05), so below one radian the two are
/// summed as their Taylor series in `h²`, which needs no square root, division or call to
/// `sin_cos` (callgrind: about 140 instructions each, two or three a sample). The first term
/// left out is below 10⁻¹⁸ of the result at `|φ| = 1` (`h^16/16!` for the cosine,
/// `h^15/15!` over `h` for the sine), under half a unit in the last place.
#[inline]
pub fn exp(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let t2 = phi.norm_squared();
    if t2 >= 1.0 || t2.is_nan() {
        return UnitQuaternion::from_scaled_axis(*phi);
    }
    // cos h = Σ xⁿ/(2n)! and sin h/h = Σ xⁿ/(2n+1)! with x = −h², n = 0…7, summed in
    // Estrin's order (pairs, then pairs of pairs) rather than nested (Horner): the same terms
    // in three dependent levels of a multiply and an add, not seven. Each sample's attitude
    // waits on this (the step's turn, and in a stance the correction's): the bench's walk
    // took 0.95 of the time before (`examples/tput`, 24 paired runs).
    let x = -0.25 * t2;
    let x2 = x * x;
    let x4 = x2 * x2;
    let estrin = |a: [f64; 8]| {
        let p01 = a[0] + a[1] * x;
        let p23 = a[2] + a[3] * x;
        let p45 = a[4] + a[5] * x;
        let p67 = a[6] + a[7] * x;
        (p01 + p23 * x2) + (p45 + p67 * x2) * x4
    };
    let c = estrin(COS_TERMS);
    let s = estrin(SIN_TERMS);
    let s = 0.5 * s;
    UnitQuaternion::new_unchecked(Quaternion::new(c, s * phi.x, s * phi.y, s * phi.z))
}

/// Attitude `q_nb` of a sensor at rest that measures specific force `f_b`, with the heading of
/// its x axis set to `heading` [rad] from north (or, if x is within 30° of the vertical, the
/// heading of its y axis minus 90°, so any axis may be the vertical one).
///
/// At rest `C_b^n f_b = [0, 0, −|f|]` (specific force points up), which fixes roll and pitch;
/// heading is a free choice without a magnetometer (field note 7).
pub fn level(f_b: &Vector3<f64>, heading: f64) -> Option<UnitQuaternion<f64>> {
    let up_n = Vector3::new(0.0, 0.0, -1.0);
    let f = f_b.try_normalize(1e-9)?;
    // rotation_between returns None only for opposite vectors; handle that case explicitly.
    let tilt = UnitQuaternion::rotation_between(&f, &up_n).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let x_n = tilt * Vector3::x();
    let yaw = if x_n.xy().norm() > 0.5 {
        x_n.y.atan2(x_n.x)
    } else {
        let y_n = tilt * Vector3::y();
        y_n.y.atan2(y_n.x) - std::f64::consts::FRAC_PI_2
    };
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading - yaw);
    Some(turn * tilt)
}

/// Heading of the sensor x axis (or y axis minus 90°, as in [`level`]) for attitude `q`.
pub fn heading(q: &UnitQuaternion<f64>) -> f64 {
    let x_n = q * Vector3::x();
    if x_n.xy().norm() > 0.5 {
        x_n.y.atan2(x_n.x)
    } else {
        let y_n = q * Vector3::y();
        y_n.y.atan2(y_n.x) - std::f64::consts::FRAC_PI_2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const TIGHT: f64 = 1e-12; // pure floating-point round-off

    proptest! {
        /// A product of unit quaternions, renormalized, is unit to within two units in the
        /// last place, and the same rotation as the full normalization gives.
        #[test]
        fn renormalizing_a_product_keeps_it_unit(
            a in proptest::array::uniform3(-3.0..3.0f64),
            b in proptest::array::uniform3(-0.1..0.1f64),
        ) {
            let p = UnitQuaternion::from_scaled_axis(Vector3::from(a))
                * UnitQuaternion::from_scaled_axis(Vector3::from(b));
            let q = renormalize(p.into_inner());
            prop_assert!((q.norm() - 1.0).abs() <= 2.0 * f64::EPSILON, "{}", q.norm() - 1.0);
            let full = UnitQuaternion::new_normalize(p.into_inner());
            prop_assert!((q.coords - full.coords).norm() <= 4.0 * f64::EPSILON);
        }
    }

    /// A quaternion far off unit length is normalized in full.
    #[test]
    fn renormalizing_far_off_unit_normalizes() {
        let q = renormalize(Quaternion::new(2.0, 0.0, 0.0, 0.0));
        assert_eq!(q.into_inner(), Quaternion::new(1.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = Vector3::new(1.0, -2.0, 0.5);
        let b = Vector3::new(0.3, 0.7, -1.1);
        assert!((skew(&a) * b - a.cross(&b)).norm() < TIGHT);
    }

    #[test]
    fn levelling_works_for_any_vertical_axis() {
        let g = 9.81;
        for f_b in [
            Vector3::new(0.0, 0.0, g),
            Vector3::new(0.0, 0.0, -g),
            Vector3::new(g, 0.0, 0.0),
            Vector3::new(0.0, -g, 0.0),
            Vector3::new(-2.78, 0.30, -9.35),
        ] {
            for heading_deg in [0.0, 30.0, -135.0] {
                let h = f64::to_radians(heading_deg);
                let q = level(&f_b, h).unwrap();
                let f_n = q * f_b;
                assert!(
                    (f_n - Vector3::new(0.0, 0.0, -f_b.norm())).norm() < 1e-9,
                    "{f_b:?}"
                );
                let dh = (heading(&q) - h + 3.0 * std::f64::consts::PI)
                    .rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                assert!(dh.abs() < 1e-9, "{f_b:?} {heading_deg}: {dh}");
            }
        }
        assert!(level(&Vector3::zeros(), 0.0).is_none());
    }

    proptest! {
        /// The series equals nalgebra's `sin_cos` form to round-off below one radian, and
        /// the form itself is used above.
        #[test]
        fn exp_is_the_closed_form(x in -1.2..1.2f64, y in -1.2..1.2f64, z in -1.2..1.2f64, scale in prop_oneof![Just(1.0), Just(1e-3), Just(1e-9)]) {
            let phi = Vector3::new(x, y, z) * scale;
            let got = exp(&phi);
            let want = UnitQuaternion::from_scaled_axis(phi);
            prop_assert!((got.coords - want.coords).amax() <= 4.0 * f64::EPSILON, "{} {}", got.coords, want.coords);
        }

        #[test]
        fn exp_gives_unit_quaternions_that_round_trip(x in -10.0..10.0f64, y in -10.0..10.0f64, z in -10.0..10.0f64) {
            let phi = Vector3::new(x, y, z);
            let q = exp(&phi);
            prop_assert!((q.norm() - 1.0).abs() < 1e-12);
            // The rotation vector comes back modulo 2π.
            let back = q.scaled_axis();
            let rotated = exp(&back);
            prop_assert!(q.angle_to(&rotated) < 1e-9);
        }
    }
}
