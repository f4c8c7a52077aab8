//! The real recordings of `../shared/data` (see its README), found through `SPALL_DATA_DIR`.
//!
//! A test skips only when the whole data folder is absent, and says so on the terminal and in CI's
//! count (`common::skip`). A folder that is there but lacks
//! a file is a failure, and so is an absent folder when `SPALL_REQUIRE_DATA=1` (CI sets it).

use std::path::PathBuf;

/// `SPALL_DATA_DIR`, defaulting to `../shared/data` beside the repository.
pub fn data_dir() -> PathBuf {
    match std::env::var_os("SPALL_DATA_DIR") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    }
}

/// The path of `cwru/<file>`, or `None` after a loud message when the data folder is absent.
pub fn cwru_file(file: &str) -> Option<PathBuf> {
    data_file("cwru", file)
}

/// The path of `<folder>/<file>` under the data folder, or `None` after a loud message when the
/// folder is absent (a failure under `SPALL_REQUIRE_DATA=1`).
pub fn data_file(folder: &str, file: &str) -> Option<PathBuf> {
    let folder = data_dir().join(folder);
    if !folder.is_dir() {
        let required = std::env::var("SPALL_REQUIRE_DATA").is_ok_and(|v| v == "1");
        assert!(!required, "SPALL_REQUIRE_DATA=1 but {} is not a folder", folder.display());
        crate::common::skip::skipped(
            &format!("the real-data test for {file}"),
            &format!("{} not found (set SPALL_DATA_DIR to the folder holding cwru/)", folder.display()),
        );
        return None;
    }
    let path = folder.join(file);
    assert!(path.is_file(), "{} is missing from the data folder {}", file, folder.display());
    Some(path)
}

/// The folder `cwru-12k-de/` (the whole 12 kHz drive-end fault set), or `None` after a loud
/// message when the data folder is absent (a failure with `SPALL_REQUIRE_DATA=1`).
pub fn benchmark_dir() -> Option<PathBuf> {
    let folder = data_dir().join("cwru-12k-de");
    if !folder.is_dir() {
        let required = std::env::var("SPALL_REQUIRE_DATA").is_ok_and(|v| v == "1");
        assert!(!required, "SPALL_REQUIRE_DATA=1 but {} is not a folder", folder.display());
        crate::common::skip::skipped(
            "the CWRU benchmark test",
            &format!("{} not found (set SPALL_DATA_DIR to the folder holding cwru-12k-de/)", folder.display()),
        );
        return None;
    }
    Some(folder)
}
