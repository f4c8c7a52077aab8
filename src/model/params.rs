//! The model's inputs in SI units, with the defaults of MODEL.md §8.
//!
//! The request layer speaks engineering units (`_mm`, `_rpm`, `_deg`); it converts once into
//! these values, and [`BearingModel::new`](super::BearingModel::new) checks every one of them.

use super::evolution::SizeLaw;
use super::speed::SpeedSchedule;
use crate::bearing::Geometry;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use utoipa::ToSchema;

/// Standard gravity (m/s^2).
pub const STANDARD_GRAVITY_M_PER_S2: f64 = 9.80665;
/// Default inner ring + rotor mass m_t (kg).
pub const DEFAULT_RING_MASS_KG: f64 = 1.5;
/// Default support damping c_s (N s/m): about 5 % of critical on the loaded ring mode.
pub const DEFAULT_SUPPORT_DAMPING_N_S_PER_M: f64 = 1.85e3;
/// Default Kramer contact damping factor c_r (s).
pub const DEFAULT_CONTACT_DAMPING_S: f64 = 2.5e-6;
/// Default defect depth h_d (m).
pub const DEFAULT_DEFECT_DEPTH_M: f64 = 0.1e-3;
/// Default ramp fraction r of the raised-cosine profile.
pub const DEFAULT_RAMP_FRACTION: f64 = 0.1;
/// Default restitution coefficient of the edge impact.
pub const DEFAULT_RESTITUTION: f64 = 0.6;
/// 6 o'clock (rad): the default load and defect angle.
pub const SIX_OCLOCK_RAD: f64 = 1.5 * PI;

/// Where the local defect is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DefectLocation {
    /// On the fixed outer race, centred at a fixed angle (rad).
    Outer {
        /// Centre angle theta_d (rad, counter-clockwise from +x).
        angle_rad: f64,
    },
    /// On the inner race, rotating with the shaft: theta_d(t) = angle_rad + omega_s t.
    Inner {
        /// Centre angle at t = 0 (rad).
        angle_rad: f64,
    },
    /// On ball 1, centred at spin phase 0 (it meets the outer race first).
    Ball,
}

// By name, as a request's `fault.profile` gives it; `DefectProfile` is the profile with its parameters.
/// The defect's depth profile along the raceway (MODEL.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = DefectProfile)]
pub enum ProfileKind {
    /// Flat floor with raised-cosine entry and exit ramps of `ramp_fraction` of the length.
    Ramp,
    /// Flat floor with square edges.
    Rect,
    /// The ball centre's pivot path over the edges (depth follows the ball and race curvature).
    Arc,
}

// By name, as a request's `fault.impact.model` gives it; `ImpactModel` is the model with its parameters.
/// The model of the ball meeting the defect's end sidewall (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = ImpactModel)]
pub enum ImpactKind {
    /// The depth profile alone (default, validated).
    None,
    /// Compliant contact of the ball with the defect's two edges, with restitution (experimental).
    Edge,
}

/// The depth profile across the defect (MODEL.md §4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DefectProfile {
    /// Flat floor with raised-cosine entry and exit ramps, each `ramp_fraction` of Delta_l long.
    Ramp {
        /// Ramp length over Delta_l, in (0, 0.5].
        ramp_fraction: f64,
    },
    /// Flat floor with sharp steps at the sidewalls.
    Rect,
    /// The path the ball centre takes pivoting over the edges.
    Arc,
}

/// How the ball meets the defect's sidewalls (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImpactModel {
    /// The depth profile only: the validated default.
    None,
    /// Compliant Lankarani-Nikravesh contact with the two edges (experimental).
    Edge {
        /// Restitution coefficient e in (0, 1].
        restitution: f64,
        /// Edge Hertz constant K_e (N/m^1.5); default half the raceway's.
        stiffness_n_per_m1_5: Option<f64>,
    },
}

/// A local defect: where, how deep, how long (possibly growing) and how balls meet it.
#[derive(Debug, Clone, PartialEq)]
pub struct DefectParams {
    /// Outer race, inner race or ball.
    pub location: DefectLocation,
    /// Depth h_d (m).
    pub depth_m: f64,
    /// Depth profile used with the impact model `none`.
    pub profile: DefectProfile,
    /// Length Delta_l over time.
    pub size: SizeLaw,
    /// Impact model.
    pub impact: ImpactModel,
}

impl DefectParams {
    /// An outer-race defect of constant length with the §8 defaults (6 o'clock, 0.1 mm deep, ramps).
    pub fn outer(size_m: f64) -> Self {
        Self {
            location: DefectLocation::Outer { angle_rad: SIX_OCLOCK_RAD },
            depth_m: DEFAULT_DEFECT_DEPTH_M,
            profile: DefectProfile::Ramp { ramp_fraction: DEFAULT_RAMP_FRACTION },
            size: SizeLaw::Constant { size_m },
            impact: ImpactModel::None,
        }
    }

    /// An inner-race defect of constant length, starting at 6 o'clock, with the §8 defaults.
    pub fn inner(size_m: f64) -> Self {
        Self { location: DefectLocation::Inner { angle_rad: SIX_OCLOCK_RAD }, ..Self::outer(size_m) }
    }

    /// A defect of constant length on ball 1, with the §8 defaults.
    pub fn ball(size_m: f64) -> Self {
        Self { location: DefectLocation::Ball, ..Self::outer(size_m) }
    }

    /// The same defect with the `edge` impact model at its defaults (e = 0.6, K_e = K/2).
    pub fn with_edge_impact(self) -> Self {
        Self { impact: ImpactModel::Edge { restitution: DEFAULT_RESTITUTION, stiffness_n_per_m1_5: None }, ..self }
    }
}

/// Random jitter of the ball angles about the cage positions (seeded; see `slip.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipParams {
    /// RMS angular jitter as a fraction of the ball spacing 2 pi / Z (typically 0.01-0.02).
    pub fraction: f64,
    /// Seed of the jitter sequence.
    pub seed: u64,
}

/// Every input of the bearing model, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelParams {
    /// Bearing geometry.
    pub geometry: Geometry,
    /// Ball-to-inner-race Hertz constant K_i override (N/m^1.5); default from Harris.
    pub inner_stiffness_n_per_m1_5: Option<f64>,
    /// Ball-to-outer-race Hertz constant K_o override (N/m^1.5); default from Harris.
    pub outer_stiffness_n_per_m1_5: Option<f64>,
    /// Ball mass override (kg); default a steel ball of diameter D.
    pub ball_mass_kg: Option<f64>,
    /// Inner ring + rotor mass m_t (kg).
    pub ring_mass_kg: f64,
    /// Support damping c_s on the ring (N s/m).
    pub support_damping_n_s_per_m: f64,
    /// Kramer contact damping factor c_r (s).
    pub contact_damping_s: f64,
    /// Shaft speed omega_s (rad/s), >= 0.
    pub shaft_speed_rad_per_s: f64,
    /// Radial load magnitude F_r (N).
    pub radial_load_n: f64,
    /// Direction the load pushes the shaft (rad); 6 o'clock by default.
    pub load_angle_rad: f64,
    /// Unbalance m_u e (kg m).
    pub unbalance_kg_m: f64,
    /// Gravity (m/s^2), acting along -y.
    pub gravity_m_per_s2: f64,
    /// Cage angle alpha_0 of ball 1 at t = 0 (rad).
    pub cage_angle_rad: f64,
    /// The local defect, if any.
    pub defect: Option<DefectParams>,
    /// Ball-angle jitter; `None` or fraction 0 for a rigid cage.
    pub slip: Option<SlipParams>,
    /// A varying shaft speed (MODEL.md §9); `None` holds `shaft_speed_rad_per_s`. When given, its
    /// speed at t = 0 replaces `shaft_speed_rad_per_s` (the static start is solved there).
    pub variable_speed: Option<SpeedSchedule>,
}

impl ModelParams {
    /// A healthy bearing at 2100 rpm and 12 kN with every MODEL.md §8 default.
    pub fn new(geometry: Geometry) -> Self {
        Self {
            geometry,
            inner_stiffness_n_per_m1_5: None,
            outer_stiffness_n_per_m1_5: None,
            ball_mass_kg: None,
            ring_mass_kg: DEFAULT_RING_MASS_KG,
            support_damping_n_s_per_m: DEFAULT_SUPPORT_DAMPING_N_S_PER_M,
            contact_damping_s: DEFAULT_CONTACT_DAMPING_S,
            shaft_speed_rad_per_s: rpm_to_rad_per_s(2100.0),
            radial_load_n: 12e3,
            load_angle_rad: SIX_OCLOCK_RAD,
            unbalance_kg_m: 0.0,
            gravity_m_per_s2: STANDARD_GRAVITY_M_PER_S2,
            cage_angle_rad: 0.0,
            defect: None,
            slip: None,
            variable_speed: None,
        }
    }
}

/// Converts a shaft speed in rpm to rad/s.
pub fn rpm_to_rad_per_s(rpm: f64) -> f64 {
    rpm * 2.0 * PI / 60.0
}
