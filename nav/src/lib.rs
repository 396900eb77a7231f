//! # nav — the pure navigation core of pednav
//!
//! Strapdown mechanization, zero-velocity detection and a 15-state error-state Kalman filter
//! for foot-mounted IMUs that are fixed or turned on a platform about their y axis, after
//! Abdulrahim, Hide, Moore and Hill, *Rotating a MEMS inertial measurement unit for a
//! foot-mounted pedestrian navigation* (2014), "the paper" below. This crate does no I/O and
//! reads no clock: the service, the CLI and the simulator all drive the same [`pipeline`].
//!
//! ## Conventions (written once, here)
//!
//! - **Navigation frame `n`**: local North-East-Down, origin at the start of the walk. Position
//!   is `[north, east, down]` in metres; gravity points along +down.
//! - **Sensor (body) frame `b`**: the IMU's own axes, whatever way it is mounted. Samples are
//!   specific force `f_b` [m/s²] (at rest it points *up*: `C_b^n f_b ≈ [0, 0, -g]`) and angular
//!   rate `ω_ib^b` [rad/s]. The platform of a rotating IMU turns about `b`'s y axis.
//! - **Attitude**: a unit quaternion `q_nb` that maps sensor vectors into the navigation frame,
//!   `v_n = q_nb * v_b`, the paper's `C_b^n`. Nothing relies on Euler angles: the rotating IMU
//!   passes ±90° of pitch twice a turn (field note 5).
//! - **Sensor errors**: a measured value is the truth plus bias plus noise,
//!   `f̃ = f + b_a + n_a`, `ω̃ = ω + b_g + n_g`; the filter subtracts its bias estimates.
//! - **Error state** (`ekf`): `δx = x_true − x̂`, 15 states in this order:
//!   `δp` (0..3, m, NED), `δv` (3..6, m/s, NED), `δθ` (6..9, rad, small rotation in the
//!   navigation frame with `C_true = (I + [δθ×]) Ĉ`, the paper's `ε`), `δb_a` (9..12, m/s²,
//!   sensor frame), `δb_g` (12..15, rad/s, sensor frame). See [`ekf::idx`].
//! - Units inside the crate are SI and radians; degrees and g appear only at the edges.

// Denied, not forbidden: `ekf` calls its AVX2 builds of the covariance loops (see its
// module note), the only unsafe code, where the processor has been checked for AVX2.
#![deny(unsafe_code)]

pub mod align;
pub mod attitude;
pub mod config;
pub mod earth;
pub mod ekf;
pub mod error;
pub mod estimate;
pub mod imu;
pub mod mechanization;
pub mod metrics;
pub mod pipeline;
pub mod rotation;
pub mod sim;
pub mod sink;
pub mod smoother;
pub mod zupt;

pub use error::Error;
pub use imu::ImuSample;
pub use nalgebra;
pub use rotation::Rotation;
