//! The command line: one file per subcommand, sharing the request vocabulary of the API.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod analyze;
mod campaign;
mod frequencies;
mod keys;
mod openapi;
mod progress;
mod serve;
mod simulate;

/// spall: rolling-bearing vibration with early, evolving faults.
#[derive(Debug, Parser)]
#[command(name = "spall", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the HTTP service (the default when no subcommand is given).
    Serve(serve::ServeArgs),
    /// Run one simulation request and write the signal.
    Simulate(simulate::SimulateArgs),
    /// Run a campaign (sweep or life) on every core, writing manifest.csv, dataset.npz and trend.csv.
    Campaign(campaign::CampaignArgs),
    /// Print a bearing's fault frequencies at a shaft speed.
    Frequencies(frequencies::FrequenciesArgs),
    /// Analyse a measured recording: indicators, envelope lines, fault markers, verdict.
    Analyze(Box<analyze::AnalyzeArgs>),
    /// Print the OpenAPI document.
    Openapi(openapi::OpenapiArgs),
    /// Manage API keys in the configured store: create, list, revoke.
    Keys(keys::KeysArgs),
}

/// Parses the command line and runs the subcommand; the exit code says whether it worked.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Serve(serve::ServeArgs::default())) {
        Command::Serve(args) => serve::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Campaign(args) => campaign::run(args),
        Command::Frequencies(args) => frequencies::run(args),
        Command::Analyze(args) => analyze::run(*args),
        Command::Openapi(args) => openapi::run(args),
        Command::Keys(args) => keys::run(args),
    }
}

/// Writes `text` to stdout, ending it with a newline if it has none; a closed pipe (`| head`) is not
/// an error.
fn print_out(text: &str) -> ExitCode {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    let newline: &[u8] = if text.ends_with('\n') { b"" } else { b"\n" };
    match stdout.write_all(text.as_bytes()).and_then(|_| stdout.write_all(newline)).and_then(|_| stdout.flush()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(_) => ExitCode::FAILURE,
    }
}
