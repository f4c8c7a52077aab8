//! `spall campaign`: a campaign (the JSON `POST /v1/campaigns` takes) run on this machine on every
//! core, through the service's own queue and runner on an SQLite store inside the output folder, so
//! that a run stopped by Ctrl-C, a crash or a reboot resumes where it stopped when started again on
//! the same folder. Once every record has finished it writes `manifest.csv`, `dataset.npz` and, for
//! a life, `trend.csv` and `trend.json`.

use super::progress::ProgressBar;
use super::simulate::{field_line, read_request};
use crate::campaign::dataset::{records_of, shape, write_npz};
use crate::campaign::manifest::manifest;
use crate::campaign::trend::{TrendDocument, trend};
use crate::campaign::{CampaignDocument, CampaignRequest, PlanError, plan};
use crate::config::Config;
use crate::jobs::{Admission, JobMetrics, JobQueue, Registry, Runner, RunnerConfig, SimulationJob, TenantQuota};
use crate::store::{
    CampaignId, CampaignQuery, CampaignRecord, CampaignTally, DEFAULT_TENANT, Retention, SqliteStore, Store,
};
use crate::validation::{limit_of, number};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The store of the run, inside the output folder.
pub const STORE_FILE: &str = "campaign.sqlite";

/// The name this machine's runner registers under: a restarted run finds the records its previous
/// life left running by it, and queues them again at once.
const INSTANCE_NAME: &str = "spall-campaign";

/// Exit code of a request that does not parse or validate, or a folder holding another campaign.
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code of a run stopped by Ctrl-C (run again to resume).
const EXIT_INTERRUPTED: u8 = 130;

/// How often the progress is read from the store.
const POLL: Duration = Duration::from_millis(200);

/// Arguments of `spall campaign`.
#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    /// The campaign request (the JSON `POST /v1/campaigns` takes, presets allowed), or `-` for stdin.
    #[arg(long, value_name = "FILE|-")]
    pub request: String,
    /// The output folder (created if missing). Running again on the same folder resumes the campaign.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Records simulated at once (default: one per core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub workers: Option<u32>,
    /// No progress on stderr (errors and the final summary are still reported).
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `spall campaign`: exit 0 when every record succeeded, 1 when some did not (the files are
/// written all the same), 2 for a bad request or folder, 130 when interrupted.
pub fn run(args: CampaignArgs) -> ExitCode {
    let request = match load(&args.request) {
        Ok(r) => r,
        Err(lines) => return bad_input(&lines),
    };
    let runtime = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    runtime.block_on(run_campaign(request, args))
}

fn bad_input(lines: &[String]) -> ExitCode {
    for line in lines {
        eprintln!("error: {line}");
    }
    ExitCode::from(EXIT_BAD_INPUT)
}

fn load(source: &str) -> Result<CampaignRequest, Vec<String>> {
    let bytes = read_request(source).map_err(|m| vec![m])?;
    crate::sim::parse_json::<CampaignRequest>(&bytes).map_err(|e| vec![field_line(&e, Some(source))])
}

/// The service's default limits (config/default.toml), so a campaign the CLI runs is one the
/// service would take.
fn default_config() -> Result<Config, String> {
    Config::load(None).map_err(|e| format!("the embedded configuration does not load: {e}"))
}

/// The refusal of a plan, one line per field.
fn plan_refusal(e: PlanError) -> Vec<String> {
    let (errors, limit) = match e {
        PlanError::Invalid(errors) => (errors, None),
        PlanError::Simulations { errors, causes } => (errors, limit_of(&causes)),
        PlanError::OverLimit { errors, limit } => (errors, Some(limit)),
    };
    let mut lines: Vec<String> = errors.iter().map(|e| field_line(e, None)).collect();
    if let Some(limit) = limit {
        lines.push(format!("the campaign exceeds {} = {} (the service's limit)", limit.name(), number(limit.value())));
    }
    lines
}

async fn run_campaign(request: CampaignRequest, args: CampaignArgs) -> ExitCode {
    let config = match default_config() {
        Ok(c) => c,
        Err(e) => return bad_input(&[e]),
    };
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        return bad_input(&[format!("--out {}: {e}", args.out.display())]);
    }
    let store: Arc<dyn Store> = match SqliteStore::open(&args.out.join(STORE_FILE), 4).await {
        Ok(s) => Arc::new(s),
        Err(e) => return bad_input(&[format!("--out {}: the campaign store does not open: {e}", args.out.display())]),
    };
    let workers = args.workers.map_or_else(|| config.jobs.effective_workers(), |n| n as usize);
    let limits = config.limits.campaign_limits();
    // Planning normalises every record (model and static state): solver work, off the reactor.
    let planned = match tokio::task::spawn_blocking(move || plan(&request, &limits)).await {
        Ok(Ok(p)) => p,
        Ok(Err(e)) => return bad_input(&plan_refusal(e)),
        Err(e) => return bad_input(&[format!("planning failed: {e}")]),
    };
    let draining = Arc::new(AtomicBool::new(false));
    let admission = Admission {
        queue_capacity: config.jobs.queue_capacity,
        retry_after_s: config.jobs.retry_after_s,
        // The folder is the user's own disk: the dataset's 4 GiB bound is the one that holds.
        max_bytes: u64::MAX,
        max_attempts: config.jobs.max_attempts,
    };
    let queue = JobQueue::new(Arc::clone(&store), admission, Arc::clone(&draining));
    let (campaign, resumed) = match existing(&*store, &args.out, &planned.document).await {
        Ok(Some(campaign)) => (campaign, true),
        Ok(None) => match submit(&queue, planned, config.jobs.chunk_samples).await {
            Ok(c) => (c, false),
            Err(e) => return bad_input(&[e]),
        },
        Err(lines) => return bad_input(&lines),
    };
    let document: CampaignDocument = match serde_json::from_value(campaign.document.clone()) {
        Ok(d) => d,
        Err(e) => return bad_input(&[format!("the stored campaign does not read: {e}")]),
    };
    let registry = Registry::new().register::<SimulationJob>(Arc::new(crate::jobs::simulation::real_work()));
    let runner_config = RunnerConfig {
        workers,
        instance_name: INSTANCE_NAME.into(),
        heartbeat: Duration::from_secs(1),
        lease: Duration::from_secs(5),
        retention_interval: Duration::from_secs(3600),
        retention: Retention { max_jobs: u64::MAX, max_bytes: u64::MAX, max_age: None, batch: 100 },
    };
    let runner =
        match Runner::start(Arc::clone(&store), registry, runner_config, Arc::new(JobMetrics::default()), draining)
            .await
        {
            Ok(r) => r,
            Err(e) => return bad_input(&[format!("the runner does not start: {e}")]),
        };
    let started = Instant::now();
    let progress = Progress::new(&args, campaign.records, workers, resumed);
    let outcome = tokio::select! {
        tally = follow(&*store, campaign.id, progress) => tally,
        _ = tokio::signal::ctrl_c() => Err("interrupted".to_string()),
    };
    // Running records finish within the grace, or go back to the queue for the next run.
    runner.drain(Duration::from_secs(2)).await;
    let tally = match outcome {
        Ok(t) => t,
        Err(why) => {
            eprintln!(
                "spall campaign: {why}; run the same command again to resume ({} holds the campaign)",
                args.out.display()
            );
            return ExitCode::from(EXIT_INTERRUPTED);
        }
    };
    match write_outputs(&*store, &campaign, &document, &args.out).await {
        Ok(written) => {
            eprintln!("{}", describe(&campaign, &tally, workers, started.elapsed(), &written));
            if tally.succeeded == u64::from(campaign.records) { ExitCode::SUCCESS } else { ExitCode::FAILURE }
        }
        Err(e) => {
            eprintln!("error: writing the outputs: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The campaign the folder holds already, if it is this request's; an error if it holds another.
async fn existing(
    store: &dyn Store,
    out: &Path,
    planned: &CampaignDocument,
) -> Result<Option<CampaignRecord>, Vec<String>> {
    let query = CampaignQuery { limit: 2, cursor: None, tenant: None };
    let page = store.list_campaigns(&query).await.map_err(|e| vec![format!("the campaign store: {e}")])?;
    let Some((campaign, _)) = page.campaigns.into_iter().next() else {
        return Ok(None);
    };
    let stored: CampaignDocument = serde_json::from_value(campaign.document.clone())
        .map_err(|e| vec![format!("the stored campaign does not read: {e}")])?;
    if stored.request != planned.request {
        return Err(vec![format!(
            "{} holds campaign {} of another request; give another --out, or delete the folder to start over",
            out.display(),
            campaign.id
        )]);
    }
    Ok(Some(campaign))
}

async fn submit(
    queue: &JobQueue,
    planned: crate::campaign::CampaignPlan,
    chunk_samples: usize,
) -> Result<CampaignRecord, String> {
    let kind = match planned.document.request {
        CampaignRequest::Sweep { .. } => "sweep",
        CampaignRequest::Life { .. } => "life",
    };
    let campaign = CampaignRecord {
        id: CampaignId::now_v7(),
        tenant: DEFAULT_TENANT.into(),
        kind: kind.into(),
        created_at: chrono::Utc::now(),
        records: planned.records.len() as u32,
        cancel_requested: false,
        document: serde_json::to_value(&planned.document).map_err(|e| e.to_string())?,
    };
    let jobs = planned
        .records
        .into_iter()
        .map(|s| SimulationJob::new_job(s, chunk_samples, DEFAULT_TENANT, TenantQuota::UNBOUNDED))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    queue.submit_campaign(&campaign, jobs).await.map_err(|e| format!("the campaign was not queued: {e}"))?;
    Ok(campaign)
}

/// What the user sees while the records run: a bar on a terminal, a line per finished record
/// otherwise, nothing with `--quiet`.
struct Progress {
    bar: Option<ProgressBar>,
    lines: bool,
    records: u64,
    reported: Option<u64>,
}

impl Progress {
    fn new(args: &CampaignArgs, records: u32, workers: usize, resumed: bool) -> Self {
        let terminal = std::io::stderr().is_terminal();
        if !args.quiet {
            let what = if resumed { "resuming" } else { "running" };
            eprintln!("spall campaign: {what} {records} records on {workers} workers in {}", args.out.display());
        }
        Self {
            bar: (!args.quiet && terminal).then(ProgressBar::new),
            lines: !args.quiet && !terminal,
            records: u64::from(records),
            reported: None,
        }
    }

    fn show(&mut self, t: &CampaignTally) {
        let done = t.succeeded + t.failed + t.cancelled;
        if let Some(bar) = self.bar.as_mut() {
            let fraction = t.progress_sum / self.records.max(1) as f64;
            bar.update(fraction, || format!("{done} / {} records ({} running)", self.records, t.running));
        }
        if self.lines && self.reported != Some(done) {
            self.reported = Some(done);
            let failed = if t.failed + t.cancelled > 0 {
                format!(", {} failed, {} cancelled", t.failed, t.cancelled)
            } else {
                String::new()
            };
            eprintln!("spall campaign: {done} / {} records done ({} succeeded{failed})", self.records, t.succeeded);
        }
    }

    fn clear(&mut self) {
        if let Some(bar) = self.bar.as_mut() {
            bar.clear();
        }
    }
}

/// Follows the campaign in the store until every record has finished.
async fn follow(store: &dyn Store, id: CampaignId, mut progress: Progress) -> Result<CampaignTally, String> {
    loop {
        let (_, tally) = store.campaign(id).await.map_err(|e| format!("the campaign store failed: {e}"))?;
        progress.show(&tally);
        if tally.queued + tally.running == 0 {
            progress.clear();
            return Ok(tally);
        }
        tokio::time::sleep(POLL).await;
    }
}

/// The files written and their sizes.
struct Written {
    files: Vec<(PathBuf, u64)>,
    notes: Vec<String>,
}

/// Writes `manifest.csv`, `dataset.npz` and a life's `trend.csv` and `trend.json`, each through a
/// temporary file renamed into place, so a file present is whole.
async fn write_outputs(
    store: &dyn Store,
    campaign: &CampaignRecord,
    document: &CampaignDocument,
    out: &Path,
) -> Result<Written, String> {
    let records = records_of(store, campaign).await.map_err(|e| e.to_string())?;
    let table = manifest(document, &records);
    let mut written = Written { files: Vec::new(), notes: Vec::new() };
    written.files.push(write_file(&out.join("manifest.csv"), table.csv().as_bytes())?);
    if matches!(document.request, CampaignRequest::Life { .. }) {
        let life = trend(&table);
        written.files.push(write_file(&out.join("trend.csv"), life.table().csv().as_bytes())?);
        let report = TrendDocument::of(campaign.id, document, &life);
        let json = serde_json::to_vec_pretty(&report).map_err(|e| e.to_string())?;
        written.files.push(write_file(&out.join("trend.json"), &json)?);
        written.notes.push(match (document.failure_h, report.detection_h) {
            (Some(f), Some(d)) => format!("failure at {f:.3} h; the diagnosis first names the fault at {d:.3} h"),
            (Some(f), None) => format!("failure at {f:.3} h; the diagnosis never names the fault"),
            (None, Some(d)) => format!("censored life; the diagnosis first names the fault at {d:.3} h"),
            (None, None) => "censored life; the diagnosis never names the fault".into(),
        });
    }
    match shape(&records) {
        Ok(shape) => written.files.push(write_dataset(store, document, &shape, &out.join("dataset.npz")).await?),
        Err(why) => written.notes.push(format!("no dataset.npz: {why}")),
    }
    Ok(written)
}

fn part_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".part");
    path.with_file_name(name)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(PathBuf, u64), String> {
    let part = part_path(path);
    std::fs::write(&part, bytes)
        .and_then(|()| std::fs::rename(&part, path))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((path.to_owned(), bytes.len() as u64))
}

async fn write_dataset(
    store: &dyn Store,
    document: &CampaignDocument,
    shape: &crate::campaign::dataset::DatasetShape,
    path: &Path,
) -> Result<(PathBuf, u64), String> {
    let part = part_path(path);
    let at = |e: std::io::Error| format!("{}: {e}", path.display());
    let mut file = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&part).map_err(at)?);
    let (tx, mut rx) = tokio::sync::mpsc::channel(16);
    let writer = async move { write_npz(store, document, shape, &tx).await };
    let mut bytes = 0u64;
    let mut failure = None;
    let reader = async {
        while let Some(piece) = rx.recv().await {
            let piece = piece.map_err(at)?;
            bytes += piece.len() as u64;
            // A write to the page cache; the file is flushed once, at the end.
            file.write_all(&piece).map_err(at)?;
        }
        Ok::<(), String>(())
    };
    // The writer drops its sender when it ends, which ends the reader.
    let (written, read) = tokio::join!(writer, reader);
    if let Err(e) = written {
        failure = Some(e.to_string());
    }
    read?;
    if let Some(e) = failure {
        return Err(format!("{}: {e}", path.display()));
    }
    file.flush().map_err(at)?;
    drop(file);
    std::fs::rename(&part, path).map_err(at)?;
    Ok((path.to_owned(), bytes))
}

fn describe(campaign: &CampaignRecord, t: &CampaignTally, workers: usize, wall: Duration, written: &Written) -> String {
    let mut lines = vec![format!(
        "spall campaign: {} records ({} succeeded, {} failed, {} cancelled) in {:.1} s on {workers} workers",
        campaign.records,
        t.succeeded,
        t.failed,
        t.cancelled,
        wall.as_secs_f64()
    )];
    for (path, bytes) in &written.files {
        lines.push(format!("  wrote {} ({bytes} bytes)", path.display()));
    }
    for note in &written.notes {
        lines.push(format!("  {note}"));
    }
    lines.join("\n")
}
