//! The encoders: chunks of a selection in, the bytes of one format out.

use super::lines::{EndLine, HeaderLine, ProgressLine};
use super::selection::Selection;
use crate::problem::Problem;
use serde::Serialize;
use std::fmt::Write as _;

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
    /// A keep-alive while a live stream waits for its next chunk, after `samples` samples per
    /// channel, for a job in `status` at `progress`; `None` for a format that has no such line.
    fn keep_alive(&mut self, _samples: u64, _status: &str, _progress: f64) -> Option<Vec<u8>> {
        None
    }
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
        let header = HeaderLine {
            sample_rate_hz: s.sample_rate_hz,
            start_s: s.first as f64 / s.sample_rate_hz,
            channels: s.names.clone(),
            units: s.names.iter().cloned().zip(s.units.iter().cloned()).collect(),
            samples_expected: s.end - s.first,
        };
        tagged_line("header", &header).into_bytes()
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
        let end = |status: &str| EndLine { samples, status: status.to_owned() };
        match how {
            StreamEnd::Complete { status } => tagged_line("end", &end(status)),
            StreamEnd::Cancelled => tagged_line("end", &end("cancelled")),
            StreamEnd::Failed(problem) => {
                let mut v = serde_json::to_value(problem.as_ref()).unwrap_or_default();
                if let Some(map) = v.as_object_mut() {
                    map.insert("type".into(), "error".into());
                    map.insert("problem_type".into(), problem.type_uri.clone().into());
                    map.insert("samples".into(), samples.into());
                }
                format!("{v}\n")
            }
        }
    }

    fn keep_alive(&mut self, samples: u64, status: &str, progress: f64) -> Option<Vec<u8>> {
        let line = ProgressLine { status: status.to_owned(), progress, samples };
        Some(tagged_line("progress", &line).into_bytes())
    }
}

/// `{"type":"<kind>", ...fields of value}` and a newline.
fn tagged_line(kind: &str, value: &impl Serialize) -> String {
    let mut line = match serde_json::to_value(value) {
        Ok(serde_json::Value::Object(fields)) => fields,
        _ => serde_json::Map::new(),
    };
    line.insert("type".into(), kind.into());
    format!("{}\n", serde_json::Value::Object(line))
}

/// The opening of the `format=json` document of `selection` for a job in `status`, up to the
/// first channel's array: `{"sample_rate_hz":..,"start_s":..,"channels":[..],"units":{..},
/// "status":"..","samples":{` (see `SeriesDocument`). The writer goes on with
/// [`json_document_channel`], the channel's values comma-separated, `]`, for each channel, and
/// closes with [`json_document_tail`].
pub fn json_document_head(selection: &Selection, status: &str) -> String {
    let s = selection;
    let units: std::collections::BTreeMap<&str, &str> =
        s.names.iter().map(String::as_str).zip(s.units.iter().map(String::as_str)).collect();
    format!(
        r#"{{"sample_rate_hz":{},"start_s":{},"channels":{},"units":{},"status":{},"samples":{{"#,
        s.sample_rate_hz,
        s.first as f64 / s.sample_rate_hz,
        serde_json::to_string(&s.names).unwrap_or_default(),
        serde_json::to_string(&units).unwrap_or_default(),
        json_string(status),
    )
}

/// The opening of channel `k`'s array in the `format=json` document: `"<name>":[`, after a comma
/// from the second channel on.
pub fn json_document_channel(k: usize, name: &str) -> String {
    format!("{}{}:[", if k > 0 { "," } else { "" }, json_string(name))
}

/// The end of the `format=json` document, after the last channel's `]`.
pub fn json_document_tail(samples: u64) -> String {
    format!(r#"}},"sample_count":{samples}}}"#)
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

    /// A line read as `T`, and its `type`; the line's other fields must be exactly `T`'s.
    fn typed<T: serde::de::DeserializeOwned + Serialize>(line: &[u8]) -> (String, T) {
        let mut fields: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(line).unwrap();
        let kind = fields.remove("type").and_then(|t| t.as_str().map(str::to_owned)).unwrap_or_default();
        let value: T = serde_json::from_value(serde_json::Value::Object(fields.clone())).unwrap();
        let serde_json::Value::Object(own) = serde_json::to_value(&value).unwrap() else { panic!("not an object") };
        assert_eq!(fields.keys().collect::<Vec<_>>(), own.keys().collect::<Vec<_>>(), "the {kind} line's fields");
        (kind, value)
    }

    #[test]
    fn every_ndjson_line_is_its_documented_type_and_nothing_more() {
        let mut e = NdjsonEncoder::new(selection(&["accel_x", "disp_y"], 4, 12));
        let (kind, header): (_, HeaderLine) = typed(&e.header());
        assert_eq!(kind, "header");
        assert_eq!(header.channels, ["accel_x", "disp_y"]);
        assert_eq!((header.start_s, header.samples_expected, header.units.len()), (1.0, 8, 2));
        let (kind, chunk): (_, super::super::ChunkLine) = typed(&e.chunk(4, &[&[1.5, -2.0], &[0.25, 1e-9]]));
        assert_eq!((kind.as_str(), chunk.index, chunk.start_s), ("chunk", 0, 1.0));
        assert_eq!(chunk.samples["disp_y"], [0.25, 1e-9]);
        let (_, next): (_, super::super::ChunkLine) = typed(&e.chunk(6, &[&[0.0], &[0.0]]));
        assert_eq!((next.index, next.start_s), (1, 1.5));
        let (kind, end): (_, EndLine) = typed(e.end(3, &StreamEnd::Complete { status: "succeeded" }).as_bytes());
        assert_eq!((kind.as_str(), end), ("end", EndLine { samples: 3, status: "succeeded".into() }));
        let (kind, progress): (_, ProgressLine) = typed(&e.keep_alive(3, "running", 0.25).unwrap());
        assert_eq!(
            (kind.as_str(), progress),
            ("progress", ProgressLine { status: "running".into(), progress: 0.25, samples: 3 })
        );
        // A failure: the problem document, its type URI under `problem_type`.
        let problem = Problem::new("solver-failure", "The solver failed", 500, "diverged");
        let line: serde_json::Value =
            serde_json::from_str(&e.end(3, &StreamEnd::Failed(Box::new(problem.clone())))).unwrap();
        assert_eq!(line["type"], "error");
        assert_eq!(line["problem_type"], problem.type_uri.as_str());
        assert_eq!((line["samples"].as_u64(), line["status"].as_u64()), (Some(3), Some(500)));
    }

    #[test]
    fn only_ndjson_has_a_keep_alive_line() {
        let s = selection(&["accel_y"], 0, 2);
        assert!(
            CsvEncoder::new(s.clone()).keep_alive(1, "running", 0.5).is_none(),
            "CSV readers would take it for a row"
        );
        let line = NdjsonEncoder::new(s).keep_alive(1, "queued", 0.0).unwrap();
        assert_eq!(line.last(), Some(&b'\n'), "one whole line");
        assert_eq!(line.iter().filter(|&&b| b == b'\n').count(), 1);
    }

    #[test]
    fn the_json_document_head_opens_the_documented_document() {
        let s = selection(&["accel_x", "disp_y"], 0, 2);
        let body = format!(
            r#"{}"accel_x":[1,2],"disp_y":[0.5,-0.5]}},"sample_count":2}}"#,
            json_document_head(&s, "succeeded")
        );
        let doc: super::super::SeriesDocument = serde_json::from_str(&body).unwrap();
        assert_eq!(
            (doc.sample_rate_hz, doc.start_s, doc.status.as_str(), doc.sample_count),
            (4.0, 0.0, "succeeded", 2)
        );
        assert_eq!(doc.units["disp_y"], "m/s^2");
        assert_eq!(doc.samples["disp_y"], [0.5, -0.5]);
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
}
