//! The integration tests, one binary (one link instead of one per file; CI builds once):
//! every module is one area, run alone with `cargo test --test integration <module>::`.
//!
//! Shared helpers live in `common` (a server on an ephemeral port, stores, the real binary, readers
//! of NPZ and SVG) and `data` (the real recordings under SPALL_DATA_DIR).

mod common;
mod data;

mod benchmark_cwru;
mod browser;
mod cli_campaign;
mod cli_frequencies_analyze;
mod cli_simulate;
mod durability;
mod fuzz_corpus;
mod http_analysis;
mod http_auth;
mod http_bodies;
mod http_campaigns;
mod http_cors_paths;
mod http_errors;
mod http_jobs;
mod http_openapi;
mod http_plot;
mod http_shutdown;
mod http_simulation;
mod http_spec_examples;
mod physics;
mod sensor_cwru;
mod signal_cwru;
mod store_conformance;
mod store_faults;
mod store_outage;
mod variable_speed;
