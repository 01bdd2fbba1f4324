//! Robot description of the 4-DoF PAM arm of the paper (Pamy): geometry, forward
//! and inverse kinematics, the cylinder frame used by the planner, joint ranges,
//! muscle pressure limits and the pressure-difference mapping.
//!
//! # Frames and angles
//! World frame W (the lab's): z up, shoulder at (0, 0, 1.21) m, the table's long
//! axis along y (the ball flies towards -y, the opponent is at +y). Shoulder frame S:
//! origin at the shoulder, axes parallel to W's, so q0 = 0 points along +x_W (across
//! the table) and positive q0 turns towards +y_W (towards the net). This is what the
//! robot_ball_2022 logs show: the ball position at each recorded hit minus the FK of the
//! logged joint angles puts the shoulder at (-0.03, 0.02) m in x, y with a 3 cm spread
//! over 48 hits, and the racket moves towards +y at the hit with dq0 > 0 (a frame with
//! q0 = 0 along +y scatters the implied shoulder by 8-13 cm). Angles q1 (shoulder pitch) and q2 (elbow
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
pub mod fastmath;
pub mod geometry;
pub mod limits;
pub mod pressure;
pub mod racket;
pub mod scene;

pub use cylinder::Kin3;
pub use error::ArmError;
pub use geometry::ArmGeometry;
pub use lbic_core::NUM_DOFS;
pub use limits::JointLimits;
pub use pressure::PressureLimits;
pub use racket::Racket;
pub use scene::{ArmScene, DEFAULT_RACKET_ROLL_RAD};

/// Rest posture (absolute joint angles, rad): end effector 0.5224 m from the
/// vertical shoulder axis and 0.5443 m above the shoulder.
pub const REST_Q_RAD: [f64; NUM_DOFS] = [0.0, 0.514884, 0.513349, 0.0];
