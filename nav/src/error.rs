//! The one error type of the navigation core.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// The walk never stood still long enough to align, anywhere in the span searched.
    #[error(
        "no standstill to align on: the sensor never stood still for {min_s} s between t = {from_s:.3} s and t = {to_s:.3} s"
    )]
    NoStandstill { min_s: f64, from_s: f64, to_s: f64 },
    /// A sample the pipeline cannot use (non-finite, time not increasing).
    #[error("sample {index} (t = {t}): {reason}")]
    BadSample { index: u64, t: f64, reason: String },
    /// A setting out of its range.
    #[error("invalid setting {name}: {reason}")]
    Config { name: &'static str, reason: String },
    /// The filter's innovation covariance could not be inverted.
    #[error("Kalman update failed at t = {t}: innovation covariance is singular")]
    Singular { t: f64 },
    /// The solution left the numbers (a sensor far outside its range, or settings that make
    /// the filter unstable).
    #[error("the solution diverged at t = {t}: {what} is no longer finite")]
    Diverged { t: f64, what: &'static str },
    /// Nothing to compute a result from.
    #[error("no samples")]
    Empty,
}
