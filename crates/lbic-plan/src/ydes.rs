//! The reference distribution `p_ydes` (paper Sect. 3.1, step 1): interception points
//! from ball trajectories, the recorded interception samples of the authors, and a
//! seeded sampler of references.
//!
//! * From a ball trajectory (samples `(t_s, [x, y, z])`, world frame): the first table
//!   bounce is the first local minimum of `z` (vz turning from negative to positive)
//!   within `tol_m` of the bounce height; the interception point is the apex after it
//!   (vertex of a least-squares parabola `z(t)` fitted around the highest post-bounce
//!   sample; `x, y` from straight-line fits at the vertex time); `T1` is the apex time
//!   minus the first sample's time (the launch). This is the label rule on measured
//!   positions; the apex's definition and its other estimators (from a state and a flight
//!   model, from sampled true states, from an arc fit) are `lbic-ball`'s `apex` module.
//! * `pamy1_interceptions.csv`: see [`pamy1_world_from_vision`] for the frame.
//! * [`ReferenceSampler`]: draws interceptions with replacement (optionally jittered),
//!   plans each, returns the references; deterministic given the RNG.

use std::path::Path;

use lbic_arm::ArmGeometry;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::error::{BallTrajectoryError, LoadError, PlanError};
use crate::plan::{HitTarget, Plan, Planner};

/// One ball sample: time stamp (s) and position `[x, y, z]` (world frame, m).
pub type BallSample = (f64, [f64; 3]);

/// An interception: the point (world frame, m) and the time from launch, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interception {
    /// Interception point, world frame, m.
    pub point_world_m: [f64; 3],
    /// Time from the launch (first ball sample) to the interception, s.
    pub t_hit_s: f64,
}

impl Interception {
    /// The planner's request for this interception.
    pub fn target(&self) -> HitTarget {
        HitTarget {
            point_world_m: self.point_world_m,
            t_hit_s: self.t_hit_s,
        }
    }
}

/// Parameters of the bounce and apex detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BounceDetection {
    /// Height of the ball centre at the bounce, m (world: table top 0.775 + radius 0.02).
    pub bounce_z_m: f64,
    /// Accepted distance of the sampled z minimum from `bounce_z_m`, m (a sampled minimum
    /// lies up to one sample's travel above the contact).
    pub tol_m: f64,
    /// The apex is confirmed once z has fallen this far below the post-bounce maximum, m.
    pub apex_drop_m: f64,
    /// Half-width of the parabola fit window around the highest sample, s.
    pub fit_half_window_s: f64,
}

impl Default for BounceDetection {
    fn default() -> Self {
        Self {
            bounce_z_m: 0.795,
            tol_m: 0.08,
            apex_drop_m: 0.01,
            fit_half_window_s: 0.06,
        }
    }
}

impl BounceDetection {
    /// Checks the fields: finite bounce height, positive tolerances and window.
    pub fn validate(&self) -> Result<(), BallTrajectoryError> {
        if !self.bounce_z_m.is_finite() {
            return Err(BallTrajectoryError::Invalid(format!(
                "bounce_z_m = {} must be finite (m)",
                self.bounce_z_m
            )));
        }
        for (f, v) in [
            ("tol_m", self.tol_m),
            ("apex_drop_m", self.apex_drop_m),
            ("fit_half_window_s", self.fit_half_window_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(BallTrajectoryError::Invalid(format!(
                    "{f} = {v} must be finite and > 0"
                )));
            }
        }
        Ok(())
    }
}

/// Least-squares fit `y = c0 + c1 s + c2 s^2` (`s = t - t_ref`), via the 3x3 normal
/// equations solved by LU. Returns `None` if degenerate.
fn fit_poly(ts: &[f64], ys: &[f64], t_ref: f64, degree: usize) -> Option<[f64; 3]> {
    let m = degree + 1;
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (&t, &y) in ts.iter().zip(ys) {
        let s = t - t_ref;
        let p = [1.0, s, s * s];
        for i in 0..m {
            for j in 0..m {
                a[i][j] += p[i] * p[j];
            }
            b[i] += p[i] * y;
        }
    }
    if m == 2 {
        a[2][2] = 1.0;
        b[2] = 0.0;
    }
    crate::lu::lu_solve(a, b).ok()
}

/// Extracts the interception (apex after the first bounce) from one ball trajectory.
///
/// Input: samples `(t_s, [x, y, z])` in the world frame, increasing time; the first
/// sample is taken as the launch. Output: the apex point and its time from the launch.
pub fn interception_from_ball(
    samples: &[BallSample],
    det: &BounceDetection,
) -> Result<Interception, BallTrajectoryError> {
    det.validate()?;
    if samples.len() < 5 {
        return Err(BallTrajectoryError::Invalid(format!(
            "{} samples, need at least 5",
            samples.len()
        )));
    }
    for w in samples.windows(2) {
        let increasing = w[1].0 > w[0].0;
        if !increasing || w[1].1.iter().chain(&w[0].1).any(|v| !v.is_finite()) {
            return Err(BallTrajectoryError::Invalid(format!(
                "time stamps must increase and positions be finite (at t = {} s)",
                w[1].0
            )));
        }
    }
    let z = |i: usize| samples[i].1[2];
    let n = samples.len();
    let bounce = (1..n - 1).find(|&i| {
        z(i) <= z(i - 1) && z(i) < z(i + 1) && (z(i) - det.bounce_z_m).abs() <= det.tol_m
    });
    let Some(b) = bounce else {
        let min_z_m = samples.iter().map(|s| s.1[2]).fold(f64::INFINITY, f64::min);
        return Err(BallTrajectoryError::NoBounce {
            table_z_m: det.bounce_z_m,
            min_z_m,
        });
    };
    let t0 = samples[0].0;
    let mut imax = b;
    let mut confirmed = false;
    for i in b + 1..n {
        if z(i) > z(imax) {
            imax = i;
        } else if z(i) < z(imax) - det.apex_drop_m {
            confirmed = true;
            break;
        }
    }
    if !confirmed || imax == b {
        return Err(BallTrajectoryError::NoApex {
            t_bounce_s: samples[b].0 - t0,
        });
    }
    let tm = samples[imax].0;
    let win: Vec<usize> = (b + 1..n)
        .filter(|&i| (samples[i].0 - tm).abs() <= det.fit_half_window_s)
        .collect();
    let ts: Vec<f64> = win.iter().map(|&i| samples[i].0).collect();
    let coord = |c: usize| -> Vec<f64> { win.iter().map(|&i| samples[i].1[c]).collect() };
    let mut t_apex = tm;
    let mut z_apex = z(imax);
    if win.len() >= 3
        && let Some(p) = fit_poly(&ts, &coord(2), tm, 2)
        && p[2] < 0.0
    {
        let s = -p[1] / (2.0 * p[2]);
        // Accept the vertex only inside the fit window.
        if s.abs() <= det.fit_half_window_s {
            t_apex = tm + s;
            z_apex = p[0] + p[1] * s + p[2] * s * s;
        }
    }
    let mut xy = [samples[imax].1[0], samples[imax].1[1]];
    if win.len() >= 2 {
        for c in 0..2 {
            if let Some(p) = fit_poly(&ts, &coord(c), tm, 1) {
                xy[c] = p[0] + p[1] * (t_apex - tm);
            }
        }
    }
    Ok(Interception {
        point_world_m: [xy[0], xy[1], z_apex],
        t_hit_s: t_apex - t0,
    })
}

/// Interceptions extracted from a set of ball trajectories, with discard counts.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InterceptionSet {
    /// Interceptions whose plan succeeded (reachable, inside the joint ranges).
    pub reachable: Vec<Interception>,
    /// Index into the input of each reachable interception.
    pub source_index: Vec<usize>,
    /// Trajectories without a usable bounce or apex.
    pub no_interception: usize,
    /// Interception points out of reach (workspace, `min_eta_m`, or the target's joint angles).
    pub unreachable: usize,
    /// Reachable points whose plan leaves the joint ranges or the workspace, or is too late.
    pub plan_failed: usize,
}

impl InterceptionSet {
    /// Classifies candidate interceptions by planning each (discarded ones are counted).
    pub fn from_interceptions(planner: &Planner, candidates: &[Interception]) -> Self {
        let mut set = Self::default();
        for (i, c) in candidates.iter().enumerate() {
            set.push(planner, i, c);
        }
        set
    }

    /// Extracts the apex after the first bounce of each trajectory and classifies it.
    pub fn from_ball_trajectories(
        planner: &Planner,
        trajectories: &[Vec<BallSample>],
        det: &BounceDetection,
    ) -> Self {
        let mut set = Self::default();
        for (i, tr) in trajectories.iter().enumerate() {
            match interception_from_ball(tr, det) {
                Ok(c) => set.push(planner, i, &c),
                Err(_) => set.no_interception += 1,
            }
        }
        set
    }

    fn push(&mut self, planner: &Planner, i: usize, c: &Interception) {
        match planner.plan(&c.target()) {
            Ok(_) => {
                self.reachable.push(*c);
                self.source_index.push(i);
            }
            Err(PlanError::Unreachable { .. }) => self.unreachable += 1,
            Err(PlanError::JointLimit { t_s, .. }) if t_s == c.t_hit_s => self.unreachable += 1,
            Err(_) => self.plan_failed += 1,
        }
    }
}

/// The authors' split of a recorded interception.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Split {
    /// One of the 30 training trajectories.
    Train,
    /// One of the 13 validation trajectories.
    Validation,
    /// Not used by the authors.
    Unused,
}

/// One row of `pamy1_interceptions.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordedInterception {
    /// Row index in the file.
    pub index: usize,
    /// Time from launch to interception, s.
    pub t_go_s: f64,
    /// Interception point in the uncalibrated vision frame, m.
    pub point_vision_m: [f64; 3],
    /// Ball speed at the interception, m/s.
    pub speed_mps: f64,
    /// The authors' split.
    pub split: Split,
}

/// The authors' translation of the vision frame (data README): `p_a = p_v + PAMY1_SHIFT_M`.
pub const PAMY1_SHIFT_M: [f64; 3] = [-1.72413, -0.23625, -0.36014];

/// Maps a `pamy1_interceptions.csv` point from the vision frame to our world frame.
///
/// The README says the authors shifted all points by one translation so that their mean
/// lands on the FK of the hitting posture. That FK is in the authors' frame A: shoulder at
/// the origin, z up, and (planning with negative q1, q2, so `r < 0`) the arm's forward
/// direction q0 = 0 along `-x_A`. Indeed the shifted mean is (-0.702, 0.000, -0.142):
/// 0.702 m straight ahead, 0.142 m below the shoulder. A frame with forward `-x_A` and
/// z up maps into ours (forward `+x_W`, lbic-arm) by the proper rotation of 180 deg about
/// z, `x_W = -x_A`, `y_W = -y_A`, `z_W = z_A`, plus the shoulder position:
///
/// `p_W = shoulder + (-p_A.x, -p_A.y, p_A.z)`, `p_A = p_v + PAMY1_SHIFT_M`.
///
/// Check: with this map the IK of the 43 train/validation points spans q0 -33.3..30.0 deg,
/// q1 58.4..99.2 deg, q2 4.5..92.0 deg, exactly FACTS.md's ranges (the mirror image would
/// give q0 -30.0..33.3). The points then lie 0.53-0.76 m in front of the shoulder along
/// `+x` and -0.41..+0.34 m along the flight direction `y`, as the hits of the
/// robot_ball_2022 logs do (x 0.6-0.7 m, y 0.2-0.35 m).
pub fn pamy1_world_from_vision(geom: &ArmGeometry, p_v: &[f64; 3]) -> [f64; 3] {
    let a = [
        p_v[0] + PAMY1_SHIFT_M[0],
        p_v[1] + PAMY1_SHIFT_M[1],
        p_v[2] + PAMY1_SHIFT_M[2],
    ];
    let o = geom.shoulder_in_world_m;
    [o[0] - a[0], o[1] - a[1], o[2] + a[2]]
}

impl RecordedInterception {
    /// The interception in our world frame ([`pamy1_world_from_vision`]), `T1 = t_go_s`.
    pub fn interception(&self, geom: &ArmGeometry) -> Interception {
        Interception {
            point_world_m: pamy1_world_from_vision(geom, &self.point_vision_m),
            t_hit_s: self.t_go_s,
        }
    }
}

/// Parses `pamy1_interceptions.csv` text (columns `index,t_go_s,x_m,y_m,z_m,speed_mps,split`,
/// any order); `path` only labels errors.
pub fn parse_pamy1_interceptions(
    text: &str,
    path: &str,
) -> Result<Vec<RecordedInterception>, LoadError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.split(',').map(str::trim).collect(),
        None => {
            return Err(LoadError::MissingColumn {
                path: path.into(),
                column: "t_go_s (empty file)".into(),
            });
        }
    };
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| LoadError::MissingColumn {
                path: path.into(),
                column: name.into(),
            })
    };
    let ci = [
        col("t_go_s")?,
        col("x_m")?,
        col("y_m")?,
        col("z_m")?,
        col("speed_mps")?,
    ];
    let c_split = col("split")?;
    let c_index = header.iter().position(|h| *h == "index");
    let mut out = Vec::new();
    for (row, (ln, line)) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize, name: &str| -> Result<f64, LoadError> {
            let text = f.get(c).copied().unwrap_or("");
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| LoadError::Parse {
                    path: path.into(),
                    line: ln + 1,
                    field: name.into(),
                    text: text.into(),
                })
        };
        let v = [
            get(ci[0], "t_go_s")?,
            get(ci[1], "x_m")?,
            get(ci[2], "y_m")?,
            get(ci[3], "z_m")?,
            get(ci[4], "speed_mps")?,
        ];
        let split_text = f.get(c_split).copied().unwrap_or("");
        let split = match split_text {
            "train" => Split::Train,
            "validation" => Split::Validation,
            "unused" => Split::Unused,
            other => {
                return Err(LoadError::Parse {
                    path: path.into(),
                    line: ln + 1,
                    field: "split".into(),
                    text: other.into(),
                });
            }
        };
        let index = match c_index {
            Some(c) => get(c, "index")? as usize,
            None => row,
        };
        out.push(RecordedInterception {
            index,
            t_go_s: v[0],
            point_vision_m: [v[1], v[2], v[3]],
            speed_mps: v[4],
            split,
        });
    }
    Ok(out)
}

/// Loads `pamy1_interceptions.csv` (explicit file I/O; see [`parse_pamy1_interceptions`]).
pub fn load_pamy1_interceptions(path: &Path) -> Result<Vec<RecordedInterception>, LoadError> {
    let label = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| LoadError::Io {
        path: label.clone(),
        cause,
    })?;
    parse_pamy1_interceptions(&text, &label)
}

/// Parameters of [`ReferenceSampler`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerConfig {
    /// Standard deviation of an isotropic Gaussian jitter of the interception point, m
    /// (0 = plain bootstrap of the recorded points).
    pub jitter_pos_m: f64,
    /// Standard deviation of a Gaussian jitter of the interception time, s.
    pub jitter_t_s: f64,
    /// Draws per requested reference before giving up (jittered draws may be unreachable).
    pub max_attempts: usize,
    /// Draw the pool's interceptions with replacement (the earlier default: one run held
    /// only 18 distinct training interceptions of 30 references). `false` (the default):
    /// without replacement, each interception once per pass through a seeded permutation
    /// of the pool, as the paper uses each recorded trajectory once.
    pub with_replacement: bool,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self {
            jitter_pos_m: 0.0,
            jitter_t_s: 0.0,
            max_attempts: 100,
            with_replacement: false,
        }
    }
}

impl SamplerConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), PlanError> {
        for (f, v) in [
            ("jitter_pos_m", self.jitter_pos_m),
            ("jitter_t_s", self.jitter_t_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PlanError::invalid(f, v, "must be finite and >= 0"));
            }
        }
        if self.max_attempts == 0 {
            return Err(PlanError::invalid("max_attempts", 0.0, "must be >= 1"));
        }
        Ok(())
    }
}

/// One sampled reference.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledReference {
    /// Index into the sampler's pool of the interception it was drawn from.
    pub pool_index: usize,
    /// The (possibly jittered) interception that was planned.
    pub interception: Interception,
    /// The checked plan and its joint reference.
    pub plan: Plan,
}

/// Seeded sampler of references from a pool of interceptions (`p_ydes`).
#[derive(Debug, Clone)]
pub struct ReferenceSampler {
    planner: Planner,
    pool: Vec<Interception>,
    cfg: SamplerConfig,
}

impl ReferenceSampler {
    /// A sampler over `pool` (should hold reachable interceptions, e.g.
    /// [`InterceptionSet::reachable`]).
    pub fn new(
        planner: Planner,
        pool: Vec<Interception>,
        cfg: SamplerConfig,
    ) -> Result<Self, PlanError> {
        cfg.validate()?;
        if pool.is_empty() {
            return Err(PlanError::invalid(
                "pool",
                0.0,
                "needs at least one interception",
            ));
        }
        Ok(Self { planner, pool, cfg })
    }

    /// The pool of interceptions.
    pub fn pool(&self) -> &[Interception] {
        &self.pool
    }

    /// Draws `n` references, jittered as configured, each planned. With replacement:
    /// uniform draws from the pool, a draw whose plan fails redrawn (up to `max_attempts`
    /// per reference, then the last planning error is returned). Without: the pool's
    /// interceptions in the order of a seeded permutation (Fisher-Yates), a new permutation
    /// after each full pass, so that `n <= pool.len()` references come from `n` distinct
    /// interceptions; a jittered draw whose plan fails is drawn again from the same
    /// interception, and after `max_attempts` the interception is passed over for the
    /// next. Deterministic for a given RNG state.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        n: usize,
    ) -> Result<Vec<SampledReference>, PlanError> {
        let mut out = Vec::with_capacity(n);
        let mut order: Vec<usize> = Vec::new();
        let mut passed_over = 0usize;
        while out.len() < n {
            if !self.cfg.with_replacement && order.is_empty() {
                order = (0..self.pool.len()).collect();
                for k in (1..order.len()).rev() {
                    order.swap(k, rng.random_range(0..=k));
                }
                order.reverse();
            }
            let fixed = (!self.cfg.with_replacement).then(|| order.pop()).flatten();
            let mut last_err = None;
            let mut done = false;
            for _ in 0..self.cfg.max_attempts {
                let i = fixed.unwrap_or_else(|| rng.random_range(0..self.pool.len()));
                let mut c = self.pool[i];
                if self.cfg.jitter_pos_m > 0.0 {
                    for v in c.point_world_m.iter_mut() {
                        let g: f64 = rng.sample(StandardNormal);
                        *v += self.cfg.jitter_pos_m * g;
                    }
                }
                if self.cfg.jitter_t_s > 0.0 {
                    let g: f64 = rng.sample(StandardNormal);
                    c.t_hit_s += self.cfg.jitter_t_s * g;
                }
                match self.planner.plan(&c.target()) {
                    Ok(plan) => {
                        out.push(SampledReference {
                            pool_index: i,
                            interception: c,
                            plan,
                        });
                        done = true;
                        break;
                    }
                    Err(e) => last_err = Some(e),
                }
            }
            if done {
                continue;
            }
            passed_over += 1;
            // With replacement every reference may try the whole pool; without, give up
            // once a whole pass's worth of interceptions has been passed over.
            if self.cfg.with_replacement || passed_over >= self.pool.len() {
                return Err(last_err.unwrap_or(PlanError::invalid(
                    "max_attempts",
                    self.cfg.max_attempts as f64,
                    "no draw succeeded",
                )));
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlanConfig;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    const G: f64 = 9.802;

    /// Gravity-only flight from `p0` with `v0`, one bounce at `z = 0.795` (vz -> -0.9 vz,
    /// vy -> 0.7 vy), sampled every `dt` from t = 0 for `dur` s. Returns the samples and
    /// the exact apex (point, time).
    fn ballistic(
        p0: [f64; 3],
        v0: [f64; 3],
        dt: f64,
        dur: f64,
        noise: Option<&mut StdRng>,
    ) -> (Vec<BallSample>, [f64; 3], f64) {
        let zb = 0.795;
        // z0 + vz t - g t^2 / 2 = zb
        let tb = (v0[2] + (v0[2] * v0[2] + 2.0 * G * (p0[2] - zb)).sqrt()) / G;
        let pb = [p0[0] + v0[0] * tb, p0[1] + v0[1] * tb, zb];
        let vb = [v0[0], 0.7 * v0[1], -0.9 * (v0[2] - G * tb)];
        let ta = vb[2] / G;
        let apex = [
            pb[0] + vb[0] * ta,
            pb[1] + vb[1] * ta,
            zb + vb[2] * vb[2] / (2.0 * G),
        ];
        let mut out = Vec::new();
        let mut rng = noise;
        let n = (dur / dt) as usize;
        for k in 0..=n {
            let t = k as f64 * dt;
            let mut p = if t < tb {
                [
                    p0[0] + v0[0] * t,
                    p0[1] + v0[1] * t,
                    p0[2] + v0[2] * t - 0.5 * G * t * t,
                ]
            } else {
                let s = t - tb;
                [
                    pb[0] + vb[0] * s,
                    pb[1] + vb[1] * s,
                    zb + vb[2] * s - 0.5 * G * s * s,
                ]
            };
            if let Some(r) = rng.as_deref_mut() {
                for v in p.iter_mut() {
                    let g: f64 = r.sample(StandardNormal);
                    *v += 0.0015 * g;
                }
            }
            out.push((t, p));
        }
        (out, apex, tb + ta)
    }

    #[test]
    fn apex_after_bounce_is_found() {
        let (s, apex, ta) = ballistic([0.3, 3.2, 1.0], [-0.1, -5.0, 1.0], 1.0 / 180.0, 1.3, None);
        let c = interception_from_ball(&s, &BounceDetection::default()).unwrap();
        assert!((c.t_hit_s - ta).abs() < 1e-6, "{} vs {ta}", c.t_hit_s);
        for i in 0..3 {
            assert!((c.point_world_m[i] - apex[i]).abs() < 1e-6, "{i}");
        }
        // With 1.5 mm vision noise (seeded).
        let mut rng = StdRng::seed_from_u64(3);
        let (s, apex, ta) = ballistic(
            [0.3, 3.2, 1.0],
            [-0.1, -5.0, 1.0],
            1.0 / 180.0,
            1.3,
            Some(&mut rng),
        );
        let c = interception_from_ball(&s, &BounceDetection::default()).unwrap();
        assert!((c.t_hit_s - ta).abs() < 0.01, "{} vs {ta}", c.t_hit_s);
        for i in 0..3 {
            assert!((c.point_world_m[i] - apex[i]).abs() < 0.005, "{i}");
        }
    }

    #[test]
    fn missing_bounce_or_apex_is_reported() {
        let det = BounceDetection::default();
        // Ends before the bounce.
        let (s, _, _) = ballistic([0.3, 3.2, 1.0], [-0.1, -5.0, 1.0], 0.01, 0.3, None);
        assert!(matches!(
            interception_from_ball(&s, &det),
            Err(BallTrajectoryError::NoBounce { .. })
        ));
        // Ends while rising after the bounce.
        let (s, _, ta) = ballistic([0.3, 3.2, 1.0], [-0.1, -5.0, 1.0], 0.01, 0.45, None);
        assert!(ta > 0.45);
        assert!(matches!(
            interception_from_ball(&s, &det),
            Err(BallTrajectoryError::NoApex { .. })
        ));
        assert!(matches!(
            interception_from_ball(&s[..3], &det),
            Err(BallTrajectoryError::Invalid(_))
        ));
        let bad = BounceDetection { tol_m: -1.0, ..det };
        let e = interception_from_ball(&s, &bad).unwrap_err().to_string();
        assert!(e.contains("tol_m"), "{e}");
    }

    #[test]
    fn interception_set_counts_discards() {
        let planner = Planner::new(PlanConfig::default()).unwrap();
        // Reachable: bounce near y = 0.83, apex at (0.6, 0.03), 0.24 m below the shoulder.
        let good = ballistic([0.65, 2.4, 1.0], [-0.1, -6.0, 0.5], 1.0 / 180.0, 0.8, None).0;
        // Out of reach: far to the side.
        let far = ballistic([2.0, 2.4, 1.0], [0.0, -6.0, 0.5], 1.0 / 180.0, 0.8, None).0;
        let short = ballistic([0.65, 2.4, 1.0], [-0.1, -6.0, 0.5], 1.0 / 180.0, 0.2, None).0;
        let set = InterceptionSet::from_ball_trajectories(
            &planner,
            &[good, far, short],
            &BounceDetection::default(),
        );
        assert_eq!(set.reachable.len(), 1, "{set:?}");
        assert_eq!(set.source_index, vec![0]);
        assert_eq!((set.unreachable, set.no_interception), (1, 1));
    }

    #[test]
    fn without_replacement_each_interception_is_drawn_once_per_pass() {
        let planner = Planner::new(PlanConfig::default()).unwrap();
        let pool: Vec<Interception> = (0..7)
            .map(|k| Interception {
                point_world_m: [0.6 + 0.01 * k as f64, -0.1 + 0.03 * k as f64, 1.06],
                t_hit_s: 0.9,
            })
            .collect();
        let cfg = SamplerConfig {
            jitter_pos_m: 0.005,
            jitter_t_s: 0.005,
            ..SamplerConfig::default()
        };
        let s = ReferenceSampler::new(planner.clone(), pool.clone(), cfg).unwrap();
        let mut rng = lbic_core::rng_for(3, "sampler-test");
        let drawn = s.sample(&mut rng, 7).unwrap();
        let mut idx: Vec<usize> = drawn.iter().map(|r| r.pool_index).collect();
        assert_ne!(
            idx,
            (0..7).collect::<Vec<_>>(),
            "a permutation, not the pool's order"
        );
        idx.sort_unstable();
        assert_eq!(idx, (0..7).collect::<Vec<_>>(), "each interception once");
        // 17 draws: two full passes and 3 of a third, no interception more than 3 times.
        let mut rng = lbic_core::rng_for(4, "sampler-test");
        let many = s.sample(&mut rng, 17).unwrap();
        let count = |i: usize| many.iter().filter(|r| r.pool_index == i).count();
        assert!((0..7).all(|i| (2..=3).contains(&count(i))));
        for pass in many[..14].chunks(7) {
            let mut p: Vec<usize> = pass.iter().map(|r| r.pool_index).collect();
            p.sort_unstable();
            assert_eq!(p, (0..7).collect::<Vec<_>>());
        }
        // With replacement (the earlier sampler) 7 draws from 7 repeat one almost surely:
        // with this seed they do.
        let with = ReferenceSampler::new(
            planner,
            pool,
            SamplerConfig {
                with_replacement: true,
                ..cfg
            },
        )
        .unwrap();
        let mut rng = lbic_core::rng_for(3, "sampler-test");
        let mut w: Vec<usize> = with
            .sample(&mut rng, 7)
            .unwrap()
            .iter()
            .map(|r| r.pool_index)
            .collect();
        w.sort_unstable();
        w.dedup();
        assert!(w.len() < 7, "{w:?}");
    }

    #[test]
    fn sampler_is_seeded_and_deterministic() {
        let planner = Planner::new(PlanConfig::default()).unwrap();
        let g = planner.config().geometry;
        let pool: Vec<Interception> = [[0.65, 0.1, 1.05], [0.6, -0.15, 1.08], [0.7, 0.0, 1.1]]
            .iter()
            .map(|p| Interception {
                point_world_m: *p,
                t_hit_s: 0.9,
            })
            .collect();
        let _ = g;
        let cfg = SamplerConfig {
            jitter_pos_m: 0.01,
            jitter_t_s: 0.01,
            ..SamplerConfig::default()
        };
        let s = ReferenceSampler::new(planner, pool, cfg).unwrap();
        let a = s.sample(&mut StdRng::seed_from_u64(5), 8).unwrap();
        let b = s.sample(&mut StdRng::seed_from_u64(5), 8).unwrap();
        let c = s.sample(&mut StdRng::seed_from_u64(6), 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), 8);
        for r in &a {
            assert_eq!(r.plan.cylinder.t_hit_s(), Some(r.interception.t_hit_s));
        }
        assert!(
            ReferenceSampler::new(
                Planner::new(PlanConfig::default()).unwrap(),
                vec![],
                SamplerConfig::default()
            )
            .is_err()
        );
    }

    #[test]
    fn parser_names_bad_fields() {
        let ok = "index,t_go_s,x_m,y_m,z_m,speed_mps,split\n0,0.9,1.0,0.2,0.2,4.0,train\n";
        let rows = parse_pamy1_interceptions(ok, "mem").unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].split, Split::Train);
        let bad = "index,t_go_s,x_m,y_m,z_m,speed_mps,split\n0,abc,1.0,0.2,0.2,4.0,train\n";
        let e = parse_pamy1_interceptions(bad, "mem")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t_go_s") && e.contains("mem:2"), "{e}");
        let missing = "index,t_go_s,x_m,y_m,speed_mps,split\n";
        let e = parse_pamy1_interceptions(missing, "mem")
            .unwrap_err()
            .to_string();
        assert!(e.contains("z_m"), "{e}");
    }
}
