//! `spall simulate`: the API's request document on the command line, the signal streamed chunk by
//! chunk in the bytes `GET /v1/simulations/{id}/series` writes, to a file or stdout.

mod json_document;

use super::progress::ProgressBar;
use crate::jobs::RunError;
use crate::jobs::simulation::run_error;
use crate::problem::Problem;
use crate::series::{CsvEncoder, Encoder, NdjsonEncoder, Selection, StreamEnd};
use crate::sim::{self, Chunk, Flow, RunSummary, SimError, Simulation, SimulationRequest};
use crate::validation::{FieldError, number};
use json_document::JsonDocument;
use std::fs::File;
use std::io::{IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// Largest request document read: the service's default `server.body_limit_bytes`.
const MAX_REQUEST_BYTES: u64 = 32 << 20;

/// Samples per channel per chunk unless `--chunk-samples` says otherwise.
pub const DEFAULT_CHUNK_SAMPLES: u32 = 4096;

/// Exit code of a request that does not parse or validate.
const EXIT_BAD_INPUT: u8 = 2;

/// Encodings of the signal, as the API's `format=` names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OutputFormat {
    /// A header `t_s,<channels...>`, then one row per sample.
    #[default]
    Csv,
    /// Newline-delimited JSON: a header line, one line per chunk, an end line.
    Ndjson,
    /// One JSON document with one array per channel, written once the run has succeeded.
    Json,
}

/// Arguments of `spall simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// The request document (the JSON `POST /v1/simulations` takes), or `-` for stdin; without it,
    /// the empty request (every default).
    #[arg(long, value_name = "FILE|-")]
    pub request: Option<String>,
    /// Start from this preset (`GET /v1/presets`); the request's fields override it.
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// Encoding of the signal.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
    /// Write the signal to this file instead of stdout.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Samples per channel in each chunk (one NDJSON chunk line each), 1 to 1048576.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_CHUNK_SAMPLES,
          value_parser = clap::value_parser!(u32).range(1..=1_048_576))]
    pub chunk_samples: u32,
    /// No summary on stderr (errors are still reported).
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `spall simulate`: exit 0 on success, 2 for a bad request or arguments, 1 for a failed run.
pub fn run(args: SimulateArgs) -> ExitCode {
    let simulation = match load(&args) {
        Ok(s) => s,
        Err(lines) => {
            for line in lines {
                eprintln!("error: {line}");
            }
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let output = match Output::open(args.out.as_deref()) {
        Ok(o) => o,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let show_progress = !args.quiet && std::io::stderr().is_terminal() && !output.is_terminal;
    let started = Instant::now();
    let outcome = simulate(&simulation, args.format, args.chunk_samples as usize, output, show_progress);
    let wall = started.elapsed();
    match outcome {
        Ok(summary) => {
            if !args.quiet {
                eprintln!("{}", describe(&simulation, &summary, wall));
            }
            ExitCode::SUCCESS
        }
        // `spall simulate | head`: the reader had enough.
        Err(Failure::Write(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(Failure::Write(e)) => {
            eprintln!("error: writing the output: {e}");
            ExitCode::FAILURE
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: the run failed: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The request from `--request` and `--preset`, normalised against the default limits.
fn load(args: &SimulateArgs) -> Result<Simulation, Vec<String>> {
    let mut request = match args.request.as_deref() {
        None => SimulationRequest::default(),
        Some(source) => {
            let bytes = read_request(source).map_err(|m| vec![m])?;
            sim::parse_json::<SimulationRequest>(&bytes).map_err(|e| vec![field_line(&e, Some(source))])?
        }
    };
    if let Some(name) = &args.preset {
        match &request.preset {
            Some(given) if given != name => {
                return Err(vec![format!(
                    "/preset: the request names preset {given:?} and --preset names {name:?}; give one of them"
                )]);
            }
            _ => request.preset = Some(name.clone()),
        }
    }
    // The service's limits as `spall serve` loads them (embedded defaults, SPALL_LIMITS__* variables).
    let limits = crate::config::Config::load(None)
        .map_err(|e| vec![format!("the embedded configuration does not load: {e}")])?
        .limits
        .simulation_limits();
    sim::normalize(&request, &limits).map_err(|errors| errors.iter().map(|e| field_line(e, None)).collect())
}

/// One field error as `pointer: message`; a document-level error names its source instead.
/// A field beyond a configured limit names it (`limits.max_duration_s = 20`) unless its message does.
pub(super) fn field_line(e: &FieldError, source: Option<&str>) -> String {
    let line = match (e.pointer.is_empty(), source) {
        (false, _) => format!("{}: {}", e.pointer, e.message),
        (true, Some("-")) => format!("request on stdin: {}", e.message),
        (true, Some(path)) => format!("{path}: {}", e.message),
        (true, None) => e.message.clone(),
    };
    match e.limit {
        Some(limit) if !e.message.contains(limit.name()) => {
            format!("{line} ({} = {})", limit.name(), number(limit.value()))
        }
        _ => line,
    }
}

/// Reads the request document from a file or stdin, refusing one larger than the service would take.
pub(super) fn read_request(source: &str) -> Result<Vec<u8>, String> {
    let reader: Box<dyn Read> = if source == "-" {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(File::open(source).map_err(|e| format!("--request {source}: {e}"))?)
    };
    let mut bytes = Vec::new();
    reader.take(MAX_REQUEST_BYTES + 1).read_to_end(&mut bytes).map_err(|e| format!("--request {source}: {e}"))?;
    if bytes.len() as u64 > MAX_REQUEST_BYTES {
        return Err(format!("--request {source}: the document exceeds the limit of {MAX_REQUEST_BYTES} bytes"));
    }
    Ok(bytes)
}

/// Where the signal goes.
struct Output {
    writer: Box<dyn Write>,
    /// The file created for `--out`, removed again if a JSON run fails before writing anything.
    path: Option<PathBuf>,
    /// stdout is a terminal: a progress line on the same screen would tear the rows.
    is_terminal: bool,
}

impl Output {
    /// Creates `--out FILE` before the run, so an unwritable path fails before minutes of work.
    fn open(path: Option<&Path>) -> Result<Self, String> {
        const BUFFER: usize = 1 << 16;
        match path {
            Some(p) => {
                let file = File::create(p).map_err(|e| format!("--out {}: {e}", p.display()))?;
                Ok(Self {
                    writer: Box::new(std::io::BufWriter::with_capacity(BUFFER, file)),
                    path: Some(p.to_owned()),
                    is_terminal: false,
                })
            }
            None => {
                let stdout = std::io::stdout();
                let is_terminal = stdout.is_terminal();
                Ok(Self {
                    writer: Box::new(std::io::BufWriter::with_capacity(BUFFER, stdout.lock())),
                    path: None,
                    is_terminal,
                })
            }
        }
    }
}

/// Why a simulation did not complete.
enum Failure {
    /// The run stopped with an error (after its end marker was written for the streamed formats).
    Run(SimError),
    /// The output could not be written.
    Write(std::io::Error),
}

/// The encoding in use: a streamed format writes each chunk at once, JSON spills to temporary files.
enum Writer {
    Streamed(Box<dyn Encoder>),
    Document(JsonDocument),
}

/// Runs the simulation, writing every chunk as it comes.
fn simulate(
    simulation: &Simulation,
    format: OutputFormat,
    chunk_samples: usize,
    mut output: Output,
    show_progress: bool,
) -> Result<RunSummary, Failure> {
    let selection = selection_of(simulation);
    let mut writer = match format {
        OutputFormat::Csv => Writer::Streamed(Box::new(CsvEncoder::new(selection.clone()))),
        OutputFormat::Ndjson => Writer::Streamed(Box::new(NdjsonEncoder::new(selection.clone()))),
        OutputFormat::Json => Writer::Document(JsonDocument::new(selection.clone()).map_err(Failure::Write)?),
    };
    if let Writer::Streamed(encoder) = &mut writer {
        output.writer.write_all(&encoder.header()).map_err(Failure::Write)?;
    }

    let total_s = simulation.plan.internal_steps as f64 * simulation.plan.time_step_s;
    let mut bar = show_progress.then(ProgressBar::new);
    let mut sent = 0u64;
    let mut write_error = None;
    let cancel = AtomicBool::new(false);
    let result = sim::run(
        simulation,
        chunk_samples,
        &cancel,
        &mut |p| {
            if let Some(bar) = bar.as_mut() {
                bar.update(p.fraction, || format!("t = {:.3} / {total_s:.3} s", p.simulated_s));
            }
        },
        &mut |chunk: Chunk| {
            let written = match &mut writer {
                Writer::Streamed(encoder) => {
                    let columns: Vec<&[f32]> = chunk.samples.iter().map(Vec::as_slice).collect();
                    output.writer.write_all(&encoder.chunk(chunk.start_sample, &columns))
                }
                Writer::Document(document) => document.push(&chunk.samples),
            };
            match written {
                Ok(()) => {
                    sent += chunk.len() as u64;
                    Flow::Continue
                }
                Err(e) => {
                    write_error = Some(e);
                    Flow::Stop
                }
            }
        },
    );
    if let Some(bar) = bar.as_mut() {
        bar.clear();
    }
    if let Some(e) = write_error {
        return Err(Failure::Write(e));
    }
    let end = match &result {
        Ok(_) => StreamEnd::Complete { status: "succeeded" },
        // The service's own mapping, so a stream ends with the problem the API would send.
        Err(e) => match run_error(e, simulation.config.timing.dt_s) {
            RunError::Cancelled { .. } => StreamEnd::Cancelled,
            RunError::Failed(failure) => StreamEnd::Failed(Box::new(Problem::from_failure(&failure))),
        },
    };
    let written = match (&mut writer, &result) {
        (Writer::Streamed(encoder), _) => output.writer.write_all(encoder.end(sent, &end).as_bytes()),
        (Writer::Document(document), Ok(_)) => document.write_to(&mut output.writer, "succeeded"),
        (Writer::Document(_), Err(_)) => {
            // One document or none: a failed run leaves no half-written file behind.
            if let Some(path) = &output.path {
                let _ = std::fs::remove_file(path);
            }
            Ok(())
        }
    };
    written.and_then(|()| output.writer.flush()).map_err(Failure::Write)?;
    result.map_err(Failure::Run)
}

/// Every channel of the simulation, the whole signal: the selection a plain `GET .../series` makes.
fn selection_of(simulation: &Simulation) -> Selection {
    let config = &simulation.config;
    let channels = &config.output.channels;
    Selection {
        channels: (0..channels.len()).collect(),
        names: channels.iter().map(|c| c.name().to_owned()).collect(),
        units: channels.iter().map(|c| c.unit().to_owned()).collect(),
        first: 0,
        end: config.timing.output_samples,
        sample_rate_hz: config.output.sample_rate_hz,
        total: config.timing.output_samples,
    }
}

/// The summary printed to stderr: what ran, how hard Newton worked, and how fast.
fn describe(simulation: &Simulation, summary: &RunSummary, wall: Duration) -> String {
    let config = &simulation.config;
    let output = &config.output;
    let simulated_s = summary.internal_steps as f64 * summary.time_step_s;
    let wall_s = wall.as_secs_f64().max(1e-9);
    format!(
        "spall simulate: {samples} samples x {channels} channels at {rate} Hz ({duration} s after {settle} s of settling)\n  \
         {steps} steps of dt = {dt:.7e} s ({n} per sample), {mean:.2} Newton iterations per step (max {max})\n  \
         wall {wall_s:.2} s for {simulated_s:.3} s simulated: {factor:.2}x real time, {ns:.0} ns per step",
        samples = summary.output_samples,
        channels = output.channels.len(),
        rate = output.sample_rate_hz,
        duration = output.duration_s,
        settle = output.settle_s,
        steps = summary.internal_steps,
        dt = summary.time_step_s,
        n = config.timing.steps_per_sample,
        mean = summary.mean_iterations_per_step(),
        max = summary.max_iterations_per_step,
        factor = simulated_s / wall_s,
        ns = wall_s * 1e9 / summary.internal_steps.max(1) as f64,
    )
}
