//! The equations of MODEL.md: forces and tangent, defects, fault evolution, edge collision, equilibrium.
//!
//! Build a [`BearingModel`] from [`ModelParams`], solve its [`StaticState`] with
//! [`BearingModel::static_equilibrium`], check the step with [`StaticState::check_time_step`],
//! then step the [`BearingSystem`] from [`BearingModel::system`] from `u0 = state.displacement`,
//! `v0 = 0`.

pub mod arrowhead;
pub mod bearing_model;
pub mod cage;
pub mod contact;
pub mod defect;
pub mod edge;
pub mod equilibrium;
pub mod error;
pub mod evolution;
pub mod lanes;
pub mod params;
pub mod random;
pub mod sensor;
pub mod slip;
pub mod speed;
pub mod system;

pub use bearing_model::BearingModel;
pub use equilibrium::StaticState;
pub use error::ModelError;
pub use evolution::{SizeLaw, SizeSample};
pub use params::{
    DefectLocation, DefectParams, DefectProfile, ImpactKind, ImpactModel, ModelParams, ProfileKind, SlipParams,
    rpm_to_rad_per_s,
};
pub use sensor::{Background, MeasurementPath, SensorParams};
pub use speed::{SpeedProfile, SpeedSample, SpeedSchedule};
pub use system::{BearingSystem, FIRST_BALL, RING_X, RING_Y};
#[cfg(test)]
mod dynamic_tests;
#[cfg(test)]
mod tests;
