//! Adapters from `lbic-sim` to the runtime's seams (what the CLI does too).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use lbic_arm::PressureLimits;
use lbic_control::presets::set_a;
use lbic_runtime::{InverseModelFeedforward, TimedMeasurement};
use lbic_sim::arm::ArmSim;
use lbic_sim::ballworld::{BallWorldParams, ContactBallWorld, SimulatedBall, simulate_ball};

/// The simulated ball number `index` under `seed` as a runtime ball world.
pub fn ball_world(seed: u64, index: u64) -> ContactBallWorld {
    let ball = simulate_ball(&BallWorldParams::default(), seed, index, None).unwrap();
    ContactBallWorld::of_simulated(&ball).unwrap()
}

/// The vision samples of the simulated ball number `index` under `seed` (those
/// [`ball_world`] delivers), with the times they become available.
pub fn measurements(seed: u64, index: u64) -> Vec<TimedMeasurement> {
    timed(&simulate_ball(&BallWorldParams::default(), seed, index, None).unwrap())
}

fn timed(ball: &SimulatedBall) -> Vec<TimedMeasurement> {
    ball.measurements
        .iter()
        .map(|s| TimedMeasurement::from_seconds(s.t_s, s.available_s, s.p_m))
        .collect()
}

/// The default simulated arm with `seed`.
pub fn arm(seed: u64) -> ArmSim {
    ArmSim::with_seed(seed).unwrap()
}

/// The inverse of set A as feedforward.
pub fn inverse_ff() -> Box<InverseModelFeedforward> {
    Box::new(
        InverseModelFeedforward::new(&set_a()[..3], &PressureLimits::default(), "inverse-set-a")
            .unwrap(),
    )
}
