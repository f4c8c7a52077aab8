//! Replays what the fuzzers found through the checks they run (`spall::fuzz`): the committed
//! corpus of each target (`fuzz/corpus/<target>/`, inputs that reached new code) and every input a
//! fuzzer crashed on (`fuzz/regressions/<target>/`), kept after its fix.

use spall::fuzz::Target;
use std::path::{Path, PathBuf};

fn inputs(folder: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(folder) else { return Vec::new() };
    let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
    files.sort();
    files
}

fn replay(target: Target, folder: &str) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz").join(folder).join(target.name());
    let files = inputs(&dir);
    for file in &files {
        let data = std::fs::read(file).unwrap();
        let outcome = std::panic::catch_unwind(|| target.check(&data));
        assert!(outcome.is_ok(), "{} fails on {}", target.name(), file.display());
    }
    files.len()
}

#[test]
fn every_targets_corpus_and_every_crash_found_pass_their_checks() {
    for target in Target::ALL {
        let replayed = replay(target, "corpus");
        assert!(replayed >= 5, "{}: only {replayed} corpus inputs in fuzz/corpus/{}", target.name(), target.name());
        // Inputs a fuzzer crashed on, kept after their fix (a target may have none).
        replay(target, "regressions");
    }
}
