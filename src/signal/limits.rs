//! The analysis's limits: the sizes and ranges every caller (decoders, HTTP, CLI, config) checks
//! against. A leaf module, so that `recording/` and the options can share them without a cycle.

/// Fewest samples an analysis accepts.
pub const MIN_ANALYSIS_SAMPLES: usize = 256;
/// Most samples an analysis accepts (11 min at 25.6 kHz).
pub const MAX_ANALYSIS_SAMPLES: usize = 1 << 24;
/// Largest sample magnitude accepted (m/s^2), so squared envelopes stay finite in f32.
pub const MAX_ABS_SAMPLE_M_S2: f64 = 1e12;
/// Most harmonics per marker source.
pub const MAX_HARMONICS: u32 = 20;
/// Most sidebands either side.
pub const MAX_SIDEBANDS: u32 = 10;
/// Most strongest lines reported.
pub const MAX_LINES: usize = 100;
