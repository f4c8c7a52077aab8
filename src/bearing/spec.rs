//! The bearing as a request names it: a catalog designation or an explicit geometry in
//! engineering units. Shared by the simulation request, the analysis request and the CLI.

use super::catalog::{self, CatalogEntry};
use super::geometry::{DEFAULT_CLEARANCE_M, DEFAULT_GROOVE_CONFORMITY, ElementKind, Geometry};
use crate::validation::{FieldError, FieldErrors, quote};
use serde::{Deserialize, Serialize};

/// An explicit bearing geometry in engineering units (the unit is in each field name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"balls": 8, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 34.55}))]
pub struct GeometrySpec {
    /// `ball` (default) or `roller`; roller bearings get frequencies but no simulation.
    #[serde(default = "default_kind")]
    pub kind: ElementKind,
    // The bounds below are the fixed ones of `Geometry::problems` and `GeometrySpec::to_geometry`
    // (tests/integration/http_openapi.rs holds the two to each other).
    /// Number of rolling elements Z (they must also fit on the pitch circle).
    #[schema(minimum = 3, maximum = 100)]
    pub balls: u32,
    /// Rolling element diameter D (mm), below the pitch diameter.
    #[schema(exclusive_minimum = 0.0, maximum = 200.0)]
    pub ball_diameter_mm: f64,
    /// Pitch diameter d_m (mm).
    #[schema(exclusive_minimum = 0.0, maximum = 2000.0)]
    pub pitch_diameter_mm: f64,
    /// Contact angle (deg), in [0, 45); default 0.
    #[serde(default)]
    #[schema(minimum = 0.0, exclusive_maximum = 45.0)]
    pub contact_angle_deg: f64,
    /// Inner groove radius / D; default 0.52.
    #[serde(default = "default_conformity")]
    #[schema(exclusive_minimum = 0.5, maximum = 0.6)]
    pub inner_groove_conformity: f64,
    /// Outer groove radius / D; default 0.52.
    #[serde(default = "default_conformity")]
    #[schema(exclusive_minimum = 0.5, maximum = 0.6)]
    pub outer_groove_conformity: f64,
    /// Total radial clearance (um), at most 5 % of D; default 1. A negative value, down to -20, is a
    /// preload (an interference: every ball loaded, MODEL.md §10).
    #[serde(default = "default_clearance_um")]
    #[schema(minimum = -20.0)]
    pub clearance_um: f64,
    /// Ball mass override (kg); default: steel ball of diameter D.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub ball_mass_kg: Option<f64>,
    /// Ball-to-inner-race Hertz constant override (N/m^1.5); default from Harris.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e6, maximum = 1e14)]
    pub inner_stiffness_n_per_m1_5: Option<f64>,
    /// Ball-to-outer-race Hertz constant override (N/m^1.5); default from Harris.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e6, maximum = 1e14)]
    pub outer_stiffness_n_per_m1_5: Option<f64>,
}

fn default_kind() -> ElementKind {
    ElementKind::Ball
}
fn default_conformity() -> f64 {
    DEFAULT_GROOVE_CONFORMITY
}
fn default_clearance_um() -> f64 {
    DEFAULT_CLEARANCE_M * 1e6
}

/// A bearing named by catalog designation, or given by explicit geometry, or both (then the
/// geometry must match the catalog's and its conformity, clearance and overrides apply).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"designation": "UER204"}))]
pub struct BearingSpec {
    /// Catalog designation, case- and punctuation-tolerant (`GET /v1/bearings` lists them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub designation: Option<String>,
    /// Explicit geometry, instead of a designation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<GeometrySpec>,
}

impl Default for BearingSpec {
    fn default() -> Self {
        Self { designation: Some("UER204".into()), geometry: None }
    }
}

/// A bearing resolved to SI geometry, with its overrides and where the figures came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedBearing {
    /// The canonical catalog designation, when the bearing came from the catalog.
    pub designation: Option<&'static str>,
    /// The catalog entry, when there is one.
    pub entry: Option<&'static CatalogEntry>,
    /// The geometry (SI).
    pub geometry: Geometry,
    /// Ball mass override (kg).
    pub ball_mass_kg: Option<f64>,
    /// Inner Hertz constant override (N/m^1.5).
    pub inner_stiffness_n_per_m1_5: Option<f64>,
    /// Outer Hertz constant override (N/m^1.5).
    pub outer_stiffness_n_per_m1_5: Option<f64>,
}

impl ResolvedBearing {
    /// The bearing written back as a complete geometry in engineering units (defaults visible).
    pub fn to_spec(&self) -> GeometrySpec {
        GeometrySpec::from_geometry(&self.geometry)
    }
}

impl GeometrySpec {
    /// The engineering-unit form of an SI geometry.
    pub fn from_geometry(g: &Geometry) -> Self {
        Self {
            kind: g.kind,
            balls: g.balls,
            ball_diameter_mm: g.ball_diameter_m * 1e3,
            pitch_diameter_mm: g.pitch_diameter_m * 1e3,
            contact_angle_deg: g.contact_angle_rad.to_degrees(),
            inner_groove_conformity: g.inner_groove_conformity,
            outer_groove_conformity: g.outer_groove_conformity,
            clearance_um: g.clearance_m * 1e6,
            ball_mass_kg: None,
            inner_stiffness_n_per_m1_5: None,
            outer_stiffness_n_per_m1_5: None,
        }
    }

    /// The SI geometry; every problem is reported with a pointer relative to this object.
    pub fn to_geometry(&self) -> Result<Geometry, Vec<FieldError>> {
        let g = Geometry {
            kind: self.kind,
            balls: self.balls,
            ball_diameter_m: self.ball_diameter_mm * 1e-3,
            pitch_diameter_m: self.pitch_diameter_mm * 1e-3,
            contact_angle_rad: self.contact_angle_deg.to_radians(),
            inner_groove_conformity: self.inner_groove_conformity,
            outer_groove_conformity: self.outer_groove_conformity,
            clearance_m: self.clearance_um * 1e-6,
        };
        let mut errors = FieldErrors::new();
        for p in g.problems() {
            errors.push(format!("/{}", p.field), p.message);
        }
        if let Some(m) = self.ball_mass_kg {
            errors.check_positive("/ball_mass_kg", m, 100.0, "kg");
        }
        if let Some(k) = self.inner_stiffness_n_per_m1_5 {
            errors.check_range("/inner_stiffness_n_per_m1_5", k, 1e6, 1e14, "N/m^1.5");
        }
        if let Some(k) = self.outer_stiffness_n_per_m1_5 {
            errors.check_range("/outer_stiffness_n_per_m1_5", k, 1e6, 1e14, "N/m^1.5");
        }
        errors.finish(g)
    }
}

impl BearingSpec {
    /// Resolves the designation or geometry; pointers are relative to this object.
    pub fn resolve(&self) -> Result<ResolvedBearing, Vec<FieldError>> {
        match (&self.designation, &self.geometry) {
            (Some(name), Some(spec)) => {
                // A designation with a geometry: the geometry must describe the same bearing, and
                // its conformity, clearance and overrides then apply (this is the normalised form).
                let entry = catalog::lookup(name).ok_or_else(|| unknown_designation(name))?;
                let mut resolved = Self::resolve_geometry(spec)?;
                let mut errors = FieldErrors::new();
                let cat = GeometrySpec::from_geometry(&entry.geometry);
                if spec.kind != cat.kind {
                    errors.push(
                        "/geometry/kind",
                        format!("{:?} differs from the catalog's {:?} for {}", spec.kind, cat.kind, entry.designation),
                    );
                }
                if spec.balls != cat.balls {
                    errors.push(
                        "/geometry/balls",
                        format!("{} differs from the catalog's {} for {}", spec.balls, cat.balls, entry.designation),
                    );
                }
                for (field, given, listed) in [
                    ("ball_diameter_mm", spec.ball_diameter_mm, cat.ball_diameter_mm),
                    ("pitch_diameter_mm", spec.pitch_diameter_mm, cat.pitch_diameter_mm),
                    ("contact_angle_deg", spec.contact_angle_deg, cat.contact_angle_deg),
                ] {
                    if (given - listed).abs() > 1e-9 * listed.abs().max(1.0) {
                        errors.push(format!("/geometry/{field}"), format!("{given} differs from the catalog's {listed} for {}; omit `designation` to simulate another geometry", entry.designation));
                    }
                }
                resolved.designation = Some(entry.designation);
                resolved.entry = Some(entry);
                errors.finish(resolved)
            }
            (None, None) => Err(vec![FieldError::new(
                String::new(),
                "give a catalog `designation` (see GET /v1/bearings) or an explicit `geometry`".into(),
            )]),
            (Some(name), None) => match catalog::lookup(name) {
                Some(entry) => Ok(ResolvedBearing {
                    designation: Some(entry.designation),
                    entry: Some(entry),
                    geometry: entry.geometry,
                    ball_mass_kg: None,
                    inner_stiffness_n_per_m1_5: None,
                    outer_stiffness_n_per_m1_5: None,
                }),
                None => Err(unknown_designation(name)),
            },
            (None, Some(spec)) => Self::resolve_geometry(spec),
        }
    }

    fn resolve_geometry(spec: &GeometrySpec) -> Result<ResolvedBearing, Vec<FieldError>> {
        let geometry = spec.to_geometry().map_err(|errs| {
            errs.into_iter().map(|e| FieldError::new(format!("/geometry{}", e.pointer), e.message)).collect::<Vec<_>>()
        })?;
        Ok(ResolvedBearing {
            designation: None,
            entry: None,
            geometry,
            ball_mass_kg: spec.ball_mass_kg,
            inner_stiffness_n_per_m1_5: spec.inner_stiffness_n_per_m1_5,
            outer_stiffness_n_per_m1_5: spec.outer_stiffness_n_per_m1_5,
        })
    }
}

fn unknown_designation(name: &str) -> Vec<FieldError> {
    vec![FieldError::new(
        "/designation".into(),
        format!("unknown bearing designation {}; GET /v1/bearings lists the catalog", quote(name)),
    )]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn designation_resolves_tolerantly() {
        let spec = BearingSpec { designation: Some("6205 2rs jem".into()), geometry: None };
        let b = spec.resolve().unwrap();
        assert_eq!(b.designation, Some("6205-2RS JEM"));
        assert_eq!(b.geometry.balls, 9);
    }

    #[test]
    fn unknown_designation_points_at_the_field() {
        let spec = BearingSpec { designation: Some("6999-ZZ".into()), geometry: None };
        let e = spec.resolve().unwrap_err();
        assert_eq!(e[0].pointer, "/designation");
        assert!(e[0].message.contains("6999-ZZ"));
    }

    #[test]
    fn geometry_json_with_defaults_and_every_error_reported() {
        let spec: BearingSpec =
            serde_json::from_str(r#"{"geometry": {"balls": 8, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 34.55}}"#)
                .unwrap();
        let b = spec.resolve().unwrap();
        assert_eq!(b.geometry.inner_groove_conformity, 0.52);
        assert!((b.geometry.clearance_m - 1e-6).abs() < 1e-18);
        let bad: BearingSpec = serde_json::from_str(
            r#"{"geometry": {"balls": 2, "ball_diameter_mm": -1, "pitch_diameter_mm": 34.55, "clearance_um": -30}}"#,
        )
        .unwrap();
        let pointers: Vec<_> = bad.resolve().unwrap_err().into_iter().map(|e| e.pointer).collect();
        assert_eq!(pointers, ["/geometry/balls", "/geometry/ball_diameter_mm", "/geometry/clearance_um"]);
    }

    #[test]
    fn unknown_fields_are_rejected() {
        assert!(serde_json::from_str::<BearingSpec>(r#"{"designaton": "UER204"}"#).is_err());
        assert!(
            serde_json::from_str::<GeometrySpec>(
                r#"{"balls": 8, "ball_diameter_mm": 7.9, "pitch_diameter_mm": 34, "x": 1}"#
            )
            .is_err()
        );
    }

    #[test]
    fn a_designation_with_its_own_geometry_takes_the_overrides() {
        let mut g = GeometrySpec::from_geometry(&catalog::lookup("UER204").unwrap().geometry);
        g.clearance_um = 5.0;
        let b = BearingSpec { designation: Some("uer204".into()), geometry: Some(g.clone()) }.resolve().unwrap();
        assert_eq!(b.designation, Some("UER204"));
        assert!((b.geometry.clearance_m - 5e-6).abs() < 1e-18);
        g.balls = 9;
        let e = BearingSpec { designation: Some("UER204".into()), geometry: Some(g) }.resolve().unwrap_err();
        assert_eq!(e[0].pointer, "/geometry/balls");
        assert!(BearingSpec { designation: None, geometry: None }.resolve().is_err());
    }
}
