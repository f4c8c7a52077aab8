//! The dataset's manifest: one row per record with its id, its axis values (columns named by their
//! pointers), its labels (fault location and size, shaft speed, load), its ground-truth fault
//! frequencies, its seed, its status and its indicators. One table, written as CSV or as JSON rows
//! with the same column names.

use super::plan::{CampaignDocument, RecordEntry};
use crate::sim::Channel;
use crate::store::JobRecord;
use serde::Serialize;
use serde_json::{Map, Value};

/// A column of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Column {
    /// The column's name (an axis's pointer, or a name whose suffix is its unit).
    pub name: String,
    /// What it holds.
    pub description: String,
}

/// The manifest: its columns and one row per record, in record order.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The columns.
    pub columns: Vec<Column>,
    /// Rows of values, one per column.
    pub rows: Vec<Vec<Value>>,
    /// Where the channels' indicator columns begin (they run to the end).
    pub indicator_start: usize,
}

/// The unit of a channel as a name suffix: `m/s^2` -> `m_s2`, `m/s` -> `m_s`, `mm` -> `mm`.
pub fn unit_suffix(unit: &str) -> String {
    unit.replace("^", "").replace('/', "_").to_lowercase()
}

/// The indicators each channel contributes, as (summary field, column stem, description, has unit).
const INDICATORS: [(&str, &str, &str, bool); 4] = [
    ("rms", "rms", "RMS about the mean", true),
    ("peak", "peak", "largest absolute deviation from the mean", true),
    ("kurtosis", "kurtosis", "fourth standardised moment (3 for Gaussian noise)", false),
    ("crest_factor", "crest_factor", "peak over RMS", false),
];

/// The envelope lines of acceleration channels, as (summary field, column stem, what).
const ENVELOPE_LINES: [(&str, &str, &str); 3] = [
    ("bpfo_m2_s4", "bpfo_m2_s4", "1 x BPFO"),
    ("bpfi_m2_s4", "bpfi_m2_s4", "1 x BPFI"),
    ("two_bsf_m2_s4", "2bsf_m2_s4", "2 x BSF"),
];

fn column(name: impl Into<String>, description: impl Into<String>) -> Column {
    Column { name: name.into(), description: description.into() }
}

/// The defect length a record's request holds (mm): its constant size, the linear law's final size,
/// 0 for a healthy bearing, null for the staged law (its size varies along the record).
fn fault_size_mm(request: &Value) -> Value {
    if request.pointer("/fault/location").and_then(Value::as_str) == Some("none") || request.get("fault").is_none() {
        return Value::from(0.0);
    }
    match request.pointer("/fault/size/law").and_then(Value::as_str) {
        Some("constant") => request.pointer("/fault/size/size_mm").cloned().unwrap_or(Value::Null),
        Some("linear") => request.pointer("/fault/size/to_mm").cloned().unwrap_or(Value::Null),
        _ => Value::Null,
    }
}

/// The manifest of a campaign from its document and its records (in index order).
pub fn manifest(document: &CampaignDocument, records: &[JobRecord]) -> Manifest {
    let life = document.failure_mm.is_some();
    let mut columns = vec![
        column("index", "the record's place in the campaign (0-based)"),
        column("id", "the record's simulation id (GET /v1/simulations/{id})"),
        column("status", "queued, running, succeeded, failed or cancelled"),
        column("seed", "the record's seed"),
    ];
    for axis in &document.axes {
        columns.push(column(axis.clone(), format!("the value put at {axis} in the record's request")));
    }
    columns.extend([
        column("fault_location", "none, outer, inner or ball"),
        column("fault_size_mm", "defect length (0 healthy; null for the staged law, whose size varies)"),
        column("shaft_speed_rpm", "shaft speed (at the first output sample when it varies)"),
        column("radial_load_n", "radial load"),
        column("ftf_hz", "fundamental train (cage) frequency"),
        column("bsf_hz", "ball spin frequency"),
        column("bpfo_hz", "ball pass frequency, outer race"),
        column("bpfi_hz", "ball pass frequency, inner race"),
    ]);
    if life {
        columns.push(column("time_h", "the snapshot's time on the life axis"));
        columns.push(column("rul_h", "remaining useful life: hours until the failure size (null if censored)"));
    }
    let indicator_start = columns.len();
    // Indicator columns for every channel any record has, in the order they first appear.
    let mut channels: Vec<(String, String)> = Vec::new();
    for record in records {
        for (name, unit) in record.plan.channels.iter().zip(&record.plan.units) {
            if !channels.iter().any(|(n, _)| n == name) {
                channels.push((name.clone(), unit.clone()));
            }
        }
    }
    let accelerations: Vec<bool> =
        channels.iter().map(|(name, _)| Channel::from_name(name).is_some_and(Channel::is_acceleration)).collect();
    for ((name, unit), &acceleration) in channels.iter().zip(&accelerations) {
        for (_, stem, description, has_unit) in INDICATORS {
            let name = if has_unit { format!("{name}.{stem}_{}", unit_suffix(unit)) } else { format!("{name}.{stem}") };
            columns.push(column(name, format!("{description} of the record's signal (once succeeded)")));
        }
        if acceleration {
            for (_, stem, what) in ENVELOPE_LINES {
                columns.push(column(
                    format!("{name}.envelope_{stem}"),
                    format!("squared-envelope spectrum at {what} in the plan's band, (m/s^2)^2 (constant speed only)"),
                ));
            }
            columns.push(column(
                format!("{name}.verdict"),
                "the service's diagnosis of the signal (outer_race, inner_race, ball, cage or none; constant speed only)",
            ));
        }
    }
    let empty = RecordEntry { values: Vec::new(), seed: 0, time_h: None, rul_h: None };
    let rows = records
        .iter()
        .map(|record| {
            let index = record.campaign.as_ref().map_or(0, |c| c.index);
            let entry = document.records.get(index as usize).unwrap_or(&empty);
            let request = &record.request;
            let frequency = |key: &str| record.fault_frequencies.get(key).cloned().unwrap_or(Value::Null);
            let mut row = vec![
                Value::from(index),
                Value::from(record.id.to_string()),
                Value::from(record.status.as_str()),
                Value::from(entry.seed),
            ];
            row.extend((0..document.axes.len()).map(|i| entry.values.get(i).cloned().unwrap_or(Value::Null)));
            row.extend([
                request.pointer("/fault/location").cloned().unwrap_or_else(|| Value::from("none")),
                fault_size_mm(request),
                request.pointer("/operating/shaft_speed_rpm").cloned().unwrap_or(Value::Null),
                request.pointer("/operating/radial_load_n").cloned().unwrap_or(Value::Null),
                frequency("ftf_hz"),
                frequency("bsf_hz"),
                frequency("bpfo_hz"),
                frequency("bpfi_hz"),
            ]);
            if life {
                row.push(entry.time_h.map_or(Value::Null, Value::from));
                row.push(entry.rul_h.map_or(Value::Null, Value::from));
            }
            for ((name, _), &acceleration) in channels.iter().zip(&accelerations) {
                let summary = record.summary.as_ref().and_then(|s| s.get(name));
                for (field, ..) in INDICATORS {
                    row.push(summary.and_then(|s| s.get(field)).cloned().unwrap_or(Value::Null));
                }
                if acceleration {
                    let envelope = summary.and_then(|s| s.get("envelope"));
                    for (field, ..) in ENVELOPE_LINES {
                        row.push(envelope.and_then(|e| e.get(field)).cloned().unwrap_or(Value::Null));
                    }
                    row.push(summary.and_then(|s| s.pointer("/diagnosis/verdict")).cloned().unwrap_or(Value::Null));
                }
            }
            row
        })
        .collect();
    Manifest { columns, rows, indicator_start }
}

impl Manifest {
    /// The rows as JSON objects keyed by column name.
    pub fn json_rows(&self) -> Vec<Value> {
        self.rows
            .iter()
            .map(|row| {
                let map: Map<String, Value> =
                    self.columns.iter().zip(row).map(|(c, v)| (c.name.clone(), v.clone())).collect();
                Value::Object(map)
            })
            .collect()
    }

    /// RFC 4180 CSV: a header of column names, one line per record; nulls are empty cells, strings
    /// and JSON values quoted when they need it.
    pub fn csv(&self) -> String {
        let mut out = String::new();
        let line = |cells: Vec<String>, out: &mut String| {
            out.push_str(&cells.join(","));
            out.push_str("\r\n");
        };
        line(self.columns.iter().map(|c| csv_cell(&c.name)).collect(), &mut out);
        for row in &self.rows {
            let cells = row
                .iter()
                .map(|v| match v {
                    Value::Null => String::new(),
                    Value::String(s) => csv_cell(s),
                    Value::Number(n) => n.to_string(),
                    Value::Bool(b) => b.to_string(),
                    other => csv_cell(&other.to_string()),
                })
                .collect();
            line(cells, &mut out);
        }
        out
    }
}

fn csv_cell(text: &str) -> String {
    if text.contains([',', '"', '\r', '\n']) { format!("\"{}\"", text.replace('"', "\"\"")) } else { text.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_become_name_suffixes_and_cells_are_quoted_only_when_needed() {
        assert_eq!(unit_suffix("m/s^2"), "m_s2");
        assert_eq!(unit_suffix("m/s"), "m_s");
        assert_eq!(unit_suffix("mm"), "mm");
        assert_eq!(csv_cell("/fault/size/size_mm"), "/fault/size/size_mm");
        assert_eq!(csv_cell(r#"{"law":"constant","size_mm":0.3}"#), r#""{""law"":""constant"",""size_mm"":0.3}""#);
    }
}
