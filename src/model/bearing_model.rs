//! A checked, resolved bearing model: the constants every evaluation uses, built once.

use super::defect::{DefectShape, PivotPath};
use super::edge::EdgeLaw;
use super::error::ModelError;
use super::params::{DefectLocation, DefectProfile, ImpactModel, ModelParams};
use super::slip::Slip;
use super::system::{BearingSystem, Constants, DefectRuntime};
use crate::bearing::{ContactStiffness, contact_stiffness};

/// Largest slip jitter accepted, as a fraction of the ball spacing.
pub const MAX_SLIP_FRACTION: f64 = 0.1;

/// A bearing model with every parameter checked and every constant resolved (SI).
#[derive(Debug, Clone)]
pub struct BearingModel {
    params: ModelParams,
    pub(crate) constants: Constants,
    stiffness: ContactStiffness,
    pub(crate) defect: Option<(DefectShape, Option<EdgeLaw>)>,
}

fn check(name: &'static str, value: f64, ok: bool, expected: &'static str) -> Result<(), ModelError> {
    if ok && value.is_finite() { Ok(()) } else { Err(ModelError::InvalidParameter { name, value, expected }) }
}

fn positive(name: &'static str, value: f64) -> Result<(), ModelError> {
    check(name, value, value > 0.0, "a positive finite number")
}

fn non_negative(name: &'static str, value: f64) -> Result<(), ModelError> {
    check(name, value, value >= 0.0, "zero or a positive finite number")
}

fn finite(name: &'static str, value: f64) -> Result<(), ModelError> {
    check(name, value, true, "a finite number")
}

impl BearingModel {
    /// Checks every parameter and resolves K_i, K_o, the ball mass, the cage speed and the defect.
    pub fn new(params: ModelParams) -> Result<Self, ModelError> {
        let g = &params.geometry;
        g.validate()?;
        let harris = contact_stiffness(g)?;
        if let Some(k) = params.inner_stiffness_n_per_m1_5 {
            positive("inner_stiffness_n_per_m1_5", k)?;
        }
        if let Some(k) = params.outer_stiffness_n_per_m1_5 {
            positive("outer_stiffness_n_per_m1_5", k)?;
        }
        let stiffness = ContactStiffness {
            inner_n_per_m1_5: params.inner_stiffness_n_per_m1_5.unwrap_or(harris.inner_n_per_m1_5),
            outer_n_per_m1_5: params.outer_stiffness_n_per_m1_5.unwrap_or(harris.outer_n_per_m1_5),
        };
        if let Some(m) = params.ball_mass_kg {
            positive("ball_mass_kg", m)?;
        }
        positive("ring_mass_kg", params.ring_mass_kg)?;
        non_negative("support_damping_n_s_per_m", params.support_damping_n_s_per_m)?;
        non_negative("contact_damping_s", params.contact_damping_s)?;
        non_negative("shaft_speed_rad_per_s", params.shaft_speed_rad_per_s)?;
        non_negative("radial_load_n", params.radial_load_n)?;
        finite("load_angle_rad", params.load_angle_rad)?;
        non_negative("unbalance_kg_m", params.unbalance_kg_m)?;
        non_negative("gravity_m_per_s2", params.gravity_m_per_s2)?;
        finite("cage_angle_rad", params.cage_angle_rad)?;
        if let Some(slip) = &params.slip {
            check(
                "slip",
                slip.fraction,
                (0.0..=MAX_SLIP_FRACTION).contains(&slip.fraction),
                "in [0, 0.1] of the ball spacing",
            )?;
        }

        let r_b = g.ball_radius_m();
        let r_in = g.inner_race_radius_m();
        let r_out = g.outer_race_radius_m();
        let omega_s = params.variable_speed.as_ref().map_or(params.shaft_speed_rad_per_s, |s| s.initial_rate());
        if params.variable_speed.is_some() {
            non_negative("variable_speed", omega_s)?;
        }
        let constants = Constants {
            balls: g.balls as usize,
            ball_radius: r_b,
            half_clearance: 0.5 * g.clearance_m,
            inner_radius: r_in,
            outer_radius: r_out,
            k_inner: stiffness.inner_n_per_m1_5,
            k_outer: stiffness.outer_n_per_m1_5,
            contact_damping: params.contact_damping_s,
            ring_mass: params.ring_mass_kg,
            ball_mass: params.ball_mass_kg.unwrap_or_else(|| g.ball_mass_kg()),
            support_damping: params.support_damping_n_s_per_m,
            cage_rate: 0.5 * omega_s * (1.0 - g.diameter_ratio()),
            cage_ratio: 0.5 * (1.0 - g.diameter_ratio()),
            shaft_rate: omega_s,
            load_x: params.radial_load_n * params.load_angle_rad.cos(),
            load_y: params.radial_load_n * params.load_angle_rad.sin(),
            unbalance: params.unbalance_kg_m,
            gravity: params.gravity_m_per_s2,
            cage_angle: params.cage_angle_rad,
        };

        let defect = match &params.defect {
            None => None,
            Some(d) => {
                positive("defect.depth_m", d.depth_m)?;
                if let DefectProfile::Ramp { ramp_fraction } = d.profile {
                    check(
                        "defect.ramp_fraction",
                        ramp_fraction,
                        ramp_fraction > 0.0 && ramp_fraction <= 0.5,
                        "in (0, 0.5]",
                    )?;
                }
                let largest = d.size.max_size_m();
                non_negative("defect.size_m", largest)?;
                let limit = 0.5 * g.ball_diameter_m;
                if largest > limit {
                    return Err(ModelError::DefectTooLarge { size_m: largest, limit_m: limit });
                }
                let (span_radius_m, race_radius_m, convex) = match d.location {
                    DefectLocation::Outer { angle_rad } => {
                        finite("defect.angle_rad", angle_rad)?;
                        (r_out, r_out, false)
                    }
                    DefectLocation::Inner { angle_rad } => {
                        finite("defect.angle_rad", angle_rad)?;
                        check(
                            "defect.size_m",
                            largest,
                            0.5 * largest < r_in,
                            "shorter than the inner raceway's diameter",
                        )?;
                        (r_in, r_in, true)
                    }
                    DefectLocation::Ball => (r_b, r_out, false),
                };
                let edge = match d.impact {
                    ImpactModel::None => None,
                    ImpactModel::Edge { restitution, stiffness_n_per_m1_5 } => {
                        if d.location == DefectLocation::Ball {
                            return Err(ModelError::EdgeModelOnBallDefect);
                        }
                        check("defect.restitution", restitution, restitution > 0.0 && restitution <= 1.0, "in (0, 1]")?;
                        let race_k = if convex { stiffness.inner_n_per_m1_5 } else { stiffness.outer_n_per_m1_5 };
                        let k_e = stiffness_n_per_m1_5.unwrap_or(0.5 * race_k);
                        positive("defect.edge_stiffness_n_per_m1_5", k_e)?;
                        Some(EdgeLaw {
                            stiffness: k_e,
                            race_stiffness: race_k,
                            restitution,
                            contact_damping_s: params.contact_damping_s,
                        })
                    }
                };
                let shape = DefectShape {
                    location: d.location,
                    depth_m: d.depth_m,
                    profile: d.profile,
                    edges_shape_entry: edge.is_some(),
                    span_radius_m,
                    pivot: PivotPath { ball_radius_m: r_b, race_radius_m, convex },
                };
                Some((shape, edge))
            }
        };
        Ok(Self { params, constants, stiffness, defect })
    }

    /// The parameters the model was built from.
    pub fn params(&self) -> &ModelParams {
        &self.params
    }

    /// Number of degrees of freedom, 2 + Z.
    pub fn dofs(&self) -> usize {
        self.constants.balls + 2
    }

    /// The Hertz constants in use (Harris unless overridden).
    pub fn contact_stiffness(&self) -> ContactStiffness {
        self.stiffness
    }

    /// Ball mass m_b (kg).
    pub fn ball_mass_kg(&self) -> f64 {
        self.constants.ball_mass
    }

    /// Cage speed omega_c (rad/s).
    pub fn cage_speed_rad_per_s(&self) -> f64 {
        self.constants.cage_rate
    }

    /// Whether balls meet the defect's edges in contact (the `edge` impact model): only when
    /// asked for on a raceway defect.
    pub fn has_edge_contacts(&self) -> bool {
        matches!(&self.defect, Some((_, Some(_))))
    }

    /// The edge Hertz constant K_e (N/m^1.5) with the `edge` model.
    pub fn edge_stiffness_n_per_m1_5(&self) -> Option<f64> {
        self.defect.as_ref().and_then(|(_, e)| e.map(|e| e.stiffness))
    }

    /// A fresh system at t = 0 (no history, every ball in the Newton system).
    pub(crate) fn new_system(&self) -> BearingSystem {
        let defect = self.defect.as_ref().zip(self.params.defect.as_ref()).map(|((shape, edge), d)| {
            DefectRuntime::new(*shape, d.size.clone(), *edge, self.constants.balls, self.constants.shaft_rate)
        });
        let slip = self
            .params
            .slip
            .filter(|s| s.fraction > 0.0)
            .map(|s| Slip::new(self.constants.balls, self.constants.cage_rate, s.fraction, s.seed));
        BearingSystem::new(self.constants, defect, slip, self.params.variable_speed.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::Geometry;
    use crate::model::evolution::SizeLaw;
    use crate::model::params::DefectParams;

    fn uer204() -> ModelParams {
        ModelParams::new(Geometry::ball_mm(8, 7.92, 34.55, 0.0))
    }

    #[test]
    fn defect_longer_than_half_a_ball_is_refused_with_both_numbers() {
        let mut p = uer204();
        p.defect = Some(DefectParams::outer(4.0e-3));
        let e = BearingModel::new(p).unwrap_err();
        let ModelError::DefectTooLarge { size_m, limit_m } = e.clone() else { panic!("{e:?}") };
        assert_eq!(size_m, 4.0e-3);
        assert!((limit_m - 3.96e-3).abs() < 1e-15);
        assert!(e.to_string().contains("4 mm exceeds 0.5 D = 3.96 mm"), "{e}");
        // A growing defect is judged by the largest size it reaches.
        let mut p = uer204();
        let mut d = DefectParams::outer(0.3e-3);
        d.size = SizeLaw::Linear { from_m: 0.3e-3, to_m: 4.5e-3, start_s: 0.05, end_s: 1.05 };
        p.defect = Some(d);
        assert!(matches!(BearingModel::new(p), Err(ModelError::DefectTooLarge { .. })));
        let mut p = uer204();
        p.defect = Some(DefectParams::outer(3.9e-3));
        assert!(BearingModel::new(p).is_ok());
    }

    #[test]
    fn bad_parameters_are_named_with_their_value() {
        let mut p = uer204();
        p.ring_mass_kg = -1.0;
        assert_eq!(
            BearingModel::new(p).unwrap_err(),
            ModelError::InvalidParameter { name: "ring_mass_kg", value: -1.0, expected: "a positive finite number" }
        );
        let mut p = uer204();
        p.contact_damping_s = f64::NAN;
        assert!(matches!(BearingModel::new(p), Err(ModelError::InvalidParameter { name: "contact_damping_s", .. })));
        let mut p = uer204();
        p.defect = Some(DefectParams::ball(0.3e-3).with_edge_impact());
        assert_eq!(BearingModel::new(p).unwrap_err(), ModelError::EdgeModelOnBallDefect);
        let mut p = uer204();
        let mut d = DefectParams::outer(0.3e-3);
        d.profile = DefectProfile::Ramp { ramp_fraction: 0.7 };
        p.defect = Some(d);
        assert!(matches!(BearingModel::new(p), Err(ModelError::InvalidParameter { name: "defect.ramp_fraction", .. })));
    }

    #[test]
    fn resolves_harris_stiffness_cage_speed_and_edge_default() {
        let mut p = uer204();
        p.defect = Some(DefectParams::outer(0.3e-3).with_edge_impact());
        let m = BearingModel::new(p).unwrap();
        let k = m.contact_stiffness();
        assert!((k.outer_n_per_m1_5 / 2.7147e10 - 1.0).abs() < 5e-3);
        assert_eq!(m.edge_stiffness_n_per_m1_5(), Some(0.5 * k.outer_n_per_m1_5));
        assert!(m.has_edge_contacts());
        // FTF = 13.488 Hz at 2100 rpm
        assert!((m.cage_speed_rad_per_s() / (2.0 * std::f64::consts::PI) - 13.488).abs() < 1e-3);
        assert_eq!(m.dofs(), 10);
        let mut p = uer204();
        p.defect = Some(DefectParams::inner(0.3e-3).with_edge_impact());
        let m = BearingModel::new(p).unwrap();
        assert_eq!(m.edge_stiffness_n_per_m1_5(), Some(0.5 * m.contact_stiffness().inner_n_per_m1_5));
        assert!(!BearingModel::new(uer204()).unwrap().has_edge_contacts());
    }
}
