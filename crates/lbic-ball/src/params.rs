//! Physical parameters of the ball, the table and the table impact.
//!
//! World frame (project convention): z up, shoulder at (0, 0, 1.21) m, table
//! 2.74 m (along y) x 1.525 m (along x) centred at (0.4, 1.57), top at
//! z = 0.775 m, net 0.1525 m high at y = 1.57; the launcher sits beyond the far
//! end (y ~ 3+) and shoots towards -y.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// The table impact of FACTS.md, identified by the authors in a frame whose flight
/// is along -y (as ours): `v+ = Gamma v-`, position unchanged.
pub const FACTS_GAMMA: [[f64; 3]; 3] = [
    [0.90089, 0.07471, -0.05945],
    [-0.00405, 0.56571, -0.05611],
    [-0.00940, -0.03824, -0.89372],
];

/// Parameters of the flight model
/// `dv/dt = -kd |v| v + km (w x v) - g e_z`, `dw/dt = -spin_decay w`.
///
/// Units: m, s, rad/s. `Default` = the authors' filter values of FACTS.md
/// (kd = 0.1062 1/m, km = 0.0057, g = 9.802 m/s^2, mass 2.7 g, radius 0.02 m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightParams {
    /// Gravitational acceleration g, m/s^2.
    pub g_mps2: f64,
    /// Quadratic drag coefficient kd, 1/m.
    pub kd_per_m: f64,
    /// Magnus coefficient km (dimensionless: acceleration km (w x v)).
    pub km: f64,
    /// Exponential spin decay rate, 1/s (`dw/dt = -spin_decay w`; slow).
    pub spin_decay_per_s: f64,
    /// Ball mass, kg.
    pub mass_kg: f64,
    /// Ball radius, m.
    pub radius_m: f64,
}

impl Default for FlightParams {
    fn default() -> Self {
        Self {
            g_mps2: 9.802,
            kd_per_m: 0.1062,
            km: 0.0057,
            spin_decay_per_s: 0.05,
            mass_kg: 0.0027,
            radius_m: 0.02,
        }
    }
}

impl FlightParams {
    /// The lab's ball model (Cd 0.47, air 1.18 kg/m^3): kd = 0.129 1/m.
    pub fn lab_ball_model() -> Self {
        Self {
            kd_per_m: 0.129,
            ..Self::default()
        }
    }

    /// Same parameters without drag and Magnus (a pure parabola).
    pub fn vacuum() -> Self {
        Self {
            kd_per_m: 0.0,
            km: 0.0,
            ..Self::default()
        }
    }

    /// Checks every field against its physical range.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check(
            self.g_mps2.is_finite() && self.g_mps2 > 0.0 && self.g_mps2 < 20.0,
            "flight.g_mps2",
            self.g_mps2,
            "in (0, 20)",
        )?;
        ParamError::check(
            self.kd_per_m.is_finite() && (0.0..1.0).contains(&self.kd_per_m),
            "flight.kd_per_m",
            self.kd_per_m,
            "in [0, 1)",
        )?;
        ParamError::check(
            self.km.is_finite() && self.km.abs() < 0.1,
            "flight.km",
            self.km,
            "|km| < 0.1",
        )?;
        ParamError::check(
            self.spin_decay_per_s.is_finite() && (0.0..10.0).contains(&self.spin_decay_per_s),
            "flight.spin_decay_per_s",
            self.spin_decay_per_s,
            "in [0, 10)",
        )?;
        ParamError::check(
            self.mass_kg.is_finite() && self.mass_kg > 0.0,
            "flight.mass_kg",
            self.mass_kg,
            "> 0",
        )?;
        ParamError::check(
            self.radius_m.is_finite() && self.radius_m > 0.0 && self.radius_m < 0.1,
            "flight.radius_m",
            self.radius_m,
            "in (0, 0.1)",
        )
    }
}

/// Table, net and floor geometry in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableGeometry {
    /// Centre of the table top, (x, y), m.
    pub center_xy_m: [f64; 2],
    /// Length along y, m (2.74).
    pub length_m: f64,
    /// Width along x, m (1.525).
    pub width_m: f64,
    /// Height of the table top, m (0.775).
    pub top_z_m: f64,
    /// Net height above the top, m (0.1525); the net lies in the plane y = center y.
    pub net_height_m: f64,
    /// How far the net extends beyond each side of the table, m (0.1525).
    pub net_overhang_m: f64,
    /// Floor height, m.
    pub floor_z_m: f64,
    /// If false the table top is an infinite plane (recorded data in unknown frames).
    pub bounded: bool,
}

impl Default for TableGeometry {
    fn default() -> Self {
        Self {
            center_xy_m: [0.4, 1.57],
            length_m: 2.74,
            width_m: 1.525,
            top_z_m: 0.775,
            net_height_m: 0.1525,
            net_overhang_m: 0.1525,
            floor_z_m: 0.0,
            bounded: true,
        }
    }
}

impl TableGeometry {
    /// An unbounded table plane at `top_z_m` without a net (frames of recorded data).
    pub fn plane(top_z_m: f64) -> Self {
        Self {
            top_z_m,
            net_height_m: 0.0,
            bounded: false,
            floor_z_m: top_z_m - 0.775,
            ..Self::default()
        }
    }

    /// True when (x, y) lies over the table top.
    pub fn over_table(&self, x: f64, y: f64) -> bool {
        !self.bounded
            || ((x - self.center_xy_m[0]).abs() <= 0.5 * self.width_m
                && (y - self.center_xy_m[1]).abs() <= 0.5 * self.length_m)
    }

    /// Checks the geometry.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check(
            self.center_xy_m.iter().all(|v| v.is_finite()),
            "table.center_xy_m",
            self.center_xy_m[0],
            "finite",
        )?;
        ParamError::check(
            self.length_m.is_finite() && self.length_m > 0.0,
            "table.length_m",
            self.length_m,
            "> 0",
        )?;
        ParamError::check(
            self.width_m.is_finite() && self.width_m > 0.0,
            "table.width_m",
            self.width_m,
            "> 0",
        )?;
        ParamError::check(
            self.top_z_m.is_finite(),
            "table.top_z_m",
            self.top_z_m,
            "finite",
        )?;
        ParamError::check(
            self.net_height_m.is_finite() && self.net_height_m >= 0.0,
            "table.net_height_m",
            self.net_height_m,
            ">= 0",
        )?;
        ParamError::check(
            self.net_overhang_m.is_finite() && self.net_overhang_m >= 0.0,
            "table.net_overhang_m",
            self.net_overhang_m,
            ">= 0",
        )?;
        ParamError::check(
            self.floor_z_m.is_finite() && self.floor_z_m < self.top_z_m,
            "table.floor_z_m",
            self.floor_z_m,
            "finite and below table.top_z_m",
        )
    }
}

/// Linear table impact `v+ = Gamma v- + K (r w-)`, position unchanged, spin
/// after the bounce `w+ = spin_keep w-`.
///
/// `gamma` is row-major (`gamma[i][j]` multiplies `v-_j` into `v+_i`); `spin_coupling`
/// K maps the rim speed `r w-` (m/s) into the velocity change (zero by default:
/// the paper neglects spin). Units: dimensionless.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImpactModel {
    /// Gamma, row-major 3x3.
    pub gamma: [[f64; 3]; 3],
    /// Spin coupling K, row-major 3x3, applied to `radius * w-`.
    pub spin_coupling: [[f64; 3]; 3],
    /// Fraction of the spin kept through the bounce.
    pub spin_keep: f64,
}

impl Default for ImpactModel {
    fn default() -> Self {
        Self {
            gamma: FACTS_GAMMA,
            spin_coupling: [[0.0; 3]; 3],
            spin_keep: 0.8,
        }
    }
}

impl ImpactModel {
    /// An impact model from a Gamma matrix (no spin coupling).
    pub fn from_gamma(gamma: Matrix3<f64>) -> Self {
        Self {
            gamma: mat_to_rows(&gamma),
            ..Self::default()
        }
    }

    /// Gamma as a matrix.
    pub fn gamma_matrix(&self) -> Matrix3<f64> {
        rows_to_mat(&self.gamma)
    }

    /// The velocity after the bounce, `Gamma v- + K (r w-)`.
    pub fn apply(&self, v: &Vector3<f64>, w: &Vector3<f64>, radius_m: f64) -> Vector3<f64> {
        self.gamma_matrix() * v + rows_to_mat(&self.spin_coupling) * (w * radius_m)
    }

    /// This model expressed for a flight heading `heading_rad` (angle of the
    /// horizontal flight direction from +x; our frame's -y is -pi/2).
    /// `Gamma' = R Gamma R^T` with R the rotation about z by `heading + pi/2`.
    pub fn rotated_to_heading(&self, heading_rad: f64) -> Self {
        let a = heading_rad + std::f64::consts::FRAC_PI_2;
        let r = Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
        Self {
            gamma: mat_to_rows(&(r * self.gamma_matrix() * r.transpose())),
            spin_coupling: mat_to_rows(&(r * rows_to_mat(&self.spin_coupling) * r.transpose())),
            spin_keep: self.spin_keep,
        }
    }

    /// Checks that every entry is finite and the normal restitution pulls the
    /// ball upwards (`gamma[2][2]` in (-1.2, 0)).
    pub fn validate(&self) -> Result<(), ParamError> {
        for row in self.gamma.iter().chain(self.spin_coupling.iter()) {
            for &v in row {
                ParamError::check(
                    v.is_finite() && v.abs() < 5.0,
                    "impact.gamma/spin_coupling entry",
                    v,
                    "finite with |.| < 5",
                )?;
            }
        }
        ParamError::check(
            self.gamma[2][2] < 0.0 && self.gamma[2][2] > -1.2,
            "impact.gamma[2][2]",
            self.gamma[2][2],
            "in (-1.2, 0) (the bounce sends the ball up)",
        )?;
        ParamError::check(
            self.spin_keep.is_finite() && (0.0..=1.0).contains(&self.spin_keep),
            "impact.spin_keep",
            self.spin_keep,
            "in [0, 1]",
        )
    }
}

/// Row-major array to matrix.
pub fn rows_to_mat(r: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    )
}

/// Matrix to row-major array.
pub fn mat_to_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_errors_name_fields() {
        FlightParams::default().validate().unwrap();
        TableGeometry::default().validate().unwrap();
        ImpactModel::default().validate().unwrap();
        let e = FlightParams {
            kd_per_m: -1.0,
            ..FlightParams::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("kd_per_m"));
        let t = TableGeometry::default();
        assert!(t.over_table(0.4, 0.21) && !t.over_table(0.4, 0.19));
    }

    #[test]
    fn rotation_to_own_heading_is_identity() {
        let m = ImpactModel::default();
        let r = m.rotated_to_heading(-std::f64::consts::FRAC_PI_2);
        for i in 0..3 {
            for j in 0..3 {
                assert!((m.gamma[i][j] - r.gamma[i][j]).abs() < 1e-12);
            }
        }
        // Flight along +x: the along-flight restitution 0.566 moves to gamma[0][0].
        let x = m.rotated_to_heading(0.0);
        assert!((x.gamma[0][0] - 0.56571).abs() < 1e-9 && (x.gamma[1][1] - 0.90089).abs() < 1e-9);
    }
}
