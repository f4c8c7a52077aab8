//! The signal as a stream: NDJSON, CSV, JSON and WAV encoders, and the follower that feeds them chunk by chunk.
//!
//! A stream holds one chunk at a time (plus a bounded channel of encoded bytes), whatever the signal's length.

use super::error::ApiError;
use super::problem::Problem;
use crate::store::{ChunkRead, JobId, JobRecord, SeriesEnd, Store, StoreError, StoredChunk};
use crate::validation::FieldError;
use axum::body::{Body, Bytes};
use serde::Deserialize;
use std::fmt::Write as _;
use std::sync::Arc;
use tokio::sync::mpsc;

/// Encoded pieces in flight per stream: bounds a slow client's memory to a few chunks.
const IN_FLIGHT: usize = 4;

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

/// Which channels and samples a stream carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Indices into the job's channels.
    pub channels: Vec<usize>,
    /// Their names.
    pub names: Vec<String>,
    /// Their units.
    pub units: Vec<String>,
    /// First sample (inclusive).
    pub first: u64,
    /// Last sample (exclusive).
    pub end: u64,
    /// Sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Samples per channel of the whole signal when it succeeds.
    pub total: u64,
}

impl Selection {
    /// Validates `channels`, `start_s` and `end_s` against the job's plan.
    pub fn of(
        record: &JobRecord,
        channels: Option<&str>,
        start_s: Option<f64>,
        end_s: Option<f64>,
    ) -> Result<Self, ApiError> {
        let plan = &record.plan;
        let mut errors = Vec::new();
        let mut indices = Vec::new();
        match channels {
            None => indices.extend(0..plan.channels.len()),
            Some(list) => {
                for name in list.split(',').map(str::trim) {
                    match plan.channels.iter().position(|c| c == name) {
                        Some(i) if indices.contains(&i) => {
                            errors.push(FieldError::new("/channels".into(), format!("{name} is listed twice")))
                        }
                        Some(i) => indices.push(i),
                        None => errors.push(FieldError::new(
                            "/channels".into(),
                            format!(
                                "{name:?} is not a channel of this simulation; it has {}",
                                plan.channels.join(", ")
                            ),
                        )),
                    }
                }
            }
        }
        let fs = plan.sample_rate_hz;
        let duration = plan.total_samples as f64 / fs;
        let mut check_time = |name: &str, v: Option<f64>| -> Option<f64> {
            let v = v?;
            if !v.is_finite() || v < 0.0 || v > duration {
                errors.push(FieldError::new(
                    format!("/{name}"),
                    format!("{v} s is outside the signal, [0, {duration}] s"),
                ));
                return None;
            }
            Some(v)
        };
        let start = check_time("start_s", start_s);
        let stop = check_time("end_s", end_s);
        if let (Some(a), Some(b)) = (start, stop)
            && b <= a
        {
            errors.push(FieldError::new("/end_s".into(), format!("{b} s is not after start_s {a} s")));
        }
        if !errors.is_empty() {
            return Err(ApiError::Validation(errors));
        }
        let to_sample = |t: f64| ((t * fs).ceil() as u64).min(plan.total_samples);
        Ok(Self {
            names: indices.iter().map(|&i| plan.channels[i].clone()).collect(),
            units: indices.iter().map(|&i| plan.units[i].clone()).collect(),
            channels: indices,
            first: start.map_or(0, to_sample),
            end: stop.map_or(plan.total_samples, to_sample),
            sample_rate_hz: fs,
            total: plan.total_samples,
        })
    }

    /// The part of `chunk` inside the selection: (first sample, one slice per selected channel).
    fn cut<'a>(&self, chunk: &'a StoredChunk) -> Option<(u64, Vec<&'a [f32]>)> {
        let c0 = chunk.start_sample;
        let c1 = c0 + chunk.len() as u64;
        let (a, b) = (c0.max(self.first), c1.min(self.end));
        if a >= b {
            return None;
        }
        let (lo, hi) = ((a - c0) as usize, (b - c0) as usize);
        Some((a, self.channels.iter().map(|&i| &chunk.samples[i][lo..hi]).collect()))
    }
}

/// How a stream ended, for the encoder's last words.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamEnd {
    /// Every selected sample was sent; `status` is the job's status then.
    Complete {
        /// The job's status word.
        status: &'static str,
    },
    /// The job was cancelled.
    Cancelled,
    /// The job failed, or vanished mid-stream.
    Failed(Box<Problem>),
}

/// Turns chunks into bytes of one format.
pub trait Encoder: Send + 'static {
    /// What comes before the first chunk.
    fn header(&mut self) -> Vec<u8>;
    /// One chunk: its first sample and one slice per selected channel.
    fn chunk(&mut self, first_sample: u64, columns: &[&[f32]]) -> Vec<u8>;
    /// The end of the stream, after `samples` samples per channel.
    fn end(&mut self, samples: u64, how: &StreamEnd) -> String;
}

/// NDJSON lines as DESIGN.md describes them.
pub struct NdjsonEncoder {
    selection: Selection,
    index: u64,
}

impl NdjsonEncoder {
    /// An encoder for `selection`.
    pub fn new(selection: Selection) -> Self {
        Self { selection, index: 0 }
    }
}

fn json_string(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

impl Encoder for NdjsonEncoder {
    fn header(&mut self) -> Vec<u8> {
        let s = &self.selection;
        let units: serde_json::Map<String, serde_json::Value> =
            s.names.iter().zip(&s.units).map(|(n, u)| (n.clone(), serde_json::Value::from(u.clone()))).collect();
        let header = serde_json::json!({
            "type": "header",
            "sample_rate_hz": s.sample_rate_hz,
            "start_s": s.first as f64 / s.sample_rate_hz,
            "channels": s.names,
            "units": units,
            "samples_expected": s.end - s.first,
        });
        format!("{header}\n").into_bytes()
    }

    fn chunk(&mut self, first_sample: u64, columns: &[&[f32]]) -> Vec<u8> {
        let mut out = Vec::with_capacity(columns.iter().map(|c| c.len() * 12).sum::<usize>() + 64);
        let start_s = first_sample as f64 / self.selection.sample_rate_hz;
        out.extend_from_slice(
            format!(r#"{{"type":"chunk","index":{},"start_s":{},"samples":{{"#, self.index, start_s).as_bytes(),
        );
        for (k, (name, column)) in self.selection.names.iter().zip(columns).enumerate() {
            if k > 0 {
                out.push(b',');
            }
            out.extend_from_slice(json_string(name).as_bytes());
            out.push(b':');
            // Serializing a slice of finite f32 into a Vec cannot fail.
            let _ = serde_json::to_writer(&mut out, column);
        }
        out.extend_from_slice(b"}}\n");
        self.index += 1;
        out
    }

    fn end(&mut self, samples: u64, how: &StreamEnd) -> String {
        let line = match how {
            StreamEnd::Complete { status } => serde_json::json!({"type": "end", "samples": samples, "status": status}),
            StreamEnd::Cancelled => serde_json::json!({"type": "end", "samples": samples, "status": "cancelled"}),
            StreamEnd::Failed(problem) => {
                let mut v = serde_json::to_value(problem.as_ref()).unwrap_or_default();
                if let Some(map) = v.as_object_mut() {
                    map.insert("type".into(), "error".into());
                    map.insert("problem_type".into(), problem.type_uri.clone().into());
                    map.insert("samples".into(), samples.into());
                }
                v
            }
        };
        format!("{line}\n")
    }
}

/// CSV: `t_s,<channels...>`, one row per sample; an abnormal end is a final `# ...` comment line.
pub struct CsvEncoder {
    selection: Selection,
}

impl CsvEncoder {
    /// An encoder for `selection`.
    pub fn new(selection: Selection) -> Self {
        Self { selection }
    }
}

impl Encoder for CsvEncoder {
    fn header(&mut self) -> Vec<u8> {
        format!("t_s,{}\n", self.selection.names.join(",")).into_bytes()
    }

    fn chunk(&mut self, first_sample: u64, columns: &[&[f32]]) -> Vec<u8> {
        let rows = columns.first().map_or(0, |c| c.len());
        let mut out = String::with_capacity(rows * (14 + 14 * columns.len()));
        for r in 0..rows {
            let t = (first_sample + r as u64) as f64 / self.selection.sample_rate_hz;
            let _ = write!(out, "{t}");
            for column in columns {
                let _ = write!(out, ",{}", column[r]);
            }
            out.push('\n');
        }
        out.into_bytes()
    }

    fn end(&mut self, samples: u64, how: &StreamEnd) -> String {
        match how {
            StreamEnd::Complete { .. } => String::new(),
            StreamEnd::Cancelled => format!("# cancelled after {samples} samples\n"),
            StreamEnd::Failed(problem) => {
                format!(
                    "# error after {samples} samples: {}\n",
                    serde_json::to_string(problem.as_ref()).unwrap_or_default()
                )
            }
        }
    }
}

/// 32-bit IEEE-float WAV with a header written up front (the sample count is known: finished jobs only).
pub struct WavEncoder {
    channels: u16,
    frames: u64,
    sample_rate: u32,
}

impl WavEncoder {
    /// An encoder of `frames` frames of `channels` channels at `sample_rate` Hz; `None` if it cannot fit in a WAV.
    pub fn new(channels: usize, frames: u64, sample_rate: u32) -> Option<Self> {
        let data = frames.checked_mul(channels as u64)?.checked_mul(4)?;
        (data + 58 <= u64::from(u32::MAX)).then_some(Self {
            channels: u16::try_from(channels).ok()?,
            frames,
            sample_rate,
        })
    }

    /// The 58-byte header: RIFF, `fmt ` (format 3, with cbSize), `fact`, `data`.
    pub fn header_bytes(&self) -> Vec<u8> {
        let block = u32::from(self.channels) * 4;
        let data = (self.frames * u64::from(block)) as u32;
        let mut h = Vec::with_capacity(58);
        h.extend_from_slice(b"RIFF");
        h.extend_from_slice(&(50 + data).to_le_bytes());
        h.extend_from_slice(b"WAVEfmt ");
        h.extend_from_slice(&18u32.to_le_bytes());
        h.extend_from_slice(&3u16.to_le_bytes()); // WAVE_FORMAT_IEEE_FLOAT
        h.extend_from_slice(&self.channels.to_le_bytes());
        h.extend_from_slice(&self.sample_rate.to_le_bytes());
        h.extend_from_slice(&(self.sample_rate * block).to_le_bytes());
        h.extend_from_slice(&(block as u16).to_le_bytes());
        h.extend_from_slice(&32u16.to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes());
        h.extend_from_slice(b"fact");
        h.extend_from_slice(&4u32.to_le_bytes());
        h.extend_from_slice(&(self.frames as u32).to_le_bytes());
        h.extend_from_slice(b"data");
        h.extend_from_slice(&data.to_le_bytes());
        h
    }
}

impl Encoder for WavEncoder {
    fn header(&mut self) -> Vec<u8> {
        self.header_bytes()
    }

    fn chunk(&mut self, _first_sample: u64, columns: &[&[f32]]) -> Vec<u8> {
        let rows = columns.first().map_or(0, |c| c.len());
        let mut out = Vec::with_capacity(rows * columns.len() * 4);
        for r in 0..rows {
            for column in columns {
                out.extend_from_slice(&column[r].to_le_bytes());
            }
        }
        out
    }

    fn end(&mut self, _samples: u64, _how: &StreamEnd) -> String {
        String::new()
    }
}

type Sender = mpsc::Sender<Result<Bytes, std::io::Error>>;

/// A streaming body fed by a task: the task stops when the client goes away.
pub fn channel_body() -> (Sender, Body) {
    let (tx, rx) = mpsc::channel(IN_FLIGHT);
    (tx, Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx)))
}

async fn send(tx: &Sender, bytes: impl Into<Bytes>) -> bool {
    let bytes = bytes.into();
    bytes.is_empty() || tx.send(Ok(bytes)).await.is_ok()
}

fn gone_problem(id: JobId, e: &StoreError) -> Problem {
    ApiError::from(e.clone()).problem_for(id)
}

impl ApiError {
    fn problem_for(&self, id: JobId) -> Problem {
        Problem { instance: Some(format!("/v1/simulations/{id}")), ..self.problem() }
    }
}

/// Follows a job's signal from its first chunk, through every chunk as it is produced, to its end.
///
/// Chunks are read from the job's current attempt. A job rescued mid-stream runs again from its start
/// and produces the same chunks (same request, seed and chunk size), so the stream waits for the new
/// attempt to reach the next chunk it has not sent and goes on from there: nothing is repeated or lost.
pub async fn follow(
    store: Arc<dyn Store>,
    id: JobId,
    selection: Selection,
    mut encoder: Box<dyn Encoder>,
    tx: Sender,
    mut closing: tokio::sync::watch::Receiver<bool>,
) {
    if !send(&tx, encoder.header()).await {
        return;
    }
    let mut changes = store.hub().watch(id);
    let mut index = 0u64;
    let mut sent = 0u64;
    loop {
        changes.mark_seen();
        let how = match store.read_chunk(id, index).await {
            Ok(ChunkRead::Chunk(chunk)) => {
                index += 1;
                if chunk.start_sample >= selection.end && selection.end < selection.total {
                    StreamEnd::Complete { status: status_word(&*store, id).await }
                } else {
                    if let Some((first, columns)) = selection.cut(&chunk) {
                        sent += columns.first().map_or(0, |c| c.len() as u64);
                        let bytes = encoder.chunk(first, &columns);
                        drop(columns);
                        drop(chunk);
                        if !send(&tx, bytes).await {
                            return;
                        }
                    }
                    // A window that ends before the signal does is complete now; otherwise the job's end says how it ended.
                    if sent >= selection.end - selection.first && selection.end < selection.total {
                        StreamEnd::Complete { status: status_word(&*store, id).await }
                    } else {
                        continue;
                    }
                }
            }
            Ok(ChunkRead::Pending) => {
                // A notification, or the poll interval: either way read again (a deleted job then says so).
                // Once this instance has drained, the job finishes elsewhere: say so rather than wait.
                if !*closing.borrow_and_update() {
                    tokio::select! {
                        () = changes.changed() => continue,
                        _ = closing.changed() => {}
                    }
                }
                StreamEnd::Failed(Box::new(ApiError::StreamInterrupted { retry_after_s: 1 }.problem_for(id)))
            }
            Ok(ChunkRead::Ended(end)) => match end {
                SeriesEnd::Complete { .. } => StreamEnd::Complete { status: "succeeded" },
                SeriesEnd::Cancelled { .. } => StreamEnd::Cancelled,
                SeriesEnd::Failed { failure, .. } => StreamEnd::Failed(Box::new(Problem {
                    instance: Some(format!("/v1/simulations/{id}")),
                    ..Problem::from_failure(&failure)
                })),
            },
            Err(e) => StreamEnd::Failed(Box::new(gone_problem(id, &e))),
        };
        let _ = send(&tx, encoder.end(sent, &how)).await;
        return;
    }
}

async fn status_word(store: &dyn Store, id: JobId) -> &'static str {
    store.get(id).await.map_or("gone", |r| r.status.as_str())
}

/// The whole selection of a finished job as one JSON document, written column by column.
pub async fn write_json_document(
    store: Arc<dyn Store>,
    id: JobId,
    selection: Selection,
    status: &'static str,
    tx: Sender,
) {
    let s = &selection;
    let units: serde_json::Map<String, serde_json::Value> =
        s.names.iter().zip(&s.units).map(|(n, u)| (n.clone(), serde_json::Value::from(u.clone()))).collect();
    let head = format!(
        r#"{{"sample_rate_hz":{},"start_s":{},"channels":{},"units":{},"status":{},"samples":{{"#,
        s.sample_rate_hz,
        s.first as f64 / s.sample_rate_hz,
        serde_json::to_string(&s.names).unwrap_or_default(),
        serde_json::Value::Object(units),
        json_string(status),
    );
    if !send(&tx, head).await {
        return;
    }
    let mut count = 0u64;
    for (k, (&channel, name)) in s.channels.iter().zip(&s.names).enumerate() {
        let one = Selection { channels: vec![channel], ..s.clone() };
        if !send(&tx, format!("{}{}:[", if k > 0 { "," } else { "" }, json_string(name))).await {
            return;
        }
        let mut index = 0u64;
        let mut first_value = true;
        count = 0;
        while let Ok(ChunkRead::Chunk(chunk)) = store.read_chunk(id, index).await {
            index += 1;
            let Some((_, columns)) = one.cut(&chunk) else { continue };
            let mut out = Vec::with_capacity(columns[0].len() * 12);
            for v in columns[0] {
                if !first_value {
                    out.push(b',');
                }
                first_value = false;
                let _ = serde_json::to_writer(&mut out, v);
            }
            count += columns[0].len() as u64;
            drop(columns);
            if !send(&tx, out).await {
                return;
            }
        }
        if !send(&tx, "]").await {
            return;
        }
    }
    let _ = send(&tx, format!(r#"}},"sample_count":{count}}}"#)).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn selection(names: &[&str], first: u64, end: u64) -> Selection {
        Selection {
            channels: (0..names.len()).collect(),
            names: names.iter().map(|s| s.to_string()).collect(),
            units: names.iter().map(|_| "m/s^2".to_string()).collect(),
            first,
            end,
            sample_rate_hz: 4.0,
            total: end,
        }
    }

    #[test]
    fn ndjson_lines_parse_and_carry_the_values() {
        let mut e = NdjsonEncoder::new(selection(&["accel_x", "accel_y"], 0, 3));
        let header: serde_json::Value = serde_json::from_slice(&e.header()).unwrap();
        assert_eq!(header["type"], "header");
        assert_eq!(header["units"]["accel_y"], "m/s^2");
        let line = String::from_utf8(e.chunk(2, &[&[0.1, -2.5e-7], &[3.0, 4.0]])).unwrap();
        let chunk: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
        assert_eq!(chunk["start_s"], 0.5);
        assert_eq!(chunk["samples"]["accel_x"][1].as_f64().unwrap() as f32, -2.5e-7f32);
        let end: serde_json::Value = serde_json::from_str(e.end(2, &StreamEnd::Cancelled).trim()).unwrap();
        assert_eq!((end["type"].as_str(), end["samples"].as_u64()), (Some("end"), Some(2)));
    }

    #[test]
    fn csv_rows_have_time_and_every_channel() {
        let mut e = CsvEncoder::new(selection(&["accel_x", "accel_y"], 0, 3));
        assert_eq!(e.header(), b"t_s,accel_x,accel_y\n");
        let rows = String::from_utf8(e.chunk(1, &[&[0.5, 1.5], &[-1.0, 2.0]])).unwrap();
        assert_eq!(rows, "0.25,0.5,-1\n0.5,1.5,2\n");
    }

    #[test]
    fn wav_header_and_frames_read_back_with_hound() {
        let mut e = WavEncoder::new(2, 3, 25600).unwrap();
        let mut bytes = e.header_bytes();
        bytes.extend(e.chunk(0, &[&[1.0, 2.0, 3.0], &[-1.0, -2.0, -3.0]]));
        let mut reader = hound::WavReader::new(std::io::Cursor::new(bytes)).unwrap();
        let spec = reader.spec();
        assert_eq!((spec.channels, spec.sample_rate, spec.bits_per_sample), (2, 25600, 32));
        assert_eq!(spec.sample_format, hound::SampleFormat::Float);
        let samples: Vec<f32> = reader.samples::<f32>().map(|s| s.unwrap()).collect();
        assert_eq!(samples, vec![1.0, -1.0, 2.0, -2.0, 3.0, -3.0]);
    }

    #[test]
    fn cut_keeps_only_the_selected_window() {
        let s = Selection { channels: vec![1], ..selection(&["a", "b"], 3, 6) };
        let chunk =
            StoredChunk { index: 0, start_sample: 2, samples: vec![vec![0.0; 5], vec![2.0, 3.0, 4.0, 5.0, 6.0]] };
        let (first, cols) = s.cut(&chunk).unwrap();
        assert_eq!(first, 3);
        assert_eq!(cols, vec![&[3.0f32, 4.0, 5.0][..]]);
        let before = StoredChunk { index: 0, start_sample: 0, samples: vec![vec![0.0; 3], vec![0.0; 3]] };
        assert!(s.cut(&before).is_none());
    }
}
