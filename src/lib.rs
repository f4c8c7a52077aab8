//! spall: rolling-bearing vibration with early, evolving local faults (Zheng, Xiang & Luo 2024).
//!
//! The pure core (`bearing`, `model`, `solver`, `signal`, `sim`, `plot`) takes values and returns values;
//! the shell does the I/O around it, its imports running downward: `store` at the bottom; `jobs`,
//! `campaign`, `problem`, `series` (the signal's encodings), `config` and `auth` on it; `http`
//! above those; `service`, which assembles them; `cli`, the command line, on top.

pub mod auth;
pub mod bearing;
pub mod campaign;
pub mod cli;
pub mod config;
pub mod fuzz;
pub mod http;
pub mod jobs;
pub mod model;
pub mod plot;
pub mod problem;
pub mod series;
pub mod service;
pub mod signal;
pub mod sim;
pub mod solver;
pub mod store;
pub mod validation;
