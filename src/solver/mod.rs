//! Time integration: Newmark-family steppers generic over [`SecondOrderSystem`], and the
//! anti-alias decimation from the internal step to the output rate.

pub mod cpu;
pub mod decimate;
pub mod error;
mod fir;
pub mod newmark;
pub mod scheme;
pub mod system;

pub use cpu::x86_64_v3_available;
pub use decimate::{AntiAliasSpec, Decimator, StageSummary, choose_steps_per_sample, steps_per_sample};
pub use error::SolverError;
pub use newmark::{NewmarkStepper, NewtonOptions, StepReport};
pub use scheme::{Scheme, SchemeCoefficients, SchemeKind};
pub use system::{NewtonWeights, SecondOrderSystem, SystemError};
