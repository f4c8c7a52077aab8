//! The simulation request (validation, defaults, presets) and the run: request -> chunks.

pub mod config;
pub mod error;
pub mod limits;
pub mod normalize;
pub mod parse;
pub mod prepare;
pub mod presets;
pub mod request;
pub mod run;
pub mod timing;

pub use config::RunConfig;
pub use error::SimError;
pub use limits::Limits;
pub use normalize::{Simulation, normalize};
pub use parse::parse_json;
pub use prepare::Plan;
pub use presets::Preset;
pub use request::{
    Channel, DynamicsSpec, FaultLocation, FaultSpec, ImpactSpec, OperatingSpec, OutputSpec, SimulationRequest,
    SizeSpec, SolverSpec,
};
pub use run::{Chunk, Flow, Progress, RunSummary, run};
