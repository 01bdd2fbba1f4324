//! Ball prediction (60 Hz): the EKF on every vision sample that arrived since the last
//! tick (in arrival order), then one apex prediction ([`lbic_ball::predict_apex`]) from
//! the filter's estimate: the interception point `p_int` and time of the paper's Sect. 3.4.
//! Once a track of the round has bounced, predictions are of the apex after that bounce
//! even if the track restarts (a round has one ball), and once the estimate has passed that
//! apex there are no more predictions (the rules allow no later interception).
//!
//! With `model = Spin` ([`PredictorModel`]) the apex comes from the online spin predictor
//! ([`lbic_ball::spin_online`]: the samples of the current flight, the spin arc refitted
//! warm-started every tick, the physical bounce); the EKF still runs (track, bounce and
//! past-apex state). Its linear-Gamma apex is published while the spin predictor has too
//! few samples before the bounce or fails; after the bounce, until the fit after it has
//! its samples, or when the spin predictor's flight has not bounced while the EKF's track
//! has (a flight restarted after the bounce would predict a second one), the last spin
//! prediction of the round is held. The spin predictor's bounce plane is the scene's table
//! (`top_z_m + radius_m`, as the EKF's), and its predictions carry the spin the bounce
//! leaves (`PredictionMsg::spin_known`, `apex_w_radps`) for the return aim: the spin
//! model's `w` scaled to the scene's flight model, `w_scene = w km_spin / km_scene`, so
//! that the aim's Magnus acceleration `km_scene (w_scene x v)` is the fitted
//! `km_spin (w x v)` (the two `km` differ: the spin model's is fitted with its bounce,
//! the scene's is the loop's flight model; equal `km` give the spin itself; with
//! `km_scene = 0` the aim has no Magnus term and `w` is published as it is).

use lbic_ball::predict::PredictError;
use lbic_ball::spin_online::{OnlineSpinParams, OnlineSpinState};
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
    /// The model of the apex prediction (default: the EKF with the linear Gamma).
    pub model: PredictorModel,
    /// The online spin predictor (used with `model = Spin`; its bounce plane is the
    /// scene's table, [`BallPredictor::new`]).
    pub spin: OnlineSpinParams,
}

/// Which model predicts the apex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictorModel {
    /// The EKF's state rolled out with the linear impact Gamma ([`predict_apex`]).
    #[default]
    Linear,
    /// The online spin predictor ([`lbic_ball::spin_online`]).
    Spin,
}

impl PredictorParams {
    /// Checks the EKF and prediction parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.ekf.validate()?;
        self.impact.validate()?;
        self.predict.validate()?;
        self.spin.validate()
    }
}

/// The ball-prediction component (immutable; state in [`PredictorState`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallPredictor {
    params: PredictorParams,
    ekf: Ekf,
    /// `params.spin` on the scene's bounce plane.
    spin: OnlineSpinParams,
    /// `km_spin / km_scene` of the published spin (module doc).
    spin_to_scene: f64,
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
    /// The online spin predictor's buffer and warm start (`model = Spin`).
    pub spin: OnlineSpinState,
    /// The last prediction of the spin predictor this round (`model = Spin`), held from
    /// the bounce until the fit after it has enough samples.
    pub last_spin: Option<PredictionMsg>,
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
    /// The online spin predictor's bounce plane is the model's (`scene.table.top_z_m +
    /// scene.flight.radius_m`).
    pub fn new(params: PredictorParams, scene: &LoopScene) -> Result<Self, ParamError> {
        params.validate()?;
        let model = loop_ball_model(&params, scene);
        let spin = OnlineSpinParams {
            plane_z_m: model.bounce_plane_z_m(),
            ..params.spin
        };
        spin.validate()?;
        let km_scene = scene.flight.km;
        Ok(Self {
            params,
            ekf: Ekf::new(params.ekf, model)?,
            spin,
            spin_to_scene: if km_scene > 0.0 {
                spin.model.km / km_scene
            } else {
                1.0
            },
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PredictorParams {
        &self.params
    }

    /// The online spin predictor's parameters in this scene (its bounce plane the table's).
    pub fn spin_params(&self) -> &OnlineSpinParams {
        &self.spin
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
                if self.params.model == PredictorModel::Spin {
                    st.spin.push(&self.spin, ns_to_s(m.t_capture_ns), m.p_m);
                }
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
        if self.params.model == PredictorModel::Spin {
            // A spin flight that has not bounced while the EKF's track has (its flight
            // restarted after the bounce, e.g. after a gap) would predict a second bounce.
            let fresh = (st.spin.bounced || !st.seen_bounce)
                .then(|| st.spin.predict(&self.spin).ok())
                .flatten();
            if let Some(a) = fresh {
                let prediction = PredictionMsg {
                    valid: true,
                    apex_m: a.apex.1,
                    t_apex_ns: s_to_ns(a.apex.0),
                    apex_v_mps: a.apex_v_mps,
                    // No covariance: the fit's residual as the spread.
                    apex_sd_m: a.rms_m,
                    t_apex_sd_s: 0.0,
                    accepted,
                    t_estimate_ns: s_to_ns(a.state.t_s),
                    spin_known: true,
                    apex_w_radps: a.spin_after_radps.map(|w| w * self.spin_to_scene),
                };
                st.last_spin = Some(prediction);
                return PredictorOutput {
                    prediction,
                    updates,
                    error: None,
                };
            }
            // After the bounce, until the fit after it has its samples (or when the flight
            // restarted): the last spin prediction, rolled through the bounce, rather than
            // the EKF's apex of the linear Gamma (a jump of the target 0.2 s before the hit).
            if (st.seen_bounce || st.spin.bounced)
                && let Some(held) = st.last_spin
            {
                return PredictorOutput {
                    prediction: PredictionMsg { accepted, ..held },
                    updates,
                    error: None,
                };
            }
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
                        // The linear Gamma estimates no spin: the aim assumes one.
                        spin_known: false,
                        apex_w_radps: [0.0; 3],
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::messages::Measurement;
    use lbic_ball::TableGeometry;
    use lbic_ball::spin::{Forecast, SpinModel, SpinState, rollout};

    /// The calibrated spin model of the AIMY settings (docs/ball-spin.md).
    fn aimy_model() -> SpinModel {
        SpinModel {
            km: 0.00181,
            restitution: 0.962,
            friction: 0.272,
            kd_per_m: 0.1475,
            ..SpinModel::default()
        }
    }

    fn spin_params(model: SpinModel) -> PredictorParams {
        PredictorParams {
            model: PredictorModel::Spin,
            spin: OnlineSpinParams {
                model,
                ..OnlineSpinParams::default()
            },
            ..PredictorParams::default()
        }
    }

    /// A ball from `s0` (world frame, flight along -y) over the bounce plane of `scene`,
    /// sampled at 180 Hz with the spin model up to the bounce and predicted every third
    /// sample: the last valid prediction and the truth's roll-out.
    fn last_prediction(
        params: PredictorParams,
        scene: &LoopScene,
        model: &SpinModel,
        s0: &SpinState,
    ) -> (PredictionMsg, Forecast) {
        let plane = scene.table.top_z_m + scene.flight.radius_m;
        let truth = rollout(model, s0, plane, &[], 0.0005, 2.0);
        let tb = truth.bounce.unwrap().0;
        let ts: Vec<f64> = (0..)
            .map(|k| k as f64 / 180.0)
            .take_while(|&t| t < tb)
            .collect();
        let ps = rollout(model, s0, plane, &ts, 0.0005, 2.0).at;
        let pred = BallPredictor::new(params, scene).unwrap();
        let mut st = PredictorState::default();
        let mut w = VisionWindow::default();
        let mut last = None;
        for (k, (&t, &p)) in ts.iter().zip(&ps).enumerate() {
            w.push(Measurement {
                t_capture_ns: s_to_ns(t),
                p_m: p,
            });
            if k % 3 == 2 {
                let out = pred.step(&mut st, &w, s_to_ns(t));
                if out.prediction.valid {
                    last = Some(out.prediction);
                }
            }
        }
        (last.unwrap(), truth)
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    fn backspin_ball(z0: f64) -> SpinState {
        SpinState {
            t_s: 0.0,
            p: [0.6, 3.0, z0],
            v: [0.0, -5.0, 2.0],
            w: [-262.0, 0.0, 0.0],
        }
    }

    /// A backspin ball: with `model = Spin` the predictor's apex at the last tick before
    /// the bounce is within 2 cm of the true apex, and closer than the default
    /// linear-Gamma EKF's (which does not know the spin); the default stays `Linear`. The
    /// spin prediction carries the spin the bounce leaves (within 10 % of the truth's),
    /// scaled to the scene's Magnus coefficient; the linear one carries none.
    #[test]
    fn spin_model_predicts_a_spinning_ball() {
        assert_eq!(PredictorParams::default().model, PredictorModel::Linear);
        let model = aimy_model();
        let scene = LoopScene::default();
        let s0 = backspin_ball(1.11);
        let (linear, truth) = last_prediction(PredictorParams::default(), &scene, &model, &s0);
        let (spin, _) = last_prediction(spin_params(model), &scene, &model, &s0);
        let apex = truth.apex.unwrap().1;
        let (e_lin, e_spin) = (dist(linear.apex_m, apex), dist(spin.apex_m, apex));
        assert!(e_spin < 0.02, "spin model apex error {e_spin} m");
        assert!(e_spin < e_lin, "spin {e_spin} m vs linear {e_lin} m");
        assert!(!linear.spin_known && linear.apex_w_radps == [0.0; 3]);
        assert!(spin.spin_known);
        let scale = model.km / scene.flight.km;
        let w_true = truth.spin_after.unwrap().map(|w| w * scale);
        assert!(
            w_true[0] < -100.0 * scale,
            "backspin after the bounce: {w_true:?}"
        );
        assert!(
            dist(spin.apex_w_radps, w_true) < 0.1 * w_true[0].abs(),
            "{:?} vs {w_true:?}",
            spin.apex_w_radps
        );
    }

    /// On a table 12 cm higher than the default, the spin predictor bounces the ball on
    /// the scene's plane (its parameters' plane is the scene's) and predicts the apex
    /// within 2 cm; the same predictor with the default table's plane (0.795 m, the
    /// parameters' default) is decimetres off.
    #[test]
    fn the_spin_predictor_bounces_on_the_scenes_table() {
        let model = aimy_model();
        let raised = LoopScene {
            table: TableGeometry {
                top_z_m: 0.895,
                ..TableGeometry::default()
            },
            ..LoopScene::default()
        };
        let plane = 0.895 + raised.flight.radius_m;
        let pred = BallPredictor::new(spin_params(model), &raised).unwrap();
        assert!((pred.spin_params().plane_z_m - plane).abs() < 1e-12);
        assert!((OnlineSpinParams::default().plane_z_m - 0.795).abs() < 1e-12);
        let s0 = backspin_ball(1.23);
        let (spin, truth) = last_prediction(spin_params(model), &raised, &model, &s0);
        let apex = truth.apex.unwrap().1;
        let e = dist(spin.apex_m, apex);
        assert!(
            spin.spin_known && e < 0.02,
            "apex error {e} m on the raised table"
        );
        // The apex the online predictor finds with the default plane, from the same samples.
        let ts: Vec<f64> = (0..)
            .map(|k| k as f64 / 180.0)
            .take_while(|&t| t < truth.bounce.unwrap().0)
            .collect();
        let ps = rollout(&model, &s0, plane, &ts, 0.0005, 2.0).at;
        let default_plane = OnlineSpinParams {
            model,
            ..OnlineSpinParams::default()
        };
        let mut st = OnlineSpinState::default();
        for (&t, &p) in ts.iter().zip(&ps) {
            st.push(&default_plane, t, p);
        }
        let wrong = st.predict(&default_plane).unwrap();
        assert!(dist(wrong.apex.1, apex) > 0.1, "{:?}", wrong.apex);
    }

    /// The backspin ball seen through the bounce, with a vision outlier at the bounce
    /// and, in a second run, a 0.11 s gap just after it (the spin predictor's flight then
    /// restarts without the bounce): no prediction after the bounce is of a second bounce
    /// or the EKF's (every one has the spin, its apex time within 0.05 s of the truth's),
    /// the last within 3 cm of the true apex; after the gap the last spin prediction
    /// before it is held.
    #[test]
    fn after_the_bounce_the_spin_predictor_predicts_that_bounces_apex() {
        let model = aimy_model();
        let scene = LoopScene::default();
        let s0 = backspin_ball(1.11);
        let plane = scene.table.top_z_m + scene.flight.radius_m;
        let truth = rollout(&model, &s0, plane, &[], 0.0005, 2.0);
        let (tb, apex) = (truth.bounce.unwrap().0, truth.apex.unwrap());
        let all: Vec<f64> = (0..)
            .map(|k| k as f64 / 180.0)
            .take_while(|&t| t < apex.0 - 0.02)
            .collect();
        let ps = rollout(&model, &s0, plane, &all, 0.0005, 2.0).at;
        let k_bounce = all.iter().position(|&t| t >= tb).unwrap();
        for gap in [false, true] {
            let pred = BallPredictor::new(spin_params(model), &scene).unwrap();
            let mut st = PredictorState::default();
            let mut w = VisionWindow::default();
            let mut after = Vec::new();
            for (k, (&t, &p)) in all.iter().zip(&ps).enumerate() {
                if gap && t > all[k_bounce + 1] && t < all[k_bounce + 1] + 0.11 {
                    continue;
                }
                let p = if k == k_bounce {
                    [p[0] + 0.2, p[1] - 0.1, p[2] - 0.4]
                } else {
                    p
                };
                w.push(Measurement {
                    t_capture_ns: s_to_ns(t),
                    p_m: p,
                });
                if k % 3 == 2 {
                    let out = pred.step(&mut st, &w, s_to_ns(t));
                    if out.prediction.valid && t > tb + 0.02 {
                        after.push(out.prediction);
                    }
                }
            }
            assert!(after.len() > 5, "gap {gap}: {} predictions", after.len());
            for m in &after {
                let dt = ns_to_s(m.t_apex_ns) - apex.0;
                assert!(dt.abs() < 0.05, "gap {gap}: apex time off by {dt} s");
                assert!(m.spin_known, "gap {gap}: the EKF's apex published");
            }
            let last = after.last().unwrap();
            assert!(dist(last.apex_m, apex.1) < 0.03, "gap {gap}");
            if gap {
                // The held prediction: estimated before the gap.
                assert!(ns_to_s(last.t_estimate_ns) < all[k_bounce + 1] + 1e-6);
            }
        }
    }

    /// A parameter file may not set the bounce plane: it is the scene's.
    #[test]
    fn a_config_naming_the_spin_plane_is_refused() {
        let e = serde_json::from_str::<PredictorParams>(r#"{"spin": {"plane_z_m": 0.9}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("plane_z_m"), "{e}");
        let p: PredictorParams =
            serde_json::from_str(r#"{"model": "spin", "spin": {"window_s": 0.5}}"#).unwrap();
        assert_eq!(p.spin.window_s, 0.5);
        assert_eq!(p.spin.plane_z_m, OnlineSpinParams::default().plane_z_m);
    }
}
