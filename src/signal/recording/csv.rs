//! CSV and other delimited text: one or more columns, an optional header line, `#` comments.
//!
//! The delimiter is `;`, tab or `,` (in that order of preference) when the first line holds
//! one, else runs of spaces. A
//! first line with a field that is not a number is the header. With `;` or tab delimiters a
//! decimal comma is accepted. Every data row must have as many fields as the first.

use super::{Column, DecodeOptions, RawSignal};
use crate::signal::error::SignalError;
use crate::validation::{cut, quote};

#[derive(Clone, Copy, PartialEq)]
enum Delimiter {
    Char(char),
    Whitespace,
}

fn split(line: &str, d: Delimiter) -> Vec<&str> {
    match d {
        Delimiter::Char(c) => line.split(c).map(|f| f.trim().trim_matches('"').trim()).collect(),
        Delimiter::Whitespace => line.split_whitespace().map(|f| f.trim_matches('"')).collect(),
    }
}

fn parse_number(field: &str, d: Delimiter) -> Option<f64> {
    let value = match field.parse::<f64>() {
        Ok(v) => v,
        Err(_) if matches!(d, Delimiter::Char(';') | Delimiter::Char('\t')) && field.contains(',') => {
            field.replace(',', ".").parse::<f64>().ok()?
        }
        Err(_) => return None,
    };
    Some(value)
}

/// Decodes the chosen column.
pub(crate) fn decode(bytes: &[u8], options: &DecodeOptions) -> Result<RawSignal, SignalError> {
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
            return Err(SignalError::Csv { line, message: "not UTF-8 text (is this a binary file?)".into() });
        }
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r').trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((first_line_no, first_line)) = lines.next() else {
        return Err(SignalError::EmptyInput { format: "CSV" });
    };
    // A semicolon or tab file may use decimal commas, so those delimiters win over commas.
    let delimiter =
        [';', '\t', ','].into_iter().find(|c| first_line.contains(*c)).map_or(Delimiter::Whitespace, Delimiter::Char);
    let first_fields = split(first_line, delimiter);
    let header: Option<Vec<String>> = if first_fields.iter().any(|f| parse_number(f, delimiter).is_none()) {
        Some(first_fields.iter().map(|f| f.to_string()).collect())
    } else {
        None
    };
    let columns = first_fields.len();
    let names: Vec<String> = match &header {
        Some(h) => h.iter().enumerate().map(|(i, n)| format!("{i} ({n})")).collect(),
        None => (0..columns).map(|i| i.to_string()).collect(),
    };
    let index = match &options.column {
        Some(Column::Index(i)) if *i < columns => *i,
        Some(Column::Name(name)) => match header.as_ref().and_then(|h| h.iter().position(|n| n == name)) {
            Some(i) => i,
            None => {
                return Err(SignalError::ColumnMissing { format: "CSV", requested: quote(name), available: names });
            }
        },
        Some(c) => {
            return Err(SignalError::ColumnMissing { format: "CSV", requested: c.to_string(), available: names });
        }
        None if columns == 1 => 0,
        None => return Err(SignalError::ColumnRequired { format: "CSV", available: names }),
    };
    let source = match &header {
        Some(h) => format!("column {index} ({})", cut(&h[index])),
        None => format!("column {index}"),
    };
    let mut values = Vec::new();
    let data = if header.is_some() { None } else { Some((first_line_no, first_line)) };
    for (line_no, line) in data.into_iter().chain(lines) {
        let fields = split(line, delimiter);
        if fields.len() != columns {
            return Err(SignalError::Csv {
                line: line_no,
                message: format!("{} fields where the first line has {columns}", fields.len()),
            });
        }
        let field = fields[index];
        let value = parse_number(field, delimiter).ok_or_else(|| SignalError::Csv {
            line: line_no,
            message: format!("column {index}: {} is not a number", quote(field)),
        })?;
        if !value.is_finite() {
            return Err(SignalError::Csv {
                line: line_no,
                message: format!("column {index}: {} is not a finite number", quote(field)),
            });
        }
        if values.len() >= options.max_samples {
            return Err(SignalError::TooManySamples {
                format: "CSV",
                samples: values.len() as u64 + 1,
                limit: options.max_samples,
            });
        }
        values.push(value);
    }
    Ok(RawSignal { values, file_sample_rate_hz: None, source })
}

#[cfg(test)]
mod tests {
    use super::super::{Format, Unit, decode as decode_recording};
    use super::*;

    fn opts() -> DecodeOptions {
        DecodeOptions::new(Unit::MetrePerSecondSquared).with_sample_rate(1000.0)
    }

    fn read(text: &str, o: &DecodeOptions) -> Result<Vec<f64>, SignalError> {
        decode_recording(text.as_bytes(), Format::Csv, o).map(|r| r.samples_m_s2)
    }

    #[test]
    fn one_column_with_or_without_header_and_comments() {
        assert_eq!(read("1\n2.5\n-3e-1\n", &opts()).unwrap(), vec![1.0, 2.5, -0.3]);
        assert_eq!(read("# sensor A\naccel\r\n1\r\n\r\n2\r\n", &opts()).unwrap(), vec![1.0, 2.0]);
        assert_eq!(read("\u{feff}4\n5", &opts()).unwrap(), vec![4.0, 5.0]);
    }

    #[test]
    fn a_column_is_chosen_by_index_or_name() {
        let text = "t_s,accel_x,accel_y\n0,1,10\n0.001,2,20\n";
        let e = read(text, &opts()).unwrap_err();
        assert!(matches!(&e, SignalError::ColumnRequired { available, .. } if available.len() == 3), "{e}");
        assert_eq!(e.parameter(), "column");
        assert!(e.to_string().contains("accel_y"), "{e}");
        assert_eq!(read(text, &opts().with_column(Column::Index(2))).unwrap(), vec![10.0, 20.0]);
        assert_eq!(read(text, &opts().with_column(Column::Name("accel_x".into()))).unwrap(), vec![1.0, 2.0]);
        let e = read(text, &opts().with_column(Column::Index(3))).unwrap_err();
        assert!(matches!(e, SignalError::ColumnMissing { .. }), "{e}");
        let e = read(text, &opts().with_column(Column::Name("vel".into()))).unwrap_err();
        assert!(e.to_string().contains("\"vel\""), "{e}");
        let d = decode_recording(text.as_bytes(), Format::Csv, &opts().with_column(Column::Index(1))).unwrap().source;
        assert_eq!(d, "column 1 (accel_x)");
    }

    #[test]
    fn other_delimiters_and_decimal_commas() {
        assert_eq!(read("1;2,5\n3;4,5\n", &opts().with_column(Column::Index(1))).unwrap(), vec![2.5, 4.5]);
        assert_eq!(read("1\t2\n3\t4\n", &opts().with_column(Column::Index(0))).unwrap(), vec![1.0, 3.0]);
        assert_eq!(read("1  2\n 3 4\n", &opts().with_column(Column::Index(1))).unwrap(), vec![2.0, 4.0]);
    }

    #[test]
    fn garbage_nan_and_ragged_rows_name_the_line() {
        let e = read("1\n2\nNaN\n", &opts()).unwrap_err();
        assert_eq!(e, SignalError::Csv { line: 3, message: "column 0: \"NaN\" is not a finite number".into() });
        let e = read("x\n1\nabc\n", &opts()).unwrap_err();
        assert!(matches!(e, SignalError::Csv { line: 3, .. }), "{e}");
        let e = read("1,2\n3\n", &opts().with_column(Column::Index(0))).unwrap_err();
        assert!(matches!(e, SignalError::Csv { line: 2, .. }), "{e}");
        let e = decode_recording(&[0x31, 0x0a, 0xff, 0xfe], Format::Csv, &opts()).unwrap_err();
        assert!(matches!(e, SignalError::Csv { line: 2, .. }), "{e}");
        assert!(matches!(read("# nothing\n\n", &opts()), Err(SignalError::EmptyInput { .. })));
        assert!(matches!(read("header_only\n", &opts()), Err(SignalError::EmptyInput { .. })));
        let mut o = opts();
        o.max_samples = 2;
        assert!(matches!(read("1\n2\n3\n", &o), Err(SignalError::TooManySamples { limit: 2, .. })));
    }
}
