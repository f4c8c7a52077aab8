//! The Newmark family: Newmark-beta, HHT-alpha and generalised-alpha as one set of coefficients.
//!
//! All three are the generalised-alpha form (Chung & Hulbert 1993) of `M a = f(t, u, v)`:
//!
//! ```text
//! (1 - alpha_m) M a+ + alpha_m M a = (1 - alpha_f) f(t+, u+, v+) + alpha_f f(t, u, v)
//! u+ = u + dt v + dt^2 [(1/2 - beta) a + beta a+],   v+ = v + dt [(1 - gamma) a + gamma a+]
//! ```
//!
//! Newmark-beta is alpha_m = alpha_f = 0; HHT-alpha (Hilber, Hughes & Taylor 1977) is
//! alpha_m = 0, alpha_f = -alpha; the forces are weighted at the step's ends (the "generalised
//! trapezoidal" reading), which keeps the system contract a single-state evaluation.

use super::error::SolverError;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

// By name, as a request's `solver.scheme` gives it; `Scheme` is the scheme with its parameters.
/// The time-integration scheme (MODEL.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = Scheme)]
pub enum SchemeKind {
    /// Newmark-beta with `beta`, `gamma` (default: average acceleration, 1/4 and 1/2).
    Newmark,
    /// Hilber-Hughes-Taylor alpha with `alpha` in [-1/3, 0].
    Hht,
    /// Generalised-alpha (Chung & Hulbert) with spectral radius `rho_inf` in [0, 1].
    GeneralizedAlpha,
}

/// Which member of the family, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scheme {
    /// Newmark-beta; average acceleration (1/4, 1/2) conserves a linear oscillator's energy.
    NewmarkBeta {
        /// beta in (0, 1/2].
        beta: f64,
        /// gamma in [1/2, 1]; above 1/2 it damps (and drops to first order).
        gamma: f64,
    },
    /// Hilber-Hughes-Taylor; alpha in [-1/3, 0], beta = (1 - alpha)^2 / 4, gamma = 1/2 - alpha.
    HhtAlpha {
        /// alpha in [-1/3, 0]; 0 is average acceleration.
        alpha: f64,
    },
    /// Chung-Hulbert generalised-alpha with spectral radius rho_inf at infinite frequency.
    GeneralizedAlpha {
        /// rho_inf in [0, 1]; 1 is average acceleration, 0 annihilates the highest modes in one step.
        rho_inf: f64,
    },
}

impl Default for Scheme {
    fn default() -> Self {
        Self::AVERAGE_ACCELERATION
    }
}

impl Scheme {
    /// MODEL.md's default beta (average acceleration).
    pub const DEFAULT_BETA: f64 = 0.25;
    /// MODEL.md's default gamma (average acceleration).
    pub const DEFAULT_GAMMA: f64 = 0.5;
    /// MODEL.md's default HHT alpha.
    pub const DEFAULT_HHT_ALPHA: f64 = -0.05;
    /// MODEL.md's default generalised-alpha rho_inf.
    pub const DEFAULT_RHO_INF: f64 = 0.9;
    /// Newmark-beta with beta = 1/4, gamma = 1/2: unconditionally stable, second order, no damping.
    pub const AVERAGE_ACCELERATION: Scheme =
        Scheme::NewmarkBeta { beta: Self::DEFAULT_BETA, gamma: Self::DEFAULT_GAMMA };
    /// HHT-alpha with MODEL.md's default alpha = -0.05.
    pub const HHT_DEFAULT: Scheme = Scheme::HhtAlpha { alpha: Self::DEFAULT_HHT_ALPHA };
    /// Generalised-alpha with MODEL.md's default rho_inf = 0.9.
    pub const GENERALIZED_ALPHA_DEFAULT: Scheme = Scheme::GeneralizedAlpha { rho_inf: Self::DEFAULT_RHO_INF };

    /// The scheme's coefficients, after checking its parameters against their ranges.
    pub fn coefficients(&self) -> Result<SchemeCoefficients, SolverError> {
        match *self {
            Scheme::NewmarkBeta { beta, gamma } => {
                if !(beta > 0.0 && beta <= 0.5) {
                    return Err(SolverError::OutOfRange { parameter: "Newmark beta", value: beta, range: "(0, 0.5]" });
                }
                if !(0.5..=1.0).contains(&gamma) {
                    return Err(SolverError::OutOfRange {
                        parameter: "Newmark gamma",
                        value: gamma,
                        range: "[0.5, 1]",
                    });
                }
                Ok(SchemeCoefficients { alpha_m: 0.0, alpha_f: 0.0, beta, gamma })
            }
            Scheme::HhtAlpha { alpha } => {
                if !(-1.0 / 3.0..=0.0).contains(&alpha) {
                    return Err(SolverError::OutOfRange { parameter: "HHT alpha", value: alpha, range: "[-1/3, 0]" });
                }
                let beta = 0.25 * (1.0 - alpha) * (1.0 - alpha);
                Ok(SchemeCoefficients { alpha_m: 0.0, alpha_f: -alpha, beta, gamma: 0.5 - alpha })
            }
            Scheme::GeneralizedAlpha { rho_inf } => {
                if !(0.0..=1.0).contains(&rho_inf) {
                    return Err(SolverError::OutOfRange {
                        parameter: "generalised-alpha rho_inf",
                        value: rho_inf,
                        range: "[0, 1]",
                    });
                }
                let alpha_m = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0);
                let alpha_f = rho_inf / (rho_inf + 1.0);
                let gamma = 0.5 - alpha_m + alpha_f;
                let beta = 0.25 * (1.0 - alpha_m + alpha_f).powi(2);
                Ok(SchemeCoefficients { alpha_m, alpha_f, beta, gamma })
            }
        }
    }
}

/// The four numbers every member of the family reduces to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SchemeCoefficients {
    /// Weight of the old acceleration in the inertia term.
    pub alpha_m: f64,
    /// Weight of the old force in the force term.
    pub alpha_f: f64,
    /// Newmark's beta.
    pub beta: f64,
    /// Newmark's gamma.
    pub gamma: f64,
}
