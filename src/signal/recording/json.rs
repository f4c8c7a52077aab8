//! JSON recordings: `[1.0, 2.0, ...]`, rows `[[t, x, y], ...]` (choose a `column`), or an object
//! of named arrays `{"accel_y": [...], "sample_rate_hz": 25600}` (choose by `variable` or
//! `column` name; a numeric `sample_rate_hz` member is the file's sample rate).

use super::{Column, DecodeOptions, RawSignal};
use crate::signal::error::SignalError;
use crate::validation::quote;
use serde_json::Value;

fn json_error(e: serde_json::Error) -> SignalError {
    SignalError::Json { message: e.to_string() }
}

fn too_many(samples: usize, options: &DecodeOptions) -> Result<(), SignalError> {
    if samples > options.max_samples {
        return Err(SignalError::TooManySamples {
            format: "JSON",
            samples: samples as u64,
            limit: options.max_samples,
        });
    }
    Ok(())
}

/// A JSON value as an error names it: strings quoted and cut, containers by kind only (their
/// text could be as long as the body).
fn describe(value: &Value) -> String {
    match value {
        Value::String(s) => format!("the string {}", quote(s)),
        Value::Array(a) => format!("an array of {} items", a.len()),
        Value::Object(o) => format!("an object of {} members", o.len()),
        other => other.to_string(),
    }
}

/// Decodes the chosen series.
pub(crate) fn decode(bytes: &[u8], options: &DecodeOptions) -> Result<RawSignal, SignalError> {
    let start = bytes.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(bytes.len());
    let body = bytes[start..].strip_prefix(b"\xEF\xBB\xBF".as_slice()).unwrap_or(&bytes[start..]);
    match body.first() {
        Some(b'[') => decode_array(body, options),
        Some(b'{') => decode_object(body, options),
        Some(_) => Err(SignalError::Json {
            message: "expected an array of numbers, an array of rows or an object of arrays".into(),
        }),
        None => Err(SignalError::EmptyInput { format: "JSON" }),
    }
}

fn decode_array(body: &[u8], options: &DecodeOptions) -> Result<RawSignal, SignalError> {
    match serde_json::from_slice::<Vec<f64>>(body) {
        Ok(values) => {
            too_many(values.len(), options)?;
            if let Some(c) = &options.column
                && *c != Column::Index(0)
            {
                return Err(SignalError::ColumnMissing {
                    format: "JSON",
                    requested: c.to_string(),
                    available: vec!["0".into()],
                });
            }
            Ok(RawSignal { values, file_sample_rate_hz: None, source: "array".into() })
        }
        Err(flat_error) => {
            // Not a flat array of numbers: perhaps rows.
            let rows: Vec<Vec<f64>> = match serde_json::from_slice(body) {
                Ok(rows) => rows,
                Err(_) => return Err(json_error(flat_error)),
            };
            too_many(rows.len(), options)?;
            let columns = rows.first().map_or(0, Vec::len);
            let available: Vec<String> = (0..columns).map(|i| i.to_string()).collect();
            let index = match &options.column {
                Some(Column::Index(i)) if *i < columns => *i,
                Some(c) => {
                    return Err(SignalError::ColumnMissing { format: "JSON", requested: c.to_string(), available });
                }
                None if columns == 1 => 0,
                None => return Err(SignalError::ColumnRequired { format: "JSON", available }),
            };
            let mut values = Vec::with_capacity(rows.len());
            for (r, row) in rows.iter().enumerate() {
                if row.len() != columns {
                    return Err(SignalError::Json {
                        message: format!("row {r} has {} values where row 0 has {columns}", row.len()),
                    });
                }
                values.push(row[index]);
            }
            Ok(RawSignal { values, file_sample_rate_hz: None, source: format!("column {index}") })
        }
    }
}

fn decode_object(body: &[u8], options: &DecodeOptions) -> Result<RawSignal, SignalError> {
    let object: serde_json::Map<String, Value> = serde_json::from_slice(body).map_err(json_error)?;
    let file_sample_rate_hz = match object.get("sample_rate_hz") {
        Some(Value::Number(n)) => n.as_f64(),
        Some(other) => {
            return Err(SignalError::Json {
                message: format!("sample_rate_hz must be a number, got {}", describe(other)),
            });
        }
        None => None,
    };
    let series: Vec<&String> = object.iter().filter(|(_, v)| v.is_array()).map(|(k, _)| k).collect();
    if series.is_empty() {
        return Err(SignalError::Json { message: "the object has no array of samples".into() });
    }
    let available: Vec<String> = series.iter().map(|k| k.to_string()).collect();
    let wanted = match (&options.variable, &options.column) {
        (Some(name), _) | (None, Some(Column::Name(name))) => Some(name.clone()),
        (None, Some(Column::Index(i))) => match series.get(*i) {
            Some(k) => Some(k.to_string()),
            None => {
                return Err(SignalError::ColumnMissing { format: "JSON", requested: i.to_string(), available });
            }
        },
        (None, None) => None,
    };
    let key = match wanted {
        Some(name) if series.iter().any(|k| **k == name) => name,
        Some(name) => {
            return Err(SignalError::ColumnMissing { format: "JSON", requested: quote(&name), available });
        }
        None if series.len() == 1 => series[0].clone(),
        None => return Err(SignalError::ColumnRequired { format: "JSON", available }),
    };
    let Some(Value::Array(items)) = object.get(&key) else {
        return Err(SignalError::Json { message: format!("{} is not an array", quote(&key)) });
    };
    too_many(items.len(), options)?;
    let mut values = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        match item.as_f64() {
            Some(v) => values.push(v),
            None => {
                return Err(SignalError::Json {
                    message: format!("{}[{i}] is {}, not a number", quote(&key), describe(item)),
                });
            }
        }
    }
    Ok(RawSignal { values, file_sample_rate_hz, source: format!("member {}", quote(&key)) })
}

#[cfg(test)]
mod tests {
    use super::super::{Format, Unit, decode as decode_recording};
    use super::*;

    fn read(text: &str, o: &DecodeOptions) -> Result<super::super::Recording, SignalError> {
        decode_recording(text.as_bytes(), Format::Json, o)
    }

    fn opts() -> DecodeOptions {
        DecodeOptions::new(Unit::MetrePerSecondSquared).with_sample_rate(100.0)
    }

    #[test]
    fn flat_arrays_rows_and_objects() {
        assert_eq!(read(" [1, 2.5, -3] ", &opts()).unwrap().samples_m_s2, vec![1.0, 2.5, -3.0]);
        let rows = "[[0, 1, 10], [0.01, 2, 20]]";
        assert!(matches!(read(rows, &opts()), Err(SignalError::ColumnRequired { .. })));
        assert_eq!(read(rows, &opts().with_column(Column::Index(2))).unwrap().samples_m_s2, vec![10.0, 20.0]);
        let obj = r#"{"sample_rate_hz": 100, "accel_x": [1, 2], "accel_y": [3, 4], "note": "rig 2"}"#;
        let r = read(obj, &opts().with_variable("accel_y")).unwrap();
        assert_eq!(r.samples_m_s2, vec![3.0, 4.0]);
        assert_eq!(r.file_sample_rate_hz, Some(100.0));
        // The file's rate is used without a declared one, and a different declared one is refused
        let r = read(obj, &DecodeOptions::new(Unit::G).with_column(Column::Name("accel_x".into()))).unwrap();
        assert_eq!(r.sample_rate_hz, 100.0);
        let e = read(obj, &DecodeOptions::new(Unit::G).with_sample_rate(200.0).with_variable("accel_x")).unwrap_err();
        assert_eq!(e, SignalError::SampleRateContradicts { declared_hz: 200.0, file_hz: 100.0 });
        let e = read(obj, &opts()).unwrap_err();
        assert!(e.to_string().contains("accel_x, accel_y"), "{e}");
    }

    #[test]
    fn bad_documents_are_named() {
        for bad in ["[1, null, 2]", "[1, 2", "[\"a\"]", "{\"x\": [1, \"b\"]}", "nope", "[[1, 2], [3]]", "{\"x\": 1}"] {
            let e = read(bad, &opts()).unwrap_err();
            assert!(
                matches!(
                    e,
                    SignalError::Json { .. } | SignalError::ColumnRequired { .. } | SignalError::ColumnMissing { .. }
                ),
                "{bad}: {e}"
            );
        }
        assert!(matches!(read("[]", &opts()), Err(SignalError::EmptyInput { .. })));
        let e = read("[1, 2, 1e999]", &opts()).unwrap_err();
        assert!(matches!(e, SignalError::Json { .. }), "{e}");
    }
}
