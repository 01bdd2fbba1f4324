//! Ball prediction (60 Hz): the EKF on every vision sample that arrived since the last
//! tick (in arrival order), then one apex prediction ([`lbic_ball::predict_apex`]) from
//! the filter's estimate: the interception point `p_int` and time of the paper's Sect. 3.4.
//! Once a track of the round has bounced, predictions are of the apex after that bounce
//! even if the track restarts (a round has one ball), and once the estimate has passed that
//! apex there are no more predictions (the rules allow no later interception).

use lbic_ball::predict::PredictError;
use lbic_ball::{
    BallModel, Ekf, EkfParams, EkfState, ImpactModel, ParamError, PredictParams, UpdateOutcome,
    predict_apex,
};
use lbic_core::TimeNs;
use lbic_core::time::{ns_to_s, s_to_ns};
use serde::{Deserialize, Serialize};

use crate::messages::{PredictionMsg, VisionWindow};
use crate::scene::LoopScene;

/// Parameters of the ball-prediction component (`Default`: the authors' filter, FACTS).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorParams {
    /// The EKF's noise, gating and track rules.
    pub ekf: EkfParams,
    /// The table impact of the filter's model (`v+ = Gamma v-`; FACTS' Gamma). The rest of
    /// the model, its flight and its table, is the scene's ([`BallPredictor::new`]).
    pub impact: ImpactModel,
    /// The apex roll-out.
    pub predict: PredictParams,
}

impl PredictorParams {
    /// Checks the EKF and prediction parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.ekf.validate()?;
        self.impact.validate()?;
        self.predict.validate()
    }
}

/// The ball-prediction component (immutable; state in [`PredictorState`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallPredictor {
    params: PredictorParams,
    ekf: Ekf,
}

/// The filter's motion model in `scene`: its flight model and table, with the impact of
/// `params`.
pub fn loop_ball_model(params: &PredictorParams, scene: &LoopScene) -> BallModel {
    BallModel {
        flight: scene.flight,
        table: scene.table,
        impact: params.impact,
        ..BallModel::default()
    }
}

/// Mutable state of the predictor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PredictorState {
    /// The filter.
    pub ekf: EkfState,
    /// Window measurements consumed so far.
    pub consumed: u64,
    /// Measurements that fell out of the window before they were read.
    pub missed: u64,
    /// A track of this round has bounced (kept across track restarts: one ball per round,
    /// so a restarted track after the bounce must not predict a second bounce).
    pub seen_bounce: bool,
    /// The ball passed the apex after its first bounce: no more predictions this round.
    pub past_apex: bool,
}

/// What one predictor tick produced.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictorOutput {
    /// The published prediction (`valid = false` when there is none).
    pub prediction: PredictionMsg,
    /// Filter outcome of every new measurement.
    pub updates: Vec<UpdateOutcome>,
    /// Why there is no prediction, if there is none.
    pub error: Option<String>,
}

impl BallPredictor {
    /// Validates the parameters and builds the filter over the scene's flight model and
    /// table ([`loop_ball_model`]).
    pub fn new(params: PredictorParams, scene: &LoopScene) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            ekf: Ekf::new(params.ekf, loop_ball_model(&params, scene))?,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PredictorParams {
        &self.params
    }

    /// One tick at `t_ns`: fuses the window's new measurements, then predicts the apex
    /// after the bounce from the estimate (valid at the last accepted measurement).
    pub fn step(
        &self,
        st: &mut PredictorState,
        window: &VisionWindow,
        _t_ns: TimeNs,
    ) -> PredictorOutput {
        let mut updates = Vec::new();
        let first = st.consumed.max(
            window
                .count
                .saturating_sub(crate::messages::VISION_WINDOW as u64),
        );
        st.missed += first - st.consumed;
        for i in first..window.count {
            if let Some(m) = window.get(i) {
                updates.push(self.ekf.update(&mut st.ekf, ns_to_s(m.t_capture_ns), m.p_m));
            }
        }
        st.consumed = window.count;
        let accepted = st.ekf.counts.accepted;
        if !st.ekf.is_tracking() {
            return PredictorOutput {
                prediction: PredictionMsg {
                    accepted,
                    ..PredictionMsg::default()
                },
                updates,
                error: Some("no ball track yet".into()),
            };
        }
        st.seen_bounce |= st.ekf.has_bounced();
        st.past_apex |= st.seen_bounce && st.ekf.x[5] <= 0.0;
        if st.past_apex {
            return PredictorOutput {
                prediction: PredictionMsg {
                    accepted,
                    t_estimate_ns: s_to_ns(st.ekf.t_s),
                    ..PredictionMsg::default()
                },
                updates,
                error: Some("the ball is past the apex after its first bounce".into()),
            };
        }
        let e = &st.ekf;
        match predict_apex(
            self.ekf.model(),
            &e.x,
            &e.p,
            e.t_s,
            st.seen_bounce,
            &self.params.predict,
        ) {
            Ok(a) => {
                let c = a.apex_cov_m2;
                PredictorOutput {
                    prediction: PredictionMsg {
                        valid: true,
                        apex_m: a.apex_m,
                        t_apex_ns: s_to_ns(a.t_apex_s),
                        apex_v_mps: a.apex_v_mps,
                        apex_sd_m: (c[0][0] + c[1][1] + c[2][2]).max(0.0).sqrt(),
                        t_apex_sd_s: a.t_apex_sd_s,
                        accepted,
                        t_estimate_ns: s_to_ns(e.t_s),
                    },
                    updates,
                    error: None,
                }
            }
            Err(err) => PredictorOutput {
                prediction: PredictionMsg {
                    accepted,
                    t_estimate_ns: s_to_ns(e.t_s),
                    ..PredictionMsg::default()
                },
                updates,
                error: Some(describe(&err)),
            },
        }
    }
}

fn describe(e: &PredictError) -> String {
    e.to_string()
}
