//! What the fuzz targets check on arbitrary bytes: the recording decoders (CSV, WAV, MAT v5, JSON)
//! and the request parsers with their validation. Each check either accepts the input, with every
//! property of an accepted value holding, or refuses it with a short typed error; a panic, an
//! unbounded message or an accepted value that breaks a property is a finding.
//!
//! `fuzz/` (cargo fuzz, libFuzzer) drives these with coverage-guided input; `tests/integration/fuzz_corpus.rs`
//! replays the committed corpus and every input a fuzzer ever crashed on through the same checks,
//! so `cargo test` keeps them fixed. docs/operations.md says how to run the fuzzers.

use crate::campaign::{CampaignLimits, CampaignRequest, plan};
use crate::signal::recording::{DecodeOptions, Format, Unit, decode, mat_variables};
use crate::sim::{Limits, SimulationRequest, normalize, parse_json};
use crate::validation::{FieldError, MAX_FIELD_ERRORS};

/// Most characters a message about hostile input may have: it quotes the input cut short.
pub const MAX_MESSAGE_CHARS: usize = 2000;

/// Most samples the decoders are allowed here (they refuse more with a typed error), so that one
/// input cannot exhaust the fuzzer's memory.
pub const MAX_SAMPLES: usize = 1 << 16;

/// A fuzz target: what its bytes are fed to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// `decode(.., Format::Csv, ..)` with a declared sample rate.
    Csv,
    /// `decode(.., Format::Wav, ..)`, the sample rate from the file.
    Wav,
    /// `mat_variables` and `decode(.., Format::Mat, ..)`.
    Mat,
    /// `decode(.., Format::Json, ..)` with a declared sample rate.
    Json,
    /// `parse_json::<SimulationRequest>` then `normalize` under the default limits.
    SimulationRequest,
    /// `parse_json::<CampaignRequest>` then `plan` under small limits.
    CampaignRequest,
}

impl Target {
    /// Every target.
    pub const ALL: [Target; 6] =
        [Target::Csv, Target::Wav, Target::Mat, Target::Json, Target::SimulationRequest, Target::CampaignRequest];

    /// The target's name: its file in `fuzz/fuzz_targets/` and its folder in `fuzz/corpus/`.
    pub fn name(self) -> &'static str {
        match self {
            Target::Csv => "decode_csv",
            Target::Wav => "decode_wav",
            Target::Mat => "decode_mat",
            Target::Json => "decode_json",
            Target::SimulationRequest => "simulation_request",
            Target::CampaignRequest => "campaign_request",
        }
    }

    /// Feeds `data` to the target; panics on a finding.
    pub fn check(self, data: &[u8]) {
        match self {
            Target::Csv => recording(data, Format::Csv),
            Target::Wav => recording(data, Format::Wav),
            Target::Mat => {
                if let Ok(variables) = mat_variables(data) {
                    for v in &variables {
                        bounded(&v.describe());
                    }
                }
                recording(data, Format::Mat)
            }
            Target::Json => recording(data, Format::Json),
            Target::SimulationRequest => simulation_request(data),
            Target::CampaignRequest => campaign_request(data),
        }
    }
}

fn bounded(message: &str) {
    let chars = message.chars().count();
    assert!(chars <= MAX_MESSAGE_CHARS, "a message of {chars} characters: {}...", &message[..200.min(message.len())]);
}

fn recording(data: &[u8], format: Format) {
    let mut options = DecodeOptions::new(Unit::G);
    options.max_samples = MAX_SAMPLES;
    if format != Format::Wav {
        options = options.with_sample_rate(25_600.0);
    }
    match decode(data, format, &options) {
        Ok(r) => {
            assert!(!r.samples_m_s2.is_empty(), "an accepted recording has samples");
            assert!(r.samples_m_s2.len() <= MAX_SAMPLES, "{} samples over max_samples", r.samples_m_s2.len());
            assert!(r.samples_m_s2.iter().all(|v| v.is_finite()), "an accepted recording's samples are finite");
            assert!(r.sample_rate_hz.is_finite() && r.sample_rate_hz > 0.0, "sample rate {}", r.sample_rate_hz);
            bounded(&r.source);
            bounded(&r.conversion);
        }
        Err(e) => bounded(&e.to_string()),
    }
}

fn refused(errors: &[FieldError]) {
    assert!(!errors.is_empty(), "a refusal names at least one field");
    assert!(errors.len() <= MAX_FIELD_ERRORS + 1, "{} errors listed", errors.len());
    for e in errors {
        assert!(e.pointer.is_empty() || e.pointer.starts_with('/'), "pointer {:?}", e.pointer);
        bounded(&e.pointer);
        bounded(&e.message);
    }
}

fn simulation_request(data: &[u8]) {
    let request = match parse_json::<SimulationRequest>(data) {
        Ok(r) => r,
        Err(e) => return refused(&[e]),
    };
    let limits = Limits::default();
    match normalize(&request, &limits) {
        Ok(simulation) => {
            let timing = &simulation.config.timing;
            assert!(timing.internal_steps <= limits.max_steps_per_job, "{} steps accepted", timing.internal_steps);
            assert!(timing.output_samples > 0, "an accepted simulation has samples");
            assert!(timing.dt_s.is_finite() && timing.dt_s > 0.0, "time step {}", timing.dt_s);
            // What was accepted is accepted again from its stored form (the job re-reads it so).
            let again = normalize(&simulation.request, &Limits::accepted());
            assert!(again.is_ok(), "the filled request is refused: {:?}", again.err());
        }
        Err(errors) => refused(&errors),
    }
}

fn campaign_request(data: &[u8]) {
    let request = match parse_json::<CampaignRequest>(data) {
        Ok(r) => r,
        Err(e) => return refused(&[e]),
    };
    let limits = CampaignLimits { max_records: 4, max_total_steps: 4_000_000, simulation: Limits::default() };
    match plan(&request, &limits) {
        Ok(planned) => {
            assert!(!planned.records.is_empty() && planned.records.len() <= 4, "{} records", planned.records.len());
            assert_eq!(planned.records.len(), planned.document.records.len(), "a document entry per record");
        }
        Err(e) => {
            use crate::campaign::PlanError;
            match e {
                PlanError::Invalid(errors)
                | PlanError::Simulations { errors, .. }
                | PlanError::OverLimit { errors, .. } => refused(&errors),
            }
        }
    }
}
