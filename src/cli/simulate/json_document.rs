//! `--format json`: the API's one-document series (`format=json`), written once the run has
//! succeeded. A document holds one array per channel, so every channel is spilled to an
//! anonymous temporary file while the run goes and read back in blocks: memory stays bounded by
//! the chunk and block sizes, whatever the signal's length.

use crate::series::{Selection, json_document_channel, json_document_head, json_document_tail};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};

/// Samples read back and formatted at a time.
const BLOCK_SAMPLES: usize = 8192;

/// A JSON document being collected: one spill file per channel, f32 little-endian.
pub(super) struct JsonDocument {
    selection: Selection,
    spills: Vec<BufWriter<File>>,
    samples: u64,
}

impl JsonDocument {
    /// A document of `selection`'s channels, with its spill files created.
    pub(super) fn new(selection: Selection) -> std::io::Result<Self> {
        let spills = (0..selection.names.len())
            .map(|_| tempfile::tempfile().map(|f| BufWriter::with_capacity(1 << 16, f)))
            .collect::<std::io::Result<_>>()?;
        Ok(Self { selection, spills, samples: 0 })
    }

    /// Keeps one chunk: one slice per channel, all of one length.
    pub(super) fn push(&mut self, columns: &[Vec<f32>]) -> std::io::Result<()> {
        for (spill, column) in self.spills.iter_mut().zip(columns) {
            for value in column {
                spill.write_all(&value.to_le_bytes())?;
            }
        }
        self.samples += columns.first().map_or(0, |c| c.len() as u64);
        Ok(())
    }

    /// Writes the whole document, in the bytes the API's `format=json` writes for a job in `status`.
    pub(super) fn write_to(&mut self, out: &mut dyn Write, status: &str) -> std::io::Result<()> {
        let s = &self.selection;
        out.write_all(json_document_head(s, status).as_bytes())?;
        let mut bytes = vec![0u8; BLOCK_SAMPLES * 4];
        let mut text = Vec::with_capacity(BLOCK_SAMPLES * 14);
        for (k, (spill, name)) in self.spills.iter_mut().zip(&s.names).enumerate() {
            spill.flush()?;
            let mut file = spill.get_ref().try_clone()?;
            file.seek(SeekFrom::Start(0))?;
            let mut reader = BufReader::new(file);
            out.write_all(json_document_channel(k, name).as_bytes())?;
            let mut remaining = self.samples;
            let mut first = true;
            while remaining > 0 {
                let n = remaining.min(BLOCK_SAMPLES as u64) as usize;
                reader.read_exact(&mut bytes[..n * 4])?;
                text.clear();
                for raw in bytes[..n * 4].chunks_exact(4) {
                    if !first {
                        text.push(b',');
                    }
                    first = false;
                    let value = f32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]);
                    serde_json::to_writer(&mut text, &value).map_err(std::io::Error::other)?;
                }
                out.write_all(&text)?;
                remaining -= n as u64;
            }
            out.write_all(b"]")?;
        }
        out.write_all(json_document_tail(self.samples).as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_document_parses_and_carries_every_value_in_order() {
        let selection = Selection {
            channels: vec![0, 1],
            names: vec!["accel_x".into(), "fault_size_mm".into()],
            units: vec!["m/s^2".into(), "mm".into()],
            first: 0,
            end: 20_000,
            sample_rate_hz: 25600.0,
            total: 20_000,
        };
        let mut doc = JsonDocument::new(selection).unwrap();
        // More samples than one read-back block, in uneven chunks.
        let values: Vec<f32> = (0..20_000).map(|i| (i as f32 * 0.37).sin() * 1e-3).collect();
        for part in values.chunks(3001) {
            let negated: Vec<f32> = part.iter().map(|v| -v).collect();
            doc.push(&[part.to_vec(), negated]).unwrap();
        }
        let mut out = Vec::new();
        doc.write_to(&mut out, "succeeded").unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["sample_count"], 20_000);
        assert_eq!(v["status"], "succeeded");
        assert_eq!(v["units"]["fault_size_mm"], "mm");
        let x = v["samples"]["accel_x"].as_array().unwrap();
        let size = v["samples"]["fault_size_mm"].as_array().unwrap();
        assert_eq!((x.len(), size.len()), (20_000, 20_000));
        for (i, want) in values.iter().enumerate() {
            assert_eq!(x[i].as_f64().unwrap() as f32, *want, "sample {i}");
            assert_eq!(size[i].as_f64().unwrap() as f32, -*want, "sample {i}");
        }
    }
}
