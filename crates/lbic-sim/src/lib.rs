//! The simulated world of `lbic`: the PAM arm as a physical system (the default
//! plant) and the ball, table, launcher and vision system.

pub mod arm;
pub mod ballworld;
