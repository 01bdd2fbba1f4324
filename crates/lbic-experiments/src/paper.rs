//! The paper's reported figures, in one named place: Ma, Büchler, Schölkopf and Muehlebach,
//! "Reinforcement learning with model-based feedforward inputs for robotic table tennis",
//! Autonomous Robots (2023). The reports set our numbers beside these.

/// Consecutive interceptions in the paper's online experiment.
pub const INTERCEPTED: &str = "60 / 60";
/// Returns onto the opponent's half ("100 % on 107 balls").
pub const RETURNED: &str = "107 / 107";
/// Returns of the feedback-policy RL baseline (Büchler et al.), as the paper quotes it.
pub const RL_BASELINE_RETURN_RATE: &str = "96 %";
/// The eq. (8) tracking error in the interception rounds (Fig. 9), m ("about 0.07 m").
pub const ROUND_TRACKING_ERROR_M: f64 = 0.07;
/// LBIC's eq. (8) error on the references, train and validation alike: under this, m.
pub const LBIC_ERROR_BOUND_M: f64 = 0.02;
/// Robot time of system identification + ILC (Fig. 10), hours.
pub const ROBOT_TIME_H: &str = "1.5-2";
/// Robot time of the feedback-policy RL baseline (Fig. 10), hours.
pub const RL_BASELINE_ROBOT_TIME_H: f64 = 14.0;
/// ILC trials per reference.
pub const ILC_TRIALS: usize = 30;
/// References of the labelled data set: 30 training, 13 validation.
pub const REFERENCES: usize = 43;
/// Interception trials of the report (the paper's 107 consecutive returns).
pub const TRIALS: u64 = 107;
