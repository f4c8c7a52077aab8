//! The NDJSON lines of a series and its one-document JSON form, as types: what the spec documents
//! (`http::openapi` puts them on `GET /v1/simulations/{id}/series`) and what the encoders write.
//!
//! The header and end lines are serialised from these types. Chunk lines and the document are
//! written by hand, value by value (a chunk can hold millions of samples); the tests read those
//! bytes back into these types and hold their fields to the types' own, so the hand-written
//! bytes and the documented types cannot drift apart. The lines' schemas allow more fields (the
//! spec adds the `type` to each); the document's refuses any it does not name.
//!
//! Every line has a `type`: `header`, `chunk`, `progress` (a keep-alive), `end`, or `error` (a problem document, whose own
//! type URI moves to `problem_type`, with `samples` sent before the failure).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The first line: what the chunks will carry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct HeaderLine {
    /// Samples per second of every channel (Hz).
    pub sample_rate_hz: f64,
    /// Time of the first sample sent (s from the start of the output).
    pub start_s: f64,
    /// The channels, in the order of the request (or of `channels=`).
    pub channels: Vec<String>,
    /// The unit of each channel, by name (`m/s^2`, `m/s`, `m`, `mm`...).
    pub units: BTreeMap<String, String>,
    /// Samples per channel the stream will carry if the job succeeds.
    pub samples_expected: u64,
}

/// One chunk of the signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ChunkLine {
    /// The chunk's place in this stream, from 0.
    pub index: u64,
    /// Time of its first sample (s from the start of the output).
    pub start_s: f64,
    /// Its samples, one array per channel by name, each in the channel's unit (see the header).
    pub samples: BTreeMap<String, Vec<f32>>,
}

/// A keep-alive while a live stream has no new chunk: how far the job is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ProgressLine {
    /// The job's status (`queued` or `running`).
    pub status: String,
    /// Its progress, 0 to 1.
    pub progress: f64,
    /// Samples per channel sent so far in this stream.
    pub samples: u64,
}

/// The last line of a stream that was not cut short by a failure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct EndLine {
    /// Samples per channel sent.
    pub samples: u64,
    /// The job's status then: `succeeded` (or `running` and the like, for a window that ended
    /// before the signal did), `cancelled`, or `gone` when the job was deleted meanwhile.
    pub status: String,
}

/// `format=json`: the whole window of a finished job in one document.
#[derive(Debug, Clone, PartialEq, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SeriesDocument {
    /// Samples per second of every channel (Hz).
    pub sample_rate_hz: f64,
    /// Time of the first sample (s from the start of the output).
    pub start_s: f64,
    /// The channels, in order.
    pub channels: Vec<String>,
    /// The unit of each channel, by name.
    pub units: BTreeMap<String, String>,
    /// The job's status (`succeeded`, `cancelled` or `failed`: what it stored is served).
    pub status: String,
    /// One array per channel, by name, in the channel's unit.
    pub samples: BTreeMap<String, Vec<f32>>,
    /// Samples per channel in the document.
    pub sample_count: u64,
}
