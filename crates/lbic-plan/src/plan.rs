//! The interception plan in the cylinder frame `c = (theta, eta, xi)` (paper Sect. 3.1)
//! and its re-planning.
//!
//! Each coordinate `tau = c - c_rest` (relative to the start of the trajectory, the rest
//! posture) is planned per segment with [`Segment::solve`], minimising
//! `∫ jerk^2 + alpha^6 tau^2`:
//!
//! | segment | span | start | end |
//! |---|---|---|---|
//! | go   | `[t0, T1]` | rest (or the re-plan state) | interception: `c_hit`, `deta = dxi = 0`, `eta dtheta = ±v_hit`, `ddc = 0` |
//! | back | `[T1, T1 + T2]` | interception state | rest, `dc = ddc = 0` |
//! | hold | `[T1 + T2, T1 + T2 + T3]` | rest | rest |
//!
//! Time is plan time in s from the start of the first plan (the launch). Re-planning
//! from time `t` starts from the previous plan's `(c, dc, ddc)(t)`, keeps the later via
//! points (rest `T2` after the new interception, then the hold) and keeps the origin
//! `c_rest` of `tau`; by the principle of optimality a re-plan towards an unchanged
//! target reproduces the previous plan (tested). (The authors' code re-based `tau` on
//! the re-plan start, which changes the penalty term's reference; we do not.)

use lbic_arm::Kin3;
use lbic_arm::cylinder::{cylinder_from_joint, cylinder_from_world, joint_from_cylinder};

use crate::config::{MAX_REFERENCE_SAMPLES, MAX_T_HIT_S, PlanConfig};
use crate::error::PlanError;
use crate::reference::{JointReference, RefSample};
use crate::segment::{BLOCK, BlockTables, Kin1, Segment};

/// Grid points within this many sample periods of a knot count as on the knot.
const GRID_EPS: f64 = 1e-9;

/// Samples per block of [`Planner::reference`]'s vectorised inverse kinematics.
const LANES: usize = 4;

/// Samples per chunk of [`Planner::reference`]: the chunk's working rows (fifteen rows,
/// 7.7 kB) and its output rows (8 kB) stay in the L1 cache.
const CHUNK: usize = 64;

/// Longest plan (samples) whose working rows [`Planner::reference`] keeps between calls.
const SCRATCH_MAX_SAMPLES: usize = 4096;

thread_local! {
    /// [`Planner::reference`]'s working rows, reused between plans on a thread.
    static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A sample of [`Planner::reference`] this close to a joint range (rad) is recomputed by
/// [`Planner::reference_exact`] (the fast path's angles differ from it by ~1e-15 rad).
const LIMIT_MARGIN_RAD: f64 = 1e-9;

/// Sample indices of a plan (see `Planner::grid`).
struct Grid {
    k0: i64,
    n: usize,
    /// Per segment: `[a, b)` relative to `k0` and the local time of sample `a`, s.
    ranges: [(usize, usize, f64); 3],
}

/// The constants of [`Planner::reference`]'s inverse kinematics and checks.
struct IkRows {
    origin: [f64; 3],
    ik: lbic_arm::cylinder::PlanarIkConsts,
    /// Bounds of `d^2 = eta^2 + xi^2` (the reach, 1e-9 relative inside).
    d2_lo: f64,
    d2_hi: f64,
    /// The joint ranges, [`LIMIT_MARGIN_RAD`] inside.
    q_lo: [f64; 3],
    q_hi: [f64; 3],
}

impl IkRows {
    fn new(p: &Planner) -> Self {
        let g = &p.cfg.geometry;
        let (reach_lo, reach_hi) = ((g.l1_m - g.l2_m).abs(), g.l1_m + g.l2_m);
        let l = &p.cfg.limits;
        Self {
            origin: p.origin,
            ik: lbic_arm::cylinder::PlanarIkConsts::new(g),
            d2_lo: reach_lo * reach_lo * (1.0 + 1e-9),
            d2_hi: reach_hi * reach_hi * (1.0 - 1e-9),
            q_lo: std::array::from_fn(|d| l.min_rad[d] + LIMIT_MARGIN_RAD),
            q_hi: std::array::from_fn(|d| l.max_rad[d] - LIMIT_MARGIN_RAD),
        }
    }

    /// The IK of the first `m` samples of the cylinder rows `cyl[c] = [pos, vel, acc]`
    /// (relative to the origin) into `joint = [q1, q2, dq1, dq2, ddq1, ddq2]`, and the
    /// checks of the first `valid` of them: `false` if any is near a failure (reach,
    /// `sin q2`, the joint ranges, a non-finite value). One loop with no branch and no
    /// call, which the compiler turns into SIMD code.
    #[inline(always)]
    fn run(
        &self,
        cyl: &[[&mut [f64]; 3]; 3],
        joint: &mut [&mut [f64]; 6],
        m: usize,
        valid: usize,
    ) -> bool {
        let o = self.origin;
        let [[th, dth, ddth], [eta, deta, ddeta], [xi, dxi, ddxi]] = cyl;
        let (th, dth, ddth) = (&th[..m], &dth[..m], &ddth[..m]);
        let (eta, deta, ddeta) = (&eta[..m], &deta[..m], &ddeta[..m]);
        let (xi, dxi, ddxi) = (&xi[..m], &dxi[..m], &ddxi[..m]);
        let [q1, q2, dq1, dq2, ddq1, ddq2] = joint;
        let (q1, q2, dq1, dq2, ddq1, ddq2) = (
            &mut q1[..m],
            &mut q2[..m],
            &mut dq1[..m],
            &mut dq2[..m],
            &mut ddq1[..m],
            &mut ddq2[..m],
        );
        let (q_lo, q_hi) = (self.q_lo, self.q_hi);
        let mut bad = 0u64;
        for k in 0..m {
            let r = lbic_arm::cylinder::planar_from_cylinder_lane(
                &self.ik,
                [eta[k] + o[1], xi[k] + o[2]],
                [deta[k], dxi[k]],
                [ddeta[k], ddxi[k]],
            );
            let t = th[k] + o[0];
            (q1[k], q2[k]) = (r.q[0], r.q[1]);
            (dq1[k], dq2[k]) = (r.dq[0], r.dq[1]);
            (ddq1[k], ddq2[k]) = (r.ddq[0], r.ddq[1]);
            // Written so that NaN fails every test (comparisons with NaN are false).
            let finite = (r.dq[0].abs() <= f64::MAX)
                & (r.dq[1].abs() <= f64::MAX)
                & (r.ddq[0].abs() <= f64::MAX)
                & (r.ddq[1].abs() <= f64::MAX)
                & (dth[k].abs() <= f64::MAX)
                & (ddth[k].abs() <= f64::MAX);
            let ok = (r.d2_m2 >= self.d2_lo)
                & (r.d2_m2 <= self.d2_hi)
                & (r.sin_q2 >= 1e-8)
                & (t >= q_lo[0])
                & (t <= q_hi[0])
                & (r.q[0] >= q_lo[1])
                & (r.q[0] <= q_hi[1])
                & (r.q[1] >= q_lo[2])
                & (r.q[1] <= q_hi[2])
                & finite;
            // The padding past `valid` (the closed form continued) is not checked.
            bad |= u64::from(!ok & (k < valid));
        }
        bad == 0
    }
}

/// The rows [`RefSample`]s are built from: one chunk of [`Planner::reference`]'s
/// working rows, cut to the chunk's length (so that the compiler sees every index in
/// range), with the origin and the rest posture.
struct OutRows<'a> {
    th: &'a [f64],
    dth: &'a [f64],
    ddth: &'a [f64],
    eta: &'a [f64],
    xi: &'a [f64],
    q: [&'a [f64]; 6],
    origin: [f64; 3],
    rest_q: [f64; 3],
}

impl<'a> OutRows<'a> {
    #[inline(always)]
    fn new(
        cyl: &'a [[&mut [f64]; 3]; 3],
        joint: &'a [&mut [f64]; 6],
        cnt: usize,
        origin: [f64; 3],
        rest_q: [f64; 3],
    ) -> Self {
        let [[th, dth, ddth], [eta, _, _], [xi, _, _]] = cyl;
        Self {
            th: &th[..cnt],
            dth: &dth[..cnt],
            ddth: &ddth[..cnt],
            eta: &eta[..cnt],
            xi: &xi[..cnt],
            q: std::array::from_fn(|i| &joint[i][..cnt]),
            origin,
            rest_q,
        }
    }

    /// Appends the rows' samples (grid indices `k_first..`) to `out`, as
    /// [`Self::sample`] builds them, four at a time: the sixteen fields of four samples
    /// as four 4x4 transposes of vector registers, stored as whole rows (`RefSample` is
    /// 16 consecutive `f64`, `repr(C)`). The same IEEE operations as [`Self::sample`]
    /// (so the same values bit for bit, tested), a quarter of the stores.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn push_avx2(&self, k_first: i64, dt: f64, out: &mut Vec<RefSample>) {
        use std::arch::x86_64::{
            __m256d, _mm256_add_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_permute2f128_pd,
            _mm256_set_pd, _mm256_set1_pd, _mm256_storeu_pd, _mm256_sub_pd, _mm256_unpackhi_pd,
            _mm256_unpacklo_pd,
        };
        let cnt = self.th.len();
        let quads = cnt / 4;
        out.reserve(cnt);
        let base = out.len();
        let spare = out.spare_capacity_mut();
        if spare.len() < 4 * quads {
            return;
        }
        let dst = spare.as_mut_ptr().cast::<f64>();
        let [q1, q2, dq1, dq2, ddq1, ddq2] = self.q;
        let (o, r) = (self.origin, self.rest_q);
        let (o0, o1, o2) = (
            _mm256_set1_pd(o[0]),
            _mm256_set1_pd(o[1]),
            _mm256_set1_pd(o[2]),
        );
        let (r0, r1, r2) = (
            _mm256_set1_pd(r[0]),
            _mm256_set1_pd(r[1]),
            _mm256_set1_pd(r[2]),
        );
        let vdt = _mm256_set1_pd(dt);
        let lane_idx = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
        // Rows A..D (four samples each) to four samples' [A, B, C, D].
        let tr = |a: __m256d, b: __m256d, c: __m256d, d: __m256d| {
            let (t0, t1) = (_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b));
            let (t2, t3) = (_mm256_unpacklo_pd(c, d), _mm256_unpackhi_pd(c, d));
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
            ]
        };
        for qd in 0..quads {
            let j = 4 * qd;
            // SAFETY: every row holds cnt >= j + 4 values.
            let ld = |row: &[f64]| unsafe { _mm256_loadu_pd(row.as_ptr().add(j)) };
            // (k + i) as f64 = k as f64 + i exactly (integers far below 2^53): one
            // conversion per four samples.
            let k = k_first + j as i64;
            let ts = _mm256_mul_pd(_mm256_add_pd(_mm256_set1_pd(k as f64), lane_idx), vdt);
            let t = _mm256_add_pd(ld(self.th), o0);
            let (a1, a2) = (ld(q1), ld(q2));
            let groups = [
                tr(ts, t, a1, a2),
                tr(
                    _mm256_sub_pd(t, r0),
                    _mm256_sub_pd(a1, r1),
                    _mm256_sub_pd(a2, r2),
                    ld(self.dth),
                ),
                tr(ld(dq1), ld(dq2), ld(self.ddth), ld(ddq1)),
                tr(
                    ld(ddq2),
                    t,
                    _mm256_add_pd(ld(self.eta), o1),
                    _mm256_add_pd(ld(self.xi), o2),
                ),
            ];
            for (g, rows) in groups.iter().enumerate() {
                for (s, v) in rows.iter().enumerate() {
                    // SAFETY: sample j + s < 4 quads fits in the spare capacity (checked
                    // above); field offset 4 g of 16.
                    unsafe { _mm256_storeu_pd(dst.add(16 * (j + s) + 4 * g), *v) };
                }
            }
        }
        // SAFETY: the first 4 quads spare rows are initialised (all sixteen fields of
        // each, above), and fit in the capacity.
        unsafe { out.set_len(base + 4 * quads) };
        for j in 4 * quads..cnt {
            out.push(self.sample(k_first + j as i64, dt, j));
        }
    }

    /// The sample of row `j` at grid index `k` (plan time `k dt`), as
    /// [`Planner::reference_exact`] builds it.
    #[inline(always)]
    fn sample(&self, k: i64, dt: f64, j: usize) -> RefSample {
        let (o, r) = (self.origin, self.rest_q);
        let [q1, q2, dq1, dq2, ddq1, ddq2] = self.q;
        let t = self.th[j] + o[0];
        RefSample {
            t_s: k as f64 * dt,
            q_rad: [t, q1[j], q2[j]],
            q_rel_rad: [t - r[0], q1[j] - r[1], q2[j] - r[2]],
            dq_radps: [self.dth[j], dq1[j], dq2[j]],
            ddq_radps2: [self.ddth[j], ddq1[j], ddq2[j]],
            cyl: [t, self.eta[j] + o[1], self.xi[j] + o[2]],
        }
    }
}

/// An interception request: where (world frame) and when (plan time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HitTarget {
    /// Interception point in the world frame, m.
    pub point_world_m: [f64; 3],
    /// Interception time T1 in plan time (from the launch), s.
    pub t_hit_s: f64,
}

/// Role of a plan segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentKind {
    /// To the interception point.
    Go,
    /// Back to rest.
    Back,
    /// Hold at rest.
    Hold,
}

/// One time segment of a plan: three coordinate segments over `[t0_s, t1_s]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSegment {
    /// Role of the segment.
    pub kind: SegmentKind,
    /// Start, plan time, s.
    pub t0_s: f64,
    /// End, plan time, s.
    pub t1_s: f64,
    /// Solved segments of `tau = c - c_rest` for `[theta, eta, xi]` (local time `t - t0_s`).
    pub coords: [Segment; 3],
}

/// A solved plan in the cylinder frame: up to three segments (go, back, hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CylinderPlan {
    origin: [f64; 3],
    segs: [PlanSegment; 3],
    n: usize,
    hit: Option<(f64, [f64; 3])>,
}

impl CylinderPlan {
    /// The segments in time order.
    pub fn segments(&self) -> &[PlanSegment] {
        &self.segs[..self.n]
    }

    /// Start of the plan, s.
    pub fn t_start_s(&self) -> f64 {
        self.segs[0].t0_s
    }

    /// End of the plan (end of the hold), s.
    pub fn t_end_s(&self) -> f64 {
        self.segs[self.n - 1].t1_s
    }

    /// Time at which the arm is back at rest (end of the back segment), s.
    pub fn t_rest_s(&self) -> f64 {
        self.segments()
            .iter()
            .find(|s| s.kind == SegmentKind::Hold)
            .map_or(self.t_end_s(), |s| s.t0_s)
    }

    /// Interception time, s (None for a return-only plan).
    pub fn t_hit_s(&self) -> Option<f64> {
        self.hit.map(|h| h.0)
    }

    /// Interception point in cylinder coordinates `[theta rad, eta m, xi m]`.
    pub fn hit_cylinder(&self) -> Option<[f64; 3]> {
        self.hit.map(|h| h.1)
    }

    /// Cylinder coordinates of the rest posture (origin of `tau`).
    pub fn origin_cylinder(&self) -> [f64; 3] {
        self.origin
    }

    fn segment_at(&self, t_s: f64) -> &PlanSegment {
        let mut i = 0;
        while i + 1 < self.n && t_s >= self.segs[i + 1].t0_s {
            i += 1;
        }
        &self.segs[i]
    }

    /// `j`-th time derivative of `[theta, eta, xi]` at plan time `t_s` (absolute for
    /// `j = 0`); outside the span the first/last segment is extrapolated.
    pub fn derivative(&self, t_s: f64, j: usize) -> [f64; 3] {
        let s = self.segment_at(t_s);
        let lt = t_s - s.t0_s;
        let mut out: [f64; 3] = std::array::from_fn(|i| s.coords[i].derivative(lt, j));
        if j == 0 {
            for i in 0..3 {
                out[i] += self.origin[i];
            }
        }
        out
    }

    /// Cylinder state (absolute position, velocity, acceleration) at plan time `t_s`.
    pub fn state(&self, t_s: f64) -> Kin3 {
        let r = self.state_rel(t_s);
        Kin3 {
            pos: std::array::from_fn(|i| r[i].pos + self.origin[i]),
            vel: std::array::from_fn(|i| r[i].vel),
            acc: std::array::from_fn(|i| r[i].acc),
        }
    }

    /// State of `tau = c - c_rest` per coordinate at plan time `t_s`.
    pub fn state_rel(&self, t_s: f64) -> [Kin1; 3] {
        let s = self.segment_at(t_s);
        let lt = t_s - s.t0_s;
        std::array::from_fn(|i| s.coords[i].state(lt))
    }
}

/// A checked plan: the cylinder-frame solution and its sampled joint reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The closed-form solution (evaluate at any time; start of re-plans).
    pub cylinder: CylinderPlan,
    /// The joint reference on the `dt_s` grid, checked against the joint ranges.
    pub reference: JointReference,
}

/// The interception planner: validated [`PlanConfig`] plus the rest posture in the
/// cylinder frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Planner {
    cfg: PlanConfig,
    origin: [f64; 3],
    /// Sampling tables per segment kind (go, back, hold) and coordinate.
    tables: Box<[[BlockTables; 3]; 3]>,
}

impl Planner {
    /// Validates `cfg` and precomputes the rest posture's cylinder coordinates.
    pub fn new(cfg: PlanConfig) -> Result<Self, PlanError> {
        cfg.validate()?;
        let rest = Kin3 {
            pos: cfg.rest_q_rad,
            ..Kin3::default()
        };
        let origin = cylinder_from_joint(&cfg.geometry, &rest).pos;
        let a = &cfg.alpha;
        let dt = cfg.dt_s;
        let tables = Box::new([a.go, a.back, a.hold].map(|al| al.map(|x| BlockTables::new(x, dt))));
        Ok(Self {
            cfg,
            origin,
            tables,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PlanConfig {
        &self.cfg
    }

    /// Cylinder coordinates `[theta, eta, xi]` of the rest posture.
    pub fn rest_cylinder(&self) -> [f64; 3] {
        self.origin
    }

    /// Checks an interception point: finite, at least `min_eta_m` from the vertical axis,
    /// inside the reach of the arm (IK on the elbow branch `q2 >= 0`) and inside the joint
    /// ranges. Returns its cylinder coordinates and joint angles.
    pub fn check_point(&self, point_world_m: &[f64; 3]) -> Result<([f64; 3], [f64; 3]), PlanError> {
        let unreachable = |reason: String| PlanError::Unreachable {
            point_world_m: *point_world_m,
            reason,
        };
        if point_world_m.iter().any(|v| !v.is_finite()) {
            return Err(unreachable("coordinates not finite".into()));
        }
        let c = cylinder_from_world(&self.cfg.geometry, point_world_m);
        if c[1] < self.cfg.min_eta_m {
            return Err(unreachable(format!(
                "radius eta = {:.4} m from the vertical shoulder axis is below min_eta_m = {} m by {:.4} m",
                c[1],
                self.cfg.min_eta_m,
                self.cfg.min_eta_m - c[1]
            )));
        }
        let j = joint_from_cylinder(
            &self.cfg.geometry,
            &Kin3 {
                pos: c,
                ..Kin3::default()
            },
        )
        .map_err(|e| unreachable(e.to_string()))?;
        Ok((c, j.pos))
    }

    fn check_target(&self, t_now_s: f64, target: &HitTarget) -> Result<[f64; 3], PlanError> {
        if !target.t_hit_s.is_finite() {
            return Err(PlanError::invalid(
                "t_hit_s",
                target.t_hit_s,
                "must be finite (s)",
            ));
        }
        if target.t_hit_s > MAX_T_HIT_S {
            return Err(PlanError::invalid(
                "t_hit_s",
                target.t_hit_s,
                &format!(
                    "must be at most {MAX_T_HIT_S} s (plan time from the launch; a ball flight lasts a second or two)"
                ),
            ));
        }
        let left = target.t_hit_s - t_now_s;
        if left < self.cfg.min_segment_s || left <= 0.0 {
            return Err(PlanError::TooLate {
                t_now_s,
                t_hit_s: target.t_hit_s,
                left_s: left,
                min_segment_s: self.cfg.min_segment_s,
            });
        }
        let (c, q) = self.check_point(&target.point_world_m)?;
        self.check_limits(&q, target.t_hit_s)?;
        Ok(c)
    }

    /// The worst joint-range violation of `q` as an error at time `t_s`.
    fn check_limits(&self, q: &[f64; 3], t_s: f64) -> Result<(), PlanError> {
        let mut worst: Option<PlanError> = None;
        let mut worst_excess = 0.0;
        self.track_limits(q, t_s, &mut worst, &mut worst_excess);
        worst.map_or(Ok(()), Err)
    }

    fn track_limits(
        &self,
        q: &[f64; 3],
        t_s: f64,
        worst: &mut Option<PlanError>,
        worst_excess: &mut f64,
    ) {
        let l = &self.cfg.limits;
        for d in 0..3 {
            let (lo, hi) = (l.min_rad[d], l.max_rad[d]);
            let (excess, bound) = if q[d] < lo {
                (lo - q[d], lo)
            } else if q[d] > hi {
                (q[d] - hi, hi)
            } else {
                continue;
            };
            if excess > *worst_excess {
                *worst_excess = excess;
                *worst = Some(PlanError::JointLimit {
                    dof: d,
                    t_s,
                    value_rad: q[d],
                    bound_rad: bound,
                    excess_rad: excess,
                    excess_deg: excess.to_degrees(),
                });
            }
        }
    }

    /// Builds the segments from `start` (relative state) at `t0` towards an optional
    /// interception, then back to rest at `t_rest`, then the hold until `t_end`.
    fn build(
        &self,
        t0: f64,
        start: [Kin1; 3],
        hit: Option<(f64, [f64; 3])>,
        t_rest: f64,
        t_end: f64,
    ) -> Result<CylinderPlan, PlanError> {
        let a = &self.cfg.alpha;
        let zero = [Kin1::default(); 3];
        let solve3 = |alpha: &[f64; 3], t0: f64, t1: f64, s: &[Kin1; 3], e: &[Kin1; 3], kind| {
            let d = t1 - t0;
            Ok::<PlanSegment, PlanError>(PlanSegment {
                kind,
                t0_s: t0,
                t1_s: t1,
                coords: [
                    Segment::solve(alpha[0], d, s[0], e[0])?,
                    Segment::solve(alpha[1], d, s[1], e[1])?,
                    Segment::solve(alpha[2], d, s[2], e[2])?,
                ],
            })
        };
        let mut out: [Option<PlanSegment>; 3] = [None; 3];
        let mut n = 0;
        let mut t = t0;
        let mut s = start;
        let mut hit_kept = None;
        if let Some((th, hc)) = hit
            && t0 < th
        {
            let sign = self.cfg.swing.sign(hc[0]);
            let hit_state = [
                Kin1 {
                    pos: hc[0] - self.origin[0],
                    vel: sign * self.cfg.v_hit_mps / hc[1],
                    acc: 0.0,
                },
                Kin1::at_rest(hc[1] - self.origin[1]),
                Kin1::at_rest(hc[2] - self.origin[2]),
            ];
            out[n] = Some(solve3(&a.go, t, th, &s, &hit_state, SegmentKind::Go)?);
            n += 1;
            t = th;
            s = hit_state;
            hit_kept = Some((th, hc));
        }
        if t < t_rest {
            out[n] = Some(solve3(&a.back, t, t_rest, &s, &zero, SegmentKind::Back)?);
            n += 1;
            t = t_rest;
            s = zero;
        }
        if t < t_end {
            out[n] = Some(solve3(&a.hold, t, t_end, &s, &zero, SegmentKind::Hold)?);
            n += 1;
        }
        let first = out[0].ok_or(PlanError::OutOfSpan {
            t_s: t0,
            t_start_s: t0,
            t_end_s: t_end,
        })?;
        let segs = [first, out[1].unwrap_or(first), out[2].unwrap_or(first)];
        Ok(CylinderPlan {
            origin: self.origin,
            segs,
            n,
            hit: hit_kept,
        })
    }

    /// Solves the interception plan from rest at time 0 (the launch): rest -> `target`
    /// at `target.t_hit_s` -> rest after `t_back_s` -> hold `t_hold_s`. Checks the
    /// interception point (reach, `min_eta_m`, joint ranges) but not the path; use
    /// [`Self::plan`] for the checked joint reference.
    pub fn plan_cylinder(&self, target: &HitTarget) -> Result<CylinderPlan, PlanError> {
        let hc = self.check_target(0.0, target)?;
        let t_rest = target.t_hit_s + self.cfg.t_back_s;
        self.build(
            0.0,
            [Kin1::default(); 3],
            Some((target.t_hit_s, hc)),
            t_rest,
            t_rest + self.cfg.t_hold_s,
        )
    }

    /// One full interception plan: [`Self::plan_cylinder`] plus the joint reference at
    /// `dt_s` through the IK, checked against the workspace and the joint ranges.
    pub fn plan(&self, target: &HitTarget) -> Result<Plan, PlanError> {
        let cylinder = self.plan_cylinder(target)?;
        let reference = self.reference(&cylinder)?;
        Ok(Plan {
            cylinder,
            reference,
        })
    }

    /// Re-plans from plan time `t_now_s` of `prev` (its state there, exactly).
    ///
    /// * `t_now_s` before `prev`'s interception: towards `target` (or `prev`'s own
    ///   interception if `None`), back to rest `t_back_s` after it, then the hold.
    /// * At or after `prev`'s interception (or `prev` return-only): only the return
    ///   and hold at `prev`'s times; a `target` is then an error
    ///   ([`PlanError::PastInterception`]).
    pub fn replan_cylinder(
        &self,
        prev: &CylinderPlan,
        t_now_s: f64,
        target: Option<&HitTarget>,
    ) -> Result<CylinderPlan, PlanError> {
        if !(t_now_s >= prev.t_start_s() && t_now_s < prev.t_end_s()) {
            return Err(PlanError::OutOfSpan {
                t_s: t_now_s,
                t_start_s: prev.t_start_s(),
                t_end_s: prev.t_end_s(),
            });
        }
        let start = prev.state_rel(t_now_s);
        match prev.hit {
            Some((th, hc)) if t_now_s < th => {
                let (th, hc) = match target {
                    Some(tg) => (tg.t_hit_s, self.check_target(t_now_s, tg)?),
                    None => (th, hc),
                };
                let t_rest = th + self.cfg.t_back_s;
                self.build(
                    t_now_s,
                    start,
                    Some((th, hc)),
                    t_rest,
                    t_rest + self.cfg.t_hold_s,
                )
            }
            _ => {
                if target.is_some() {
                    return Err(PlanError::PastInterception {
                        t_now_s,
                        t_hit_s: prev.t_hit_s().unwrap_or(prev.t_start_s()),
                    });
                }
                self.build(t_now_s, start, None, prev.t_rest_s(), prev.t_end_s())
            }
        }
    }

    /// One re-plan: [`Self::replan_cylinder`] plus its checked joint reference (grid
    /// points from `t_now_s` on).
    pub fn replan(
        &self,
        prev: &CylinderPlan,
        t_now_s: f64,
        target: Option<&HitTarget>,
    ) -> Result<Plan, PlanError> {
        let cylinder = self.replan_cylinder(prev, t_now_s, target)?;
        let reference = self.reference(&cylinder)?;
        Ok(Plan {
            cylinder,
            reference,
        })
    }

    /// The grid of `plan`: the first index `k0` of `t_k = k dt_s` in its span, the sample
    /// count, and per segment the index range `[a, b)` (relative to `k0`) and the local
    /// time of its first sample. Errors before anything is allocated if the span holds
    /// more than [`MAX_REFERENCE_SAMPLES`] (a plan built from a validated configuration
    /// holds at most ~300 001).
    fn grid(&self, plan: &CylinderPlan) -> Result<Grid, PlanError> {
        let dt = self.cfg.dt_s;
        let n_f = (plan.t_end_s() / dt + GRID_EPS).floor()
            - (plan.t_start_s() / dt - GRID_EPS).ceil()
            + 1.0;
        if !(n_f.is_finite() && n_f <= MAX_REFERENCE_SAMPLES as f64) {
            return Err(PlanError::TooManySamples {
                t_start_s: plan.t_start_s(),
                t_end_s: plan.t_end_s(),
                dt_s: dt,
                max: MAX_REFERENCE_SAMPLES,
            });
        }
        let k_of = |t: f64| (t / dt - GRID_EPS).ceil() as i64;
        let k0 = k_of(plan.t_start_s());
        let k_last = (plan.t_end_s() / dt + GRID_EPS).floor() as i64;
        let n = (k_last - k0 + 1).max(0) as usize;
        let mut ranges = [(0usize, 0usize, 0.0f64); 3];
        let segs = plan.segments();
        for (i, s) in segs.iter().enumerate() {
            let lo = k_of(s.t0_s).max(k0);
            let hi = if i + 1 == segs.len() {
                k_last + 1
            } else {
                k_of(s.t1_s).min(k_last + 1)
            };
            if hi > lo {
                ranges[i] = (
                    (lo - k0) as usize,
                    (hi - k0) as usize,
                    lo as f64 * dt - s.t0_s,
                );
            }
        }
        Ok(Grid { k0, n, ranges })
    }

    /// Samples `plan` on the grid `t_k = k dt_s` inside its span, maps every sample to
    /// joint space and checks DoF0-2 against the joint ranges (at the samples). The worst
    /// violation is reported.
    ///
    /// The fast path of [`Self::reference_exact`], per segment in chunks of up to 64
    /// samples that stay in the L1 cache: the samples in blocks of 8 in
    /// structure-of-arrays rows (exact block transitions, see `Segment::block_sampler`),
    /// the inverse kinematics without branches
    /// ([`lbic_arm::cylinder::planar_from_cylinder_lane`], a loop the compiler
    /// vectorises, with the polynomial `atan2` of [`lbic_arm::fastmath`]), the checks
    /// as one pass of flags, then the chunk's output rows (with AVX2: four rows at a
    /// time by register transposes). A segment at rest (the hold) is computed once and
    /// copied. Whenever a sample is near a failure (reach within 1e-9
    /// relative of its bounds, `sin q2 < 1e-8`, a joint within 1e-9 rad of its range, a
    /// non-finite value) the whole reference is recomputed by [`Self::reference_exact`],
    /// which returns the error (or, if the sample was only near, the exact reference):
    /// so the verdicts are those of the exact path, and accepted samples equal its
    /// samples to rounding (angles ~1e-15 rad; tested on random plans).
    pub fn reference(&self, plan: &CylinderPlan) -> Result<JointReference, PlanError> {
        let grid = self.grid(plan)?;
        // The padded sample count (np >= n); the working rows are fifteen rows of at most
        // CHUNK samples (theta, eta, xi, their rates and accelerations, then q1, q2, dq1,
        // dq2, ddq1, ddq2).
        let np = (grid.n + BLOCK).div_ceil(LANES) * LANES;
        // The thread's scratch for plans up to SCRATCH_MAX_SAMPLES, a buffer of its own
        // for longer ones (both at most 15 CHUNK values).
        let fast = if np <= SCRATCH_MAX_SAMPLES {
            SCRATCH.with(|cell| match cell.try_borrow_mut() {
                Ok(mut buf) => self.reference_dispatch(plan, &grid, np, &mut buf),
                Err(_) => self.reference_dispatch(plan, &grid, np, &mut Vec::new()),
            })
        } else {
            self.reference_dispatch(plan, &grid, np, &mut Vec::new())
        };
        match fast {
            Some(r) => Ok(r),
            None => self.reference_exact(plan),
        }
    }

    /// [`Self::reference_fast`] compiled for AVX2 when the CPU has it (four lanes instead
    /// of SSE2's two), else the baseline build. AVX2 without FMA: every lane performs the
    /// same IEEE operations in the same order in both builds, so the results are bitwise
    /// equal (tested), independent of the machine.
    fn reference_dispatch(
        &self,
        plan: &CylinderPlan,
        grid: &Grid,
        np: usize,
        buf: &mut Vec<f64>,
    ) -> Option<JointReference> {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above), the only requirement
            // of calling a function compiled with that target feature.
            return unsafe { self.reference_fast_avx2(plan, grid, np, buf) };
        }
        self.reference_fast(plan, grid, np, buf)
    }

    /// [`Self::reference_fast`] compiled with AVX2 enabled (no FMA).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn reference_fast_avx2(
        &self,
        plan: &CylinderPlan,
        grid: &Grid,
        np: usize,
        buf: &mut Vec<f64>,
    ) -> Option<JointReference> {
        self.reference_fast_with(plan, grid, np, buf, true)
    }

    /// The work of [`Self::reference`], in chunks of up to [`CHUNK`] samples whose
    /// working rows live in `buf` (resized to fifteen rows of `min(np, CHUNK)` samples
    /// rounded up to whole blocks, reused between calls; `np >= n` is the padded sample
    /// count); `None` if any sample is near a failure (the caller then runs the exact
    /// path), or if `plan` was not built with this planner's penalties.
    ///
    /// Per segment and chunk: the chunk's samples in blocks ([`Segment::block_sampler`];
    /// nine structure-of-arrays rows: theta, eta, xi, their rates and accelerations),
    /// the branch-free IK and the checks over the chunk ([`IkRows::run`], one loop the
    /// compiler vectorises), then the chunk's [`RefSample`] rows appended to the output:
    /// a chunk stays in the L1 cache from its sampling to its output rows. A segment at
    /// rest (rest to rest, every coefficient zero: the hold) has equal samples, so its
    /// first sample is computed once and copied.
    #[inline(always)]
    fn reference_fast(
        &self,
        plan: &CylinderPlan,
        grid: &Grid,
        np: usize,
        buf: &mut Vec<f64>,
    ) -> Option<JointReference> {
        self.reference_fast_with(plan, grid, np, buf, false)
    }

    /// [`Self::reference_fast`]; `avx2` (only from [`Self::reference_fast_avx2`]) writes
    /// the output rows with AVX2 transposes ([`OutRows::push_avx2`]: the same values).
    #[inline(always)]
    fn reference_fast_with(
        &self,
        plan: &CylinderPlan,
        grid: &Grid,
        np: usize,
        buf: &mut Vec<f64>,
        avx2: bool,
    ) -> Option<JointReference> {
        let dt = self.cfg.dt_s;
        let n = grid.n;
        if np < n {
            return None;
        }
        let rl = np.min(CHUNK).div_ceil(BLOCK) * BLOCK;
        if buf.len() < 15 * rl {
            buf.resize(15 * rl, 0.0);
        }
        let mut rows = buf[..15 * rl].chunks_exact_mut(rl);
        let mut next = || rows.next();
        let mut cyl = [
            [next()?, next()?, next()?],
            [next()?, next()?, next()?],
            [next()?, next()?, next()?],
        ];
        let mut joint = [next()?, next()?, next()?, next()?, next()?, next()?];
        let ik = IkRows::new(self);
        let (k0, o, rest_q) = (grid.k0, self.origin, self.cfg.rest_q_rad);
        #[cfg(not(target_arch = "x86_64"))]
        let _ = avx2;
        let mut samples: Vec<RefSample> = Vec::with_capacity(n);
        for (i, s) in plan.segments().iter().enumerate() {
            let (a, b, t_first) = grid.ranges[i];
            if b <= a {
                continue;
            }
            let kind = match s.kind {
                SegmentKind::Go => 0,
                SegmentKind::Back => 1,
                SegmentKind::Hold => 2,
            };
            let tabs = &self.tables[kind];
            // The segments' ranges are consecutive from 0 (see grid), and the tables
            // are those of the planner's penalties; else the exact path decides.
            if samples.len() != a || (0..3).any(|c| !tabs[c].matches(s.coords[c].alpha(), dt)) {
                return None;
            }
            let mut smp: [_; 3] =
                std::array::from_fn(|c| s.coords[c].block_sampler(&tabs[c], t_first));
            let at_rest = s.coords.iter().all(Segment::is_zero);
            let mut k = a;
            while k < b {
                // At rest: one block, whose first sample is every sample.
                let cnt = if at_rest { 1 } else { (b - k).min(rl) };
                let m = cnt.div_ceil(BLOCK) * BLOCK;
                for (smp, rows) in smp.iter_mut().zip(cyl.iter_mut()) {
                    let [p, v, ac] = rows;
                    let blocks = p[..m]
                        .as_chunks_mut::<BLOCK>()
                        .0
                        .iter_mut()
                        .zip(v[..m].as_chunks_mut::<BLOCK>().0)
                        .zip(ac[..m].as_chunks_mut::<BLOCK>().0);
                    for ((p, v), ac) in blocks {
                        smp.block([p, v, ac]);
                        smp.advance();
                    }
                }
                if !ik.run(&cyl, &mut joint, m, cnt) {
                    return None;
                }
                let out = OutRows::new(&cyl, &joint, cnt, o, rest_q);
                // (Plain pushes: an iterator's fold would be a call, compiled without
                // this function's target features.)
                if at_rest {
                    for kk in k..b {
                        samples.push(out.sample(k0 + kk as i64, dt, 0));
                    }
                    k = b;
                } else {
                    #[cfg(target_arch = "x86_64")]
                    if avx2 {
                        // SAFETY: `avx2` is true only when called from
                        // reference_fast_avx2, i.e. after the CPU was found to have AVX2.
                        unsafe { out.push_avx2(k0 + k as i64, dt, &mut samples) };
                        k += cnt;
                        continue;
                    }
                    for j in 0..cnt {
                        samples.push(out.sample(k0 + (k + j) as i64, dt, j));
                    }
                    k += cnt;
                }
            }
        }
        if samples.len() != n {
            return None;
        }
        Some(JointReference {
            dt_s: dt,
            rest_q_rad: rest_q,
            t_hit_s: plan.t_hit_s(),
            samples,
        })
    }

    /// The reference path of [`Self::reference`]: samples `plan` on the grid
    /// `t_k = k dt_s` inside its span ([`Segment::sample_into`]), maps every sample to
    /// joint space with [`lbic_arm::cylinder::joint_from_cylinder`] (checked reach and
    /// singularity, libm `atan2`) and checks DoF0-2 against the joint ranges. The worst
    /// violation is reported.
    pub fn reference_exact(&self, plan: &CylinderPlan) -> Result<JointReference, PlanError> {
        let dt = self.cfg.dt_s;
        let grid = self.grid(plan)?;
        let (k0, n) = (grid.k0, grid.n);
        let mut buf = vec![Kin1::default(); 3 * n];
        {
            let (b0, rest) = buf.split_at_mut(n);
            let (b1, b2) = rest.split_at_mut(n);
            let bufs = [b0, b1, b2];
            for (i, s) in plan.segments().iter().enumerate() {
                let (a, b, t_first) = grid.ranges[i];
                if b <= a {
                    continue;
                }
                for c in 0..3 {
                    s.coords[c].sample_into(t_first, dt, &mut bufs[c][a..b]);
                }
            }
        }
        let geom = &self.cfg.geometry;
        let rest = self.cfg.rest_q_rad;
        let mut samples = Vec::with_capacity(n);
        let mut worst = None;
        let mut worst_excess = 0.0;
        for k in 0..n {
            let t_s = (k0 + k as i64) as f64 * dt;
            let (x0, x1, x2) = (buf[k], buf[n + k], buf[2 * n + k]);
            let c = Kin3 {
                pos: [
                    x0.pos + self.origin[0],
                    x1.pos + self.origin[1],
                    x2.pos + self.origin[2],
                ],
                vel: [x0.vel, x1.vel, x2.vel],
                acc: [x0.acc, x1.acc, x2.acc],
            };
            let j = joint_from_cylinder(geom, &c).map_err(|cause| PlanError::PathUnreachable {
                t_s,
                cyl: c.pos,
                cause,
            })?;
            let finite = j
                .pos
                .iter()
                .chain(&j.vel)
                .chain(&j.acc)
                .all(|v| v.is_finite());
            if !finite {
                return Err(PlanError::NonFinite { t_s });
            }
            self.track_limits(&j.pos, t_s, &mut worst, &mut worst_excess);
            samples.push(RefSample {
                t_s,
                q_rad: j.pos,
                q_rel_rad: [j.pos[0] - rest[0], j.pos[1] - rest[1], j.pos[2] - rest[2]],
                dq_radps: j.vel,
                ddq_radps2: j.acc,
                cyl: c.pos,
            });
        }
        if let Some(e) = worst {
            return Err(e);
        }
        Ok(JointReference {
            dt_s: dt,
            rest_q_rad: rest,
            t_hit_s: plan.t_hit_s(),
            samples,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_arm::cylinder::world_from_cylinder;
    use proptest::prelude::*;

    fn planner() -> Planner {
        Planner::new(PlanConfig::default()).unwrap()
    }

    /// A target given in cylinder coordinates (theta rad, eta m, xi m).
    fn target_cyl(p: &Planner, c: [f64; 3], t_hit_s: f64) -> HitTarget {
        HitTarget {
            point_world_m: world_from_cylinder(&p.config().geometry, &c),
            t_hit_s,
        }
    }

    fn close(a: f64, b: f64, tol: f64, what: &str) {
        assert!(
            (a - b).abs() <= tol * b.abs().max(1.0),
            "{what}: {a} vs {b}"
        );
    }

    #[test]
    fn boundary_conditions_of_the_interception_plan() {
        let p = planner();
        for &c in &[[0.3, 0.65, -0.15], [-0.4, 0.7, -0.1], [0.0, 0.6, -0.12]] {
            let tg = target_cyl(&p, c, 0.9);
            let plan = p.plan_cylinder(&tg).unwrap();
            let rest = p.rest_cylinder();
            let s0 = plan.state(0.0);
            for i in 0..3 {
                close(s0.pos[i], rest[i], 1e-9, "start pos");
                close(s0.vel[i], 0.0, 1e-9, "start vel");
                close(s0.acc[i], 0.0, 1e-9, "start acc");
            }
            // Evaluate the go segment at its end (just before the knot) and the back segment
            // at its start: both must give the interception state.
            let go = plan.segments()[0];
            let back = plan.segments()[1];
            assert_eq!((go.kind, back.kind), (SegmentKind::Go, SegmentKind::Back));
            let sign = 1.0; // SwingDirection::TowardsNet
            for (seg, lt) in [(go, go.t1_s - go.t0_s), (back, 0.0)] {
                let k: [Kin1; 3] = std::array::from_fn(|i| seg.coords[i].state(lt));
                for i in 0..3 {
                    close(k[i].pos + rest[i], c[i], 1e-9, "hit pos");
                    close(k[i].acc, 0.0, 1e-9, "hit acc");
                }
                close(k[0].vel * c[1], sign * 5.0, 1e-9, "tangential speed");
                close(k[1].vel, 0.0, 1e-9, "radial vel");
                close(k[2].vel, 0.0, 1e-9, "vertical vel");
            }
            // The world point of the hit state is the target.
            let w = world_from_cylinder(&p.config().geometry, &plan.state(0.9).pos);
            for i in 0..3 {
                close(w[i], tg.point_world_m[i], 1e-9, "hit world point");
            }
            for &t in &[0.9 + 1.5, 0.9 + 1.5 + 0.1, 0.9 + 1.7] {
                let s = plan.state(t);
                for i in 0..3 {
                    close(s.pos[i], rest[i], 1e-9, "rest pos");
                    close(s.vel[i], 0.0, 1e-9, "rest vel");
                    close(s.acc[i], 0.0, 1e-9, "rest acc");
                }
            }
            assert_eq!(plan.t_hit_s(), Some(0.9));
            close(plan.t_end_s(), 2.6, 1e-12, "end");
            close(plan.t_rest_s(), 2.4, 1e-12, "rest time");
        }
    }

    #[test]
    fn reference_grid_csv_and_cross_checks() {
        let p = planner();
        let tg = target_cyl(&p, [0.25, 0.66, -0.14], 0.93);
        let plan = p.plan(&tg).unwrap();
        let r = &plan.reference;
        // 0..=263 samples: T_total = 2.63 s.
        assert_eq!(r.len(), 264);
        close(r.samples[0].t_s, 0.0, 0.0, "t0");
        close(r.samples[263].t_s, 2.63, 1e-12, "t_end");
        let g = &p.config().geometry;
        for s in &r.samples {
            for d in 0..3 {
                close(
                    s.q_rad[d] - p.config().rest_q_rad[d],
                    s.q_rel_rad[d],
                    1e-15,
                    "rel",
                );
            }
            let w1 = g.fk_world(&s.q_rad);
            let w2 = world_from_cylinder(g, &s.cyl);
            for i in 0..3 {
                close(w1[i], w2[i], 1e-12, "fk vs cylinder");
            }
            // Same as direct evaluation of the closed form.
            let c = plan.cylinder.state(s.t_s);
            for i in 0..3 {
                close(s.cyl[i], c.pos[i], 1e-10, "grid vs direct");
            }
        }
        // Rates vs finite differences of the sampled positions (central, 10 ms).
        for k in 1..r.len() - 1 {
            for d in 0..3 {
                let fd = (r.samples[k + 1].q_rad[d] - r.samples[k - 1].q_rad[d]) / 0.02;
                let an = r.samples[k].dq_radps[d];
                let acc = r.samples[k].ddq_radps2[d].abs() + 1.0;
                // O(dt^2) error of central differences ~ dt^2/6 * |dddq|.
                assert!(
                    (fd - an).abs() < 0.05 * acc,
                    "DoF{d} k {k}: fd {fd} an {an}"
                );
            }
        }
        let csv = r.to_csv();
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some(crate::reference::CSV_HEADER));
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), 264);
        assert!(rows.iter().all(|l| l.split(',').count() == 13));
        assert!(
            rows[0].starts_with("0.000000000,0.000000000,0.514884000,0.513349000,"),
            "{}",
            rows[0]
        );
    }

    #[test]
    fn replanning_is_continuous_and_consistent() {
        let p = planner();
        let tg = target_cyl(&p, [0.2, 0.65, -0.15], 0.9);
        let plan = p.plan(&tg).unwrap().cylinder;
        let moved = target_cyl(&p, [0.1, 0.7, -0.11], 0.95);
        for &t in &[0.0, 0.123_456, 0.3, 0.5, 0.85, 0.9, 1.2, 2.39, 2.45] {
            let target = if t < 0.9 { Some(&moved) } else { None };
            let re = p.replan(&plan, t, target).unwrap();
            let (a, b) = (plan.state(t), re.cylinder.state(t));
            for i in 0..3 {
                close(b.pos[i], a.pos[i], 1e-9, "replan pos");
                close(b.vel[i], a.vel[i], 1e-9, "replan vel");
                close(b.acc[i], a.acc[i], 1e-9, "replan acc");
            }
            assert!(re.reference.samples[0].t_s >= t - 1e-12);
            // Re-planning with the previous (unchanged) target reproduces the plan.
            let same = p.replan_cylinder(&plan, t, None).unwrap();
            for k in 0..=50 {
                let tt = t + (plan.t_end_s() - t) * k as f64 / 50.0;
                let (x, y) = (plan.state(tt), same.state(tt));
                for i in 0..3 {
                    close(y.pos[i], x.pos[i], 1e-9, "same-target pos");
                    close(y.vel[i], x.vel[i], 1e-8, "same-target vel");
                }
            }
            if t < 0.9 {
                // The new plan meets the moved target at its time.
                let hit = re.cylinder.state(0.95).pos;
                let want = p.check_point(&moved.point_world_m).unwrap().0;
                for i in 0..3 {
                    close(hit[i], want[i], 1e-9, "moved target");
                }
                close(re.cylinder.t_end_s(), 0.95 + 1.7, 1e-12, "moved end");
            } else {
                close(re.cylinder.t_end_s(), plan.t_end_s(), 1e-12, "return end");
            }
        }
        // A re-plan of a re-plan keeps working.
        let r1 = p.replan_cylinder(&plan, 0.3, Some(&moved)).unwrap();
        let r2 = p.replan_cylinder(&r1, 0.6, Some(&tg)).unwrap();
        close(r2.state(0.6).acc[0], r1.state(0.6).acc[0], 1e-9, "chain");
    }

    /// Largest differences of two references (angles absolute; rates and accelerations
    /// relative to max(|exact|, 1)), with the grids checked equal.
    fn ref_diff(fast: &JointReference, exact: &JointReference) -> [f64; 3] {
        assert_eq!(fast.samples.len(), exact.samples.len());
        assert_eq!(fast.t_hit_s, exact.t_hit_s);
        let mut worst = [0.0f64; 3];
        for (a, b) in fast.samples.iter().zip(&exact.samples) {
            assert_eq!(a.t_s, b.t_s);
            for d in 0..3 {
                worst[0] = worst[0]
                    .max((a.q_rad[d] - b.q_rad[d]).abs())
                    .max((a.q_rel_rad[d] - b.q_rel_rad[d]).abs())
                    .max((a.cyl[d] - b.cyl[d]).abs());
                worst[1] = worst[1]
                    .max((a.dq_radps[d] - b.dq_radps[d]).abs() / b.dq_radps[d].abs().max(1.0));
                worst[2] = worst[2].max(
                    (a.ddq_radps2[d] - b.ddq_radps2[d]).abs() / b.ddq_radps2[d].abs().max(1.0),
                );
            }
        }
        worst
    }

    #[test]
    fn proptest_fast_reference_equals_the_exact_path() {
        // Random plans and re-plans (reachable, out of reach, beyond the joint ranges):
        // the fast reference has the exact path's verdict (the same error, or Ok) and
        // every sample equal to it within 1e-12 rad (angles, cylinder coordinates) and
        // 1e-10 relative (rates, accelerations).
        let p = planner();
        let mut runner = lbic_core::testing::seeded_runner(400, 16);
        let strat = (
            -0.9f64..0.9,
            0.3f64..0.8,
            -0.5f64..0.25,
            0.35f64..1.4,
            0.0f64..1.0,
        );
        let (n_ok, n_err) = (std::cell::Cell::new(0usize), std::cell::Cell::new(0usize));
        let worst = std::cell::Cell::new([0.0f64; 3]);
        runner
            .run(&strat, |(th, d, xi, t_hit, frac)| {
                prop_assume!(d > xi.abs());
                let eta = (d * d - xi * xi).sqrt();
                let tg = target_cyl(&p, [th, eta, xi], t_hit);
                let Ok(c) = p.plan_cylinder(&tg) else {
                    return Ok(());
                };
                let re = p.replan_cylinder(&c, frac * c.t_end_s(), None);
                for plan in std::iter::once(c).chain(re.ok()) {
                    let (fast, exact) = (p.reference(&plan), p.reference_exact(&plan));
                    match (&fast, &exact) {
                        (Ok(f), Ok(e)) => {
                            n_ok.set(n_ok.get() + 1);
                            let w = ref_diff(f, e);
                            let mut all = worst.get();
                            for i in 0..3 {
                                all[i] = all[i].max(w[i]);
                            }
                            worst.set(all);
                            prop_assert!(w[0] < 1e-12 && w[1] < 1e-10 && w[2] < 1e-10, "{w:?}");
                        }
                        (Err(a), Err(b)) => {
                            n_err.set(n_err.get() + 1);
                            prop_assert_eq!(a.to_string(), b.to_string());
                        }
                        _ => prop_assert!(false, "verdicts differ: {fast:?} vs {exact:?}"),
                    }
                }
                Ok(())
            })
            .unwrap();
        assert!(
            n_ok.get() > 100 && n_err.get() > 10,
            "{} ok, {} errors",
            n_ok.get(),
            n_err.get()
        );
        eprintln!(
            "fast vs exact reference, worst differences (rad, rel, rel): {:?}",
            worst.get()
        );
    }

    #[test]
    fn fast_reference_on_fine_grids_and_long_plans_equals_the_exact_path() {
        // Other sample periods (the block tables per dt) and a plan longer than the
        // thread's scratch (its own buffer).
        for (dt, t_hold) in [(0.001, 0.2), (0.004, 0.2), (0.002, 6.0)] {
            let p = Planner::new(PlanConfig {
                dt_s: dt,
                t_hold_s: t_hold,
                ..PlanConfig::default()
            })
            .unwrap();
            let plan = p
                .plan_cylinder(&target_cyl(&p, [0.25, 0.66, -0.14], 0.93))
                .unwrap();
            let (f, e) = (
                p.reference(&plan).unwrap(),
                p.reference_exact(&plan).unwrap(),
            );
            let w = ref_diff(&f, &e);
            assert!(
                w[0] < 1e-12 && w[1] < 1e-10 && w[2] < 1e-10,
                "dt {dt}: {w:?}"
            );
            assert_eq!(f.len() > SCRATCH_MAX_SAMPLES, t_hold > 5.0);
        }
    }

    #[test]
    fn simd_builds_of_the_fast_reference_are_bitwise_equal() {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let p = planner();
            for (c, t) in [([0.3, 0.65, -0.15], 0.9), ([-0.2, 0.55, 0.05], 0.71)] {
                let plan = p.plan_cylinder(&target_cyl(&p, c, t)).unwrap();
                let grid = p.grid(&plan).unwrap();
                let np = (grid.n + BLOCK).div_ceil(LANES) * LANES;
                let base = p.reference_fast(&plan, &grid, np, &mut Vec::new()).unwrap();
                // SAFETY: AVX2 is present (checked above).
                let avx =
                    unsafe { p.reference_fast_avx2(&plan, &grid, np, &mut Vec::new()) }.unwrap();
                assert_eq!(base, avx);
            }
        }
    }

    #[test]
    fn proptest_simd_builds_of_the_fast_reference_are_bitwise_equal() {
        // Random plans and re-plans (chunks of every length, the at-rest hold, re-plans
        // starting mid-segment): the AVX2 build (vectorised row writer) and the baseline
        // build (scalar rows) agree bit for bit, and with the exact path's verdict.
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let p = planner();
            let mut runner = lbic_core::testing::seeded_runner(200, 61);
            let strat = (
                -0.6f64..0.6,
                0.45f64..0.75,
                -0.3f64..0.1,
                0.4f64..1.3,
                0.0f64..1.0,
            );
            let n_ok = std::cell::Cell::new(0usize);
            runner
                .run(&strat, |(th, d, xi, t_hit, frac)| {
                    prop_assume!(d > xi.abs());
                    let eta = (d * d - xi * xi).sqrt();
                    let Ok(c) = p.plan_cylinder(&target_cyl(&p, [th, eta, xi], t_hit)) else {
                        return Ok(());
                    };
                    let re = p.replan_cylinder(&c, frac * c.t_end_s(), None);
                    for plan in std::iter::once(c).chain(re.ok()) {
                        let grid = p.grid(&plan).unwrap();
                        let np = (grid.n + BLOCK).div_ceil(LANES) * LANES;
                        let base = p.reference_fast(&plan, &grid, np, &mut Vec::new());
                        // SAFETY: AVX2 is present (checked above).
                        let avx =
                            unsafe { p.reference_fast_avx2(&plan, &grid, np, &mut Vec::new()) };
                        prop_assert_eq!(&base, &avx);
                        if let Some(r) = &base {
                            n_ok.set(n_ok.get() + 1);
                            prop_assert_eq!(r.len(), grid.n);
                            for (a, b) in r.samples.iter().zip(&avx.unwrap().samples) {
                                let bits = |s: &RefSample| {
                                    let v = [s.t_s, s.q_rad[1], s.dq_radps[2], s.cyl[2]];
                                    v.map(f64::to_bits)
                                };
                                prop_assert_eq!(bits(a), bits(b));
                            }
                            prop_assert!(p.reference_exact(&plan).is_ok());
                        }
                    }
                    Ok(())
                })
                .unwrap();
            assert!(n_ok.get() > 100, "{} fast references", n_ok.get());
        }
    }

    #[test]
    fn replanning_errors_are_named() {
        let p = planner();
        let tg = target_cyl(&p, [0.2, 0.65, -0.15], 0.9);
        let plan = p.plan_cylinder(&tg).unwrap();
        assert!(matches!(
            p.replan_cylinder(&plan, 1.0, Some(&tg)),
            Err(PlanError::PastInterception { .. })
        ));
        let late = HitTarget {
            t_hit_s: 0.62,
            ..tg
        };
        let e = p.replan_cylinder(&plan, 0.6, Some(&late)).unwrap_err();
        assert!(matches!(e, PlanError::TooLate { .. }), "{e}");
        assert!(e.to_string().contains("min_segment_s"));
        assert!(matches!(
            p.replan_cylinder(&plan, 2.6, None),
            Err(PlanError::OutOfSpan { .. })
        ));
        assert!(matches!(
            p.replan_cylinder(&plan, -0.1, None),
            Err(PlanError::OutOfSpan { .. })
        ));
    }

    #[test]
    fn hit_times_beyond_the_flight_bound_are_refused_before_sampling() {
        let p = planner();
        for t in [1e9, 1e5, 10.0 + 1e-9] {
            let e = p
                .plan(&HitTarget {
                    point_world_m: [0.65, 0.1, 1.07],
                    t_hit_s: t,
                })
                .unwrap_err();
            let msg = e.to_string();
            assert!(
                msg.contains("`t_hit_s`") && msg.contains("at most 10 s"),
                "{msg}"
            );
        }
        // The longest plan a validated configuration allows still samples (at 100 Hz:
        // 10 + 10 + 10 s) and stays well under the sample bound.
        let long = Planner::new(PlanConfig {
            t_back_s: MAX_SEGMENT_S_TEST,
            t_hold_s: MAX_SEGMENT_S_TEST,
            ..PlanConfig::default()
        })
        .unwrap();
        let c = long
            .plan_cylinder(&HitTarget {
                point_world_m: [0.65, 0.1, 1.07],
                t_hit_s: MAX_T_HIT_S,
            })
            .unwrap();
        let n = ((c.t_end_s() - c.t_start_s()) / long.config().dt_s).round() as usize + 1;
        assert!(n <= MAX_REFERENCE_SAMPLES, "{n}");
    }

    const MAX_SEGMENT_S_TEST: f64 = crate::config::MAX_SEGMENT_S;

    #[test]
    fn unreachable_and_limit_errors_say_by_how_much() {
        let p = planner();
        let far = HitTarget {
            point_world_m: [0.9, 0.0, 1.0],
            t_hit_s: 0.9,
        };
        let e = p.plan(&far).unwrap_err();
        assert!(matches!(e, PlanError::Unreachable { .. }), "{e}");
        assert!(e.to_string().contains("out of reach"), "{e}");
        let axis = HitTarget {
            point_world_m: [0.05, 0.0, 0.6],
            t_hit_s: 0.9,
        };
        assert!(p.plan(&axis).unwrap_err().to_string().contains("min_eta_m"));
        // A far-right target: the back-swing of theta (to arrive moving towards +theta)
        // exceeds -85 deg.
        let left = target_cyl(&p, [-0.7, 0.6, -0.15], 0.9);
        match p.plan(&left).unwrap_err() {
            PlanError::JointLimit {
                dof,
                value_rad,
                bound_rad,
                excess_rad,
                t_s,
                ..
            } => {
                assert_eq!(dof, 0);
                close((value_rad - bound_rad).abs(), excess_rad, 1e-12, "excess");
                assert!(value_rad < bound_rad, "below the lower bound");
                assert!(excess_rad > 0.0 && t_s > 0.0 && t_s < 2.6);
            }
            e => panic!("unexpected {e}"),
        }
        let nan = HitTarget {
            point_world_m: [f64::NAN, 0.6, 1.0],
            t_hit_s: 0.9,
        };
        assert!(matches!(p.plan(&nan), Err(PlanError::Unreachable { .. })));
    }

    #[test]
    fn paper_variant_plans_too() {
        let p = Planner::new(PlanConfig {
            v_hit_mps: 2.0,
            ..PlanConfig::paper()
        })
        .unwrap();
        let tg = target_cyl(&p, [-0.1, 0.65, -0.15], 0.9);
        let plan = p.plan(&tg).unwrap();
        assert!(plan.cylinder.segments()[1].coords[1].uses_series());
        assert_eq!(plan.reference.len(), 261);
    }

    #[test]
    fn proptest_random_reachable_targets_never_fail_silently() {
        let p = planner();
        let lim = p.config().limits;
        let mut runner = lbic_core::testing::seeded_runner(300, 7);
        let strat = (
            -0.7f64..0.7,
            0.35f64..0.775,
            -0.45f64..0.2,
            0.4f64..1.3,
            0.05f64..0.95,
            (-0.03f64..0.03, -0.03f64..0.03, -0.03f64..0.03),
        );
        let n_ok = std::cell::Cell::new(0usize);
        runner
            .run(&strat, |(th, d, xi, t_hit, frac, (dx, dy, dz))| {
                prop_assume!(d > xi.abs());
                let eta = (d * d - xi * xi).sqrt();
                let tg = target_cyl(&p, [th, eta, xi], t_hit);
                let check = |res: &Result<Plan, PlanError>| -> Result<(), TestCaseError> {
                    match res {
                        Ok(plan) => {
                            for s in &plan.reference.samples {
                                let all = s.q_rad.iter().chain(&s.dq_radps).chain(&s.ddq_radps2);
                                prop_assert!(
                                    all.clone().all(|v| v.is_finite()),
                                    "NaN at {}",
                                    s.t_s
                                );
                                for d in 0..3 {
                                    prop_assert!(s.q_rad[d] >= lim.min_rad[d] - 1e-12);
                                    prop_assert!(s.q_rad[d] <= lim.max_rad[d] + 1e-12);
                                }
                            }
                        }
                        Err(PlanError::JointLimit {
                            value_rad,
                            bound_rad,
                            excess_rad,
                            ..
                        }) => {
                            prop_assert!(*excess_rad > 0.0);
                            prop_assert!(
                                ((value_rad - bound_rad).abs() - excess_rad).abs() < 1e-12
                            );
                        }
                        Err(PlanError::Unreachable { .. } | PlanError::PathUnreachable { .. }) => {}
                        Err(e) => prop_assert!(false, "unexpected error {e}"),
                    }
                    Ok(())
                };
                let res = p.plan(&tg);
                check(&res)?;
                if let Ok(plan) = &res {
                    n_ok.set(n_ok.get() + 1);
                    // Re-plan at a random time towards a slightly moved target.
                    let t_now = frac * plan.cylinder.t_end_s();
                    let moved = HitTarget {
                        point_world_m: [
                            tg.point_world_m[0] + dx,
                            tg.point_world_m[1] + dy,
                            tg.point_world_m[2] + dz,
                        ],
                        t_hit_s: t_hit + dz,
                    };
                    let target = (t_now < t_hit).then_some(&moved);
                    match p.replan(&plan.cylinder, t_now, target) {
                        Err(PlanError::TooLate { .. }) => {}
                        other => {
                            if let Ok(re) = &other {
                                let (a, b) = (plan.cylinder.state(t_now), re.cylinder.state(t_now));
                                for i in 0..3 {
                                    prop_assert!((a.pos[i] - b.pos[i]).abs() < 1e-9);
                                    prop_assert!(
                                        (a.vel[i] - b.vel[i]).abs()
                                            < 1e-9 * a.vel[i].abs().max(1.0)
                                    );
                                    prop_assert!(
                                        (a.acc[i] - b.acc[i]).abs()
                                            < 1e-9 * a.acc[i].abs().max(1.0)
                                    );
                                }
                            }
                            check(&other)?;
                        }
                    }
                }
                Ok(())
            })
            .unwrap();
        assert!(n_ok.get() > 50, "too few reachable cases: {}", n_ok.get());
    }
}
