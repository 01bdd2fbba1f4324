//! One description of the world (as a Drake scenario file is): the arm (link lengths, the
//! shoulder's place, rest posture, joint ranges, the racket and its held roll), the table
//! and its net, the flight model of the ball the robot's software uses, and the launcher.
//!
//! Every stage reads its world from one [`Scene`]: the planner of the labels and of the
//! loop, the return aim, the controller, the ball predictor, the simulated arm (its rest
//! posture and joint ranges, `plant::sim_plant_in`), the simulated ball world (its table and launcher), eq. (8)
//! and the figures (the arm's forward kinematics and rest). Loaded from TOML
//! (`--scene FILE`; every section and field optional, unknown fields refused) and validated
//! with the failing field named; each stage writes the scene it ran in beside its outputs
//! (`DIR/scene.toml`).
//!
//! What the scene does not hold: the components' own settings (rates, filter noise, plan
//! speeds and penalties, gains: the loop's `RoundConfig`), and the simulator's own physics
//! of the ball (`BallWorldParams::truth`: the lab's flight model and the per-ball variation of
//! the bounce), which differs from the robot's model on purpose, as a real ball differs from
//! any model.
//!
//! ```toml
//! [arm]
//! rest_q_rad = [0.0, 0.514884, 0.513349, 0.0]
//! racket_roll_rad = 0.05
//! [arm.geometry]
//! l1_m = 0.40
//! l2_m = 0.38
//! shoulder_in_world_m = [0.0, 0.0, 1.21]
//! [table]
//! center_xy_m = [0.4, 1.57]
//! [flight]
//! kd_per_m = 0.1062
//! [launcher]
//! velocity_mps = [0.0, -4.7, 2.6]
//! ```

use std::path::Path;

use anyhow::{Context, Result};
use lbic_arm::ArmScene;
use lbic_ball::{FlightParams, TableGeometry};
use lbic_runtime::LoopScene;
use lbic_sim::ballworld::{BallWorldParams, LauncherParams};
use serde::{Deserialize, Serialize};

/// File name of the scene written beside a stage's outputs.
pub const SCENE_FILE: &str = "scene.toml";

/// The world of an experiment (module doc). `Default`: the paper's robot and table, the
/// authors' flight model and the lab's launcher setting (FACTS.md; docs/scene.md).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// The arm and its racket.
    pub arm: ArmScene,
    /// The table and its net (the net in the plane `y = center_xy_m[1]`).
    pub table: TableGeometry,
    /// The ball's flight model of the predictor, the planner and the return aim.
    pub flight: FlightParams,
    /// The ball launcher.
    pub launcher: LauncherParams,
}

impl Scene {
    /// Checks every part; the error names the field.
    pub fn validate(&self) -> Result<()> {
        self.for_loop()
            .validate()
            .map_err(|e| anyhow::anyhow!("scene: {e}"))?;
        self.launcher
            .validate()
            .map_err(|e| anyhow::anyhow!("scene: {e}"))?;
        Ok(())
    }

    /// Reads and validates a scene file (TOML); the error names the file and the field.
    pub fn load(path: &Path) -> Result<Self> {
        let scene: Scene = crate::files::read_toml(path, "scene")?;
        scene
            .validate()
            .with_context(|| format!("invalid scene {}", path.display()))?;
        Ok(scene)
    }

    /// Writes the scene as TOML to `DIR/scene.toml`, atomically.
    pub fn write_beside(&self, dir: &Path) -> Result<()> {
        let text = toml::to_string(self).context("writing the scene as TOML")?;
        lbic_core::fsio::write_atomic(&dir.join(SCENE_FILE), text.as_bytes())?;
        Ok(())
    }

    /// The part of the scene the interception loop reads.
    pub fn for_loop(&self) -> LoopScene {
        LoopScene {
            arm: self.arm,
            table: self.table,
            flight: self.flight,
        }
    }

    /// The simulated ball world in this scene: the simulator's own ball physics and vision
    /// from `sim`, its table and launcher the scene's.
    pub fn ball_world(&self, sim: &BallWorldParams) -> BallWorldParams {
        let mut bw = *sim;
        bw.truth.table = self.table;
        bw.launcher = self.launcher;
        bw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_round_trips_through_toml_and_is_the_components_defaults() {
        let s = Scene::default();
        s.validate().unwrap();
        let text = toml::to_string(&s).unwrap();
        let back: Scene = toml::from_str(&text).unwrap();
        assert_eq!(back, s);
        // The defaults the components had before the scene held them.
        assert_eq!(s.arm.rest_q_rad, lbic_arm::REST_Q_RAD);
        assert_eq!(s.table, TableGeometry::default());
        assert_eq!(s.flight, FlightParams::default());
        assert_eq!(s.launcher, LauncherParams::default());
        assert_eq!(
            s.ball_world(&BallWorldParams::default()),
            BallWorldParams::default()
        );
    }

    #[test]
    fn a_bad_scene_file_is_refused_naming_the_file_and_the_field() {
        let dir = std::env::temp_dir().join(format!("lbic-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.toml");
        let cases = [
            ("[arm]\nracket_roll_rad = 3.0\n", "arm.racket_roll_rad"),
            ("[table]\nlength_m = -1.0\n", "table.length_m"),
            ("[flight]\ng_mps2 = 0.0\n", "flight.g_mps2"),
            ("[arm]\nrest = 1\n", "unknown field"),
            ("[arm.geometry]\nl1_m = 0.4\n", "missing field"),
        ];
        for (text, field) in cases {
            std::fs::write(&path, text).unwrap();
            let e = format!("{:#}", Scene::load(&path).unwrap_err());
            assert!(e.contains(field) && e.contains("bad.toml"), "{field}: {e}");
        }
        // A partial file keeps every other default; the written scene loads back equal.
        std::fs::write(
            &path,
            "[arm]\nracket_roll_rad = 0.1\n[table]\ncenter_xy_m = [0.4, 1.6]\n",
        )
        .unwrap();
        let s = Scene::load(&path).unwrap();
        assert_eq!(s.arm.racket_roll_rad, 0.1);
        assert_eq!(s.for_loop().net_y_m(), 1.6);
        assert_eq!(s.launcher, LauncherParams::default());
        s.write_beside(&dir).unwrap();
        assert_eq!(Scene::load(&dir.join(SCENE_FILE)).unwrap(), s);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
