//! The analysis of every record of the CWRU benchmark folder (`$SPALL_DATA_DIR/cwru-12k-de/`,
//! default `../shared/data`): decode (the project's MAT decoder) and analyse with the default
//! options, per record, fresh planner each time as `spall analyze` has. Prints the median and the
//! worst wall time per record. Target (issue 20): within 1.5 x of the 65 ms per record that
//! `spall analyze` took before pre-whitening, process start included. Exits non-zero when the data
//! folder is absent or an analysis fails, so a broken run cannot pass for a timing.

use spall::bearing::catalog;
use spall::signal::recording::{DecodeOptions, Format, Unit, decode, mat_variables};
use spall::signal::{AnalysisOptions, SpectrumPlanner, analyze};
use std::hint::black_box;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let data = std::env::var_os("SPALL_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let folder = data.join("cwru-12k-de");
    let Ok(entries) = std::fs::read_dir(&folder) else {
        eprintln!("diagnosis bench: {} not found (set SPALL_DATA_DIR)", folder.display());
        return ExitCode::FAILURE;
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mat"))
        .collect();
    files.sort();
    let Some(bearing) = catalog::lookup("6205-2RS JEM").map(|b| b.geometry) else {
        eprintln!("diagnosis bench: 6205-2RS JEM missing from the catalog");
        return ExitCode::FAILURE;
    };
    let options = AnalysisOptions::default();
    let mut times_ms = Vec::new();
    for path in &files {
        let start = Instant::now();
        let result = (|| -> Result<(), String> {
            let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
            let names = mat_variables(&bytes).map_err(|e| e.to_string())?;
            let de = names.iter().find(|v| v.name.ends_with("_DE_time")).ok_or("no _DE_time variable")?;
            let decode_options = DecodeOptions::new(Unit::G).with_sample_rate(12_000.0).with_variable(de.name.clone());
            let r = decode(&bytes, Format::Mat, &decode_options).map_err(|e| e.to_string())?;
            let mut planner = SpectrumPlanner::new();
            // The speed does not change the work done; the 1 HP nominal speed serves every record.
            let a = analyze(&r.samples_m_s2, r.sample_rate_hz, &bearing, 1772.0, &options, &mut planner)
                .map_err(|e| e.to_string())?;
            black_box(a);
            Ok(())
        })();
        if let Err(e) = result {
            eprintln!("diagnosis bench: {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
        times_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    if times_ms.is_empty() {
        eprintln!("diagnosis bench: no .mat files in {}", folder.display());
        return ExitCode::FAILURE;
    }
    times_ms.sort_by(f64::total_cmp);
    let median = times_ms[times_ms.len() / 2];
    let worst = times_ms[times_ms.len() - 1];
    println!(
        "diagnosis, {} CWRU records, decode + default analysis each: median {median:.1} ms, worst {worst:.1} ms \
         (target: within 1.5 x 65 ms = 97.5 ms)",
        times_ms.len()
    );
    ExitCode::SUCCESS
}
