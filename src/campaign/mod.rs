//! Campaigns: many simulations from one request, served as a labelled dataset. A `sweep` varies a
//! base request along axes (grid, random or Latin-hypercube designs); a `life` runs one bearing to
//! failure, a snapshot every interval at the size the staged law gives then. Every record is an
//! ordinary simulation job in the shared queue, linked to its campaign, so any replica works on it
//! and it survives restarts; this module only plans them (below `jobs` and `http`, above `sim`).

pub mod dataset;
pub mod design;
pub mod life;
pub mod manifest;
pub mod npz;
pub mod plan;
pub mod pointer;
pub mod presets;
pub mod request;
pub mod trend;

pub use plan::{CampaignDocument, CampaignLimits, CampaignPlan, PlanError, RecordEntry, plan, record_seed};
pub use request::{Axis, AxisRange, CampaignRequest, Design, LifeSpec, Scale};
