//! The one error type of the navigation core.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// The walk never stood still long enough to align, anywhere in the span searched.
    #[error(
        "no standstill to align on: the sensor never stood still for {} s between t = {:.3} s and t = {:.3} s",
        Num(*min_s), Num(*from_s), Num(*to_s)
    )]
    NoStandstill { min_s: f64, from_s: f64, to_s: f64 },
    /// A sample the pipeline cannot use (non-finite, time not increasing).
    #[error("sample {index} (t = {}): {reason}", Num(*t))]
    BadSample { index: u64, t: f64, reason: String },
    /// A setting out of its range.
    #[error("invalid setting {name}: {reason}")]
    Config { name: &'static str, reason: String },
    /// The filter's innovation covariance could not be inverted.
    #[error("Kalman update failed at t = {}: innovation covariance is singular", Num(*t))]
    Singular { t: f64 },
    /// The solution left the numbers (a sensor far outside its range, or settings that make
    /// the filter unstable).
    #[error("the solution diverged at t = {}: {what} is no longer finite", Num(*t))]
    Diverged { t: f64, what: &'static str },
    /// Nothing to compute a result from.
    #[error("no samples")]
    Empty,
}

/// A number for a message, compact at any magnitude. Rust prints an `f64` in full positional
/// notation, so `1e308` came out as a 309-digit number; from [`Num::EXPONENT_FROM`] up (and
/// for tiny non-zero values) it is written with an exponent, shortest round-trip digits, as
/// `1e308`. Otherwise it is printed as `{}` or `{:.N}` would print it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl Num {
    /// Magnitudes from which the exponent form is shorter than the positional one.
    pub const EXPONENT_FROM: f64 = 1e15;
    /// Magnitudes below which the exponent form is used (above 0).
    pub const EXPONENT_BELOW: f64 = 1e-6;
}

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && (a >= Self::EXPONENT_FROM || (a > 0.0 && a < Self::EXPONENT_BELOW)) {
            write!(f, "{:e}", self.0)
        } else if let Some(p) = f.precision() {
            write!(f, "{:.*}", p, self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Num;

    #[test]
    fn numbers_print_compactly_at_any_magnitude() {
        assert_eq!(format!("{}", Num(1e308)), "1e308");
        assert_eq!(format!("{:.3}", Num(1e308)), "1e308");
        assert_eq!(format!("{:.3}", Num(-2.5e20)), "-2.5e20");
        assert_eq!(format!("{}", Num(1e-300)), "1e-300");
        assert_eq!(format!("{:.3}", Num(12.34567)), "12.346");
        assert_eq!(format!("{}", Num(0.5)), "0.5");
        assert_eq!(format!("{}", Num(0.0)), "0");
        assert_eq!(format!("{:.3}", Num(1274439406.246974)), "1274439406.247");
        assert_eq!(format!("{}", Num(f64::INFINITY)), "inf");
    }
}
