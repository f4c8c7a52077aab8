//! The signal as a series: which part of a job's output (`Selection`), in which encoding (NDJSON
//! lines, CSV rows, WAV frames, one JSON document), and how a stream of it ended (`StreamEnd`).
//!
//! The encoders turn chunks into bytes and nothing else: the service feeds them from the store
//! (`http::series_body`), `spall simulate` from the solver as it runs, so both write the same bytes.
//! The NDJSON lines and the JSON document are typed in `lines` (their schemas are the spec's).

mod encode;
mod lines;
mod selection;

pub use encode::{
    CsvEncoder, Encoder, NdjsonEncoder, StreamEnd, WavEncoder, json_document_channel, json_document_head,
    json_document_tail,
};
pub use lines::{ChunkLine, EndLine, HeaderLine, ProgressLine, SeriesDocument};
pub use selection::Selection;

use serde::Deserialize;

/// The encodings of `GET /v1/simulations/{id}/series`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SeriesFormat {
    /// Newline-delimited JSON: header, chunks, end; follows a running job live (default).
    #[default]
    Ndjson,
    /// `t_s,<channels...>` then one row per sample; follows a running job live.
    Csv,
    /// One JSON document with one array per channel; finished jobs only.
    Json,
    /// 32-bit float WAV, one WAV channel per signal channel, values in the channel's unit; finished jobs only.
    Wav,
}

impl SeriesFormat {
    /// The Content-Type of the response.
    pub fn media_type(self) -> &'static str {
        match self {
            Self::Ndjson => "application/x-ndjson",
            Self::Csv => "text/csv; charset=utf-8",
            Self::Json => "application/json",
            Self::Wav => "audio/wav",
        }
    }

    /// True when the format can follow a job that is still running.
    pub fn follows_live(self) -> bool {
        matches!(self, Self::Ndjson | Self::Csv)
    }
}
