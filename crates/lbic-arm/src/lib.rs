//! Robot description of the 4-DoF PAM arm of the paper (Pamy): geometry, forward
//! and inverse kinematics, the cylinder frame used by the planner, joint ranges,
//! muscle pressure limits and the pressure-difference mapping.
//!
//! # Frames and angles
//! World frame W (the lab's): z up, shoulder at (0, 0, 1.21) m, q0 = 0 pointing
//! along +y towards the table. Shoulder frame S: origin at the shoulder,
//! x_S = +y_W, y_S = -x_W, z_S = +z_W. Angles q1 (shoulder pitch) and q2 (elbow
//! pitch) are measured from the upright arm, positive tilting outwards:
//!
//! r = l1 sin q1 + l2 sin(q1 + q2),
//! p_S = (cos q0 r, sin q0 r, l1 cos q1 + l2 cos(q1 + q2)).
//!
//! The elbow branch is fixed to q2 >= 0 (the elbow above the line from the
//! shoulder to the end effector, the paper's Remark 2), so the map between
//! end-effector position and (q0, q1, q2) is one-to-one.

pub mod cylinder;
mod error;
pub mod geometry;
pub mod limits;
pub mod pressure;
pub mod racket;

pub use cylinder::Kin3;
pub use error::ArmError;
pub use geometry::ArmGeometry;
pub use lbic_core::NUM_DOFS;
pub use limits::JointLimits;
pub use pressure::PressureLimits;
pub use racket::Racket;

/// Rest posture (absolute joint angles, rad): end effector 0.5224 m from the
/// vertical shoulder axis and 0.5443 m above the shoulder.
pub const REST_Q_RAD: [f64; NUM_DOFS] = [0.0, 0.514884, 0.513349, 0.0];
