//! Bearing geometry, kinematic fault frequencies, Hertz contact stiffness and the catalog.

pub mod catalog;
mod elliptic;
pub mod geometry;
pub mod kinematics;
pub mod spec;
pub mod stiffness;

pub use catalog::{CatalogEntry, lookup};
pub use elliptic::complete_elliptic;
pub use geometry::{ElementKind, Geometry, GeometryError};
pub use kinematics::{FaultFrequencies, FaultFrequencyRanges, FaultOrders, JobFaultFrequencies, ValueRange};
pub use spec::{BearingSpec, GeometrySpec, ResolvedBearing};
pub use stiffness::{ContactStiffness, StiffnessError, contact_stiffness};
