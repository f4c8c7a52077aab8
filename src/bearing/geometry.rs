//! Bearing geometry in SI units, with the validation every simulation relies on.

use crate::validation::number;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Steel: Young's modulus (Pa), Poisson's ratio and density (kg/m^3), MODEL.md §3 and §2.
pub const STEEL_YOUNG_PA: f64 = 208e9;
/// Poisson's ratio of bearing steel.
pub const STEEL_POISSON: f64 = 0.3;
/// Density of bearing steel (kg/m^3).
pub const STEEL_DENSITY_KG_M3: f64 = 7850.0;

/// What rolls between the rings; only ball bearings can be simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ElementKind {
    /// Deep-groove or angular-contact ball bearing (Hertz point contact).
    Ball,
    /// Cylindrical, tapered or spherical rollers (line contact): frequencies only.
    Roller,
}

/// The geometry of a rolling bearing, SI units (m, rad) throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Ball or roller bearing.
    pub kind: ElementKind,
    /// Number of rolling elements Z.
    pub balls: u32,
    /// Rolling element diameter D (m).
    pub ball_diameter_m: f64,
    /// Pitch diameter d_m (m).
    pub pitch_diameter_m: f64,
    /// Contact angle psi (rad).
    pub contact_angle_rad: f64,
    /// Inner groove radius over D, f_i (> 0.5).
    pub inner_groove_conformity: f64,
    /// Outer groove radius over D, f_o (> 0.5).
    pub outer_groove_conformity: f64,
    /// Total radial clearance gamma_0 (m).
    pub clearance_m: f64,
}

/// Default groove conformity f_i = f_o (MODEL.md §8).
pub const DEFAULT_GROOVE_CONFORMITY: f64 = 0.52;
/// The smallest total radial clearance (m): a negative value is a preload, an interference that
/// keeps every ball loaded (MODEL.md §10 [extension]), down to -20 um.
pub const MIN_CLEARANCE_M: f64 = -20e-6;

/// Default total radial clearance (m), MODEL.md §8.
pub const DEFAULT_CLEARANCE_M: f64 = 1e-6;

/// A geometry that cannot describe a bearing; `field` names the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct GeometryError {
    /// Geometry field name as in the request (`balls`, `ball_diameter_mm`, ...).
    pub field: &'static str,
    /// What is wrong, with the numbers and the limit.
    pub message: String,
}

impl GeometryError {
    fn new(field: &'static str, message: String) -> Self {
        Self { field, message }
    }
}

impl Geometry {
    /// A ball bearing with the default conformity and clearance, from millimetres and degrees.
    pub fn ball_mm(balls: u32, ball_diameter_mm: f64, pitch_diameter_mm: f64, contact_angle_deg: f64) -> Self {
        Self {
            kind: ElementKind::Ball,
            balls,
            ball_diameter_m: ball_diameter_mm * 1e-3,
            pitch_diameter_m: pitch_diameter_mm * 1e-3,
            contact_angle_rad: contact_angle_deg.to_radians(),
            inner_groove_conformity: DEFAULT_GROOVE_CONFORMITY,
            outer_groove_conformity: DEFAULT_GROOVE_CONFORMITY,
            clearance_m: DEFAULT_CLEARANCE_M,
        }
    }

    /// Every problem with this geometry (empty when it is valid), in field order.
    pub fn problems(&self) -> Vec<GeometryError> {
        let mut out = Vec::new();
        if self.balls < 3 {
            out.push(GeometryError::new(
                "balls",
                format!("{} rolling elements: at least 3 are needed to carry a load", self.balls),
            ));
        } else if self.balls > 100 {
            out.push(GeometryError::new("balls", format!("{} rolling elements exceeds the limit of 100", self.balls)));
        }
        let d = self.ball_diameter_m;
        let dm = self.pitch_diameter_m;
        if !(d.is_finite() && d > 0.0) {
            out.push(GeometryError::new(
                "ball_diameter_mm",
                format!("{} mm must be a positive number", number(d * 1e3)),
            ));
        } else if d > 0.2 {
            out.push(GeometryError::new(
                "ball_diameter_mm",
                format!("{} mm exceeds the limit of 200 mm", number(d * 1e3)),
            ));
        }
        if !(dm.is_finite() && dm > 0.0) {
            out.push(GeometryError::new(
                "pitch_diameter_mm",
                format!("{} mm must be a positive number", number(dm * 1e3)),
            ));
        } else if dm > 2.0 {
            out.push(GeometryError::new(
                "pitch_diameter_mm",
                format!("{} mm exceeds the limit of 2000 mm", number(dm * 1e3)),
            ));
        }
        if d.is_finite() && d > 0.0 && dm.is_finite() && dm > 0.0 {
            if d >= dm {
                out.push(GeometryError::new(
                    "ball_diameter_mm",
                    format!("{} mm must be smaller than the pitch diameter {} mm", number(d * 1e3), number(dm * 1e3)),
                ));
            } else if self.balls >= 3 {
                // Adjacent ball centres are 2 (d_m/2) sin(pi/Z) apart; the balls must not overlap.
                let spacing = dm * (PI / f64::from(self.balls)).sin();
                if d >= spacing {
                    out.push(GeometryError::new(
                        "balls",
                        format!(
                            "{} balls of {} mm do not fit on a {} mm pitch circle (centre spacing {:.3} mm)",
                            self.balls,
                            number(d * 1e3),
                            number(dm * 1e3),
                            spacing * 1e3
                        ),
                    ));
                }
            }
        }
        let psi = self.contact_angle_rad.to_degrees();
        if !(psi.is_finite() && (0.0..45.0).contains(&psi)) {
            out.push(GeometryError::new("contact_angle_deg", format!("{} deg must lie in [0, 45)", number(psi))));
        }
        for (field, f) in [
            ("inner_groove_conformity", self.inner_groove_conformity),
            ("outer_groove_conformity", self.outer_groove_conformity),
        ] {
            if !(f.is_finite() && f > 0.5 && f <= 0.6) {
                out.push(GeometryError::new(
                    field,
                    format!("{} must lie in (0.5, 0.6]: the groove radius must exceed the ball radius", number(f)),
                ));
            }
        }
        let c = self.clearance_m;
        if !(c.is_finite() && c >= MIN_CLEARANCE_M) {
            out.push(GeometryError::new(
                "clearance_um",
                format!(
                    "{} um is below {} um: a negative clearance is a preload (MODEL.md §10), at most 20 um of interference",
                    number(c * 1e6),
                    number(MIN_CLEARANCE_M * 1e6)
                ),
            ));
        } else if d.is_finite() && d > 0.0 && c > 0.05 * d {
            out.push(GeometryError::new(
                "clearance_um",
                format!("{} um exceeds 5 % of the ball diameter ({} um)", number(c * 1e6), number(0.05 * d * 1e6)),
            ));
        }
        out
    }

    /// Checks the geometry, returning the first problem.
    pub fn validate(&self) -> Result<(), GeometryError> {
        match self.problems().into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// g = D cos(psi) / d_m, the ratio every kinematic formula uses.
    pub fn diameter_ratio(&self) -> f64 {
        self.ball_diameter_m * self.contact_angle_rad.cos() / self.pitch_diameter_m
    }

    /// Ball radius r_b = D/2 (m).
    pub fn ball_radius_m(&self) -> f64 {
        0.5 * self.ball_diameter_m
    }

    /// Inner raceway contact radius r_in = (d_m - D)/2 (m).
    pub fn inner_race_radius_m(&self) -> f64 {
        0.5 * (self.pitch_diameter_m - self.ball_diameter_m)
    }

    /// Outer raceway contact radius R_out = (d_m + D)/2 (m).
    pub fn outer_race_radius_m(&self) -> f64 {
        0.5 * (self.pitch_diameter_m + self.ball_diameter_m)
    }

    /// Mass of one steel ball (kg).
    pub fn ball_mass_kg(&self) -> f64 {
        let r = self.ball_radius_m();
        STEEL_DENSITY_KG_M3 * 4.0 / 3.0 * PI * r * r * r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uer204() -> Geometry {
        Geometry::ball_mm(8, 7.92, 34.55, 0.0)
    }

    #[test]
    fn uer204_is_valid_and_radii_follow() {
        let g = uer204();
        assert!(g.problems().is_empty(), "{:?}", g.problems());
        assert!((g.inner_race_radius_m() - 13.315e-3).abs() < 1e-12);
        assert!((g.outer_race_radius_m() - 21.235e-3).abs() < 1e-12);
        // 7.92 mm steel ball: 7850 kg/m^3 x (4/3) pi (3.96 mm)^3 = 2.042 g
        assert!((g.ball_mass_kg() - 2.0419e-3).abs() < 1e-7, "{}", g.ball_mass_kg());
    }

    #[test]
    fn each_bad_field_is_named() {
        let mut g = uer204();
        g.balls = 2;
        assert_eq!(g.validate().unwrap_err().field, "balls");
        let mut g = uer204();
        g.balls = 20; // 20 x 7.92 mm on a 34.55 mm circle overlap
        let e = g.validate().unwrap_err();
        assert_eq!(e.field, "balls");
        assert!(e.message.contains("do not fit"), "{e}");
        let mut g = uer204();
        g.ball_diameter_m = 40e-3;
        assert_eq!(g.validate().unwrap_err().field, "ball_diameter_mm");
        let mut g = uer204();
        g.ball_diameter_m = f64::NAN;
        assert_eq!(g.validate().unwrap_err().field, "ball_diameter_mm");
        let mut g = uer204();
        g.contact_angle_rad = 45f64.to_radians();
        assert_eq!(g.validate().unwrap_err().field, "contact_angle_deg");
        let mut g = uer204();
        g.outer_groove_conformity = 0.5;
        assert_eq!(g.validate().unwrap_err().field, "outer_groove_conformity");
        let mut g = uer204();
        g.clearance_m = -21e-6;
        assert_eq!(g.validate().unwrap_err().field, "clearance_um");
    }

    #[test]
    fn all_problems_are_reported_together() {
        let mut g = uer204();
        g.balls = 1;
        g.contact_angle_rad = -0.1;
        g.inner_groove_conformity = 0.4;
        let fields: Vec<_> = g.problems().iter().map(|e| e.field).collect();
        assert_eq!(fields, ["balls", "contact_angle_deg", "inner_groove_conformity"]);
    }
}
