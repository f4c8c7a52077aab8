//! Parsing a request document with the failing field's JSON Pointer, for the API and the CLI alike.

use crate::validation::FieldError;
use serde::de::DeserializeOwned;

/// Parses JSON into `T`; a type error, unknown field or malformed document names where it is.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, FieldError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let parsed: Result<T, _> = serde_path_to_error::deserialize(&mut de);
    let value = match parsed {
        Ok(v) => v,
        Err(e) => {
            let mut pointer = path_to_pointer(e.path());
            let inner = e.into_inner();
            // serde's path stops at the object for a missing or repeated field: point at the field.
            if let Some(field) = named_field(&inner.to_string()) {
                pointer.push('/');
                pointer.push_str(&field.replace('~', "~0").replace('/', "~1"));
            }
            return Err(FieldError::new(pointer, describe(&inner)));
        }
    };
    // Trailing characters after the document are an error too.
    de.end().map_err(|e| FieldError::new(String::new(), describe(&e)))?;
    Ok(value)
}

/// The serde error without serde_json's "at line L column C" when the document is a single line,
/// keeping the position when it helps (multi-line bodies).
fn describe(e: &serde_json::Error) -> String {
    // serde quotes the input (unknown fields and variants, strings of the wrong type) unbounded.
    let text = crate::validation::shorten_quoted(&e.to_string());
    match e.classify() {
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof => format!("malformed JSON: {text}"),
        _ => text,
    }
}

/// The field of serde's "missing field `x`" and "duplicate field `x`" messages.
fn named_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `").or_else(|| message.strip_prefix("duplicate field `"))?;
    rest.split('`').next().filter(|f| !f.is_empty())
}

/// serde_path_to_error's path (`operating.shaft_speed_rpm`, `output.channels[2]`) as a JSON Pointer.
fn path_to_pointer(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => {
                out.push('/');
                out.push_str(&index.to_string());
            }
            Segment::Map { key } | Segment::Enum { variant: key } => {
                out.push('/');
                out.push_str(&key.replace('~', "~0").replace('/', "~1"));
            }
            Segment::Unknown => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimulationRequest;

    fn err(body: &str) -> FieldError {
        parse_json::<SimulationRequest>(body.as_bytes()).unwrap_err()
    }

    #[test]
    fn type_errors_point_at_the_field() {
        let e = err(r#"{"operating": {"shaft_speed_rpm": "fast"}}"#);
        assert_eq!(e.pointer, "/operating/shaft_speed_rpm");
        assert!(e.message.contains("invalid type"), "{}", e.message);
        let e = err(r#"{"output": {"channels": ["accel_y", "accel_q"]}}"#);
        assert_eq!(e.pointer, "/output/channels/1");
        assert!(e.message.contains("accel_q"), "{}", e.message);
    }

    #[test]
    fn unknown_fields_are_named() {
        let e = err(r#"{"operating": {"shaft_speed": 2100}}"#);
        assert!(e.pointer.starts_with("/operating"), "{}", e.pointer);
        assert!(e.message.contains("shaft_speed"), "{}", e.message);
        let e = err(r#"{"fault": {"size": {"law": "constant", "size_mm": 0.3, "depth": 1}}}"#);
        assert!(e.pointer.starts_with("/fault/size"), "{}", e.pointer);
        let e = err(r#"{"sed": 3}"#);
        assert!(e.message.contains("sed"), "{}", e.message);
    }

    #[test]
    fn missing_and_repeated_fields_point_at_the_field() {
        assert_eq!(err(r#"{"seed": 1, "seed": 2}"#).pointer, "/seed");
        let e = err(r#"{"operating": {"shaft_speed_rpm": 1, "shaft_speed_rpm": 2}}"#);
        assert_eq!(e.pointer, "/operating/shaft_speed_rpm");
        assert!(e.message.contains("duplicate field"), "{}", e.message);
        let e = err(r#"{"fault": {"size": {"law": "constant"}}}"#);
        assert_eq!(e.pointer, "/fault/size/size_mm");
        assert!(e.message.contains("missing field"), "{}", e.message);
    }

    #[test]
    fn malformed_and_trailing_input_are_errors() {
        assert!(err(r#"{"seed": 1"#).message.starts_with("malformed JSON"));
        assert!(err(r#"{"seed": 1} x"#).message.contains("trailing"));
        assert!(err(r#"{"seed": -1}"#).pointer == "/seed");
        assert!(err(r#"{"operating": {"radial_load_n": 1e400}}"#).message.contains("out of range"));
        let tagged = err(r#"{"fault": {"size": {"law": "quadratic"}}}"#);
        assert!(tagged.pointer.starts_with("/fault/size"), "{}", tagged.pointer);
    }

    #[test]
    fn a_full_design_md_request_parses() {
        let body = include_str!("../../tests/integration/fixtures/design_md_request.json");
        let req: SimulationRequest = parse_json(body.as_bytes()).unwrap();
        assert_eq!(req.seed, Some(0));
        assert_eq!(req.fault.unwrap().size, Some(crate::sim::SizeSpec::Constant { size_mm: 0.3 }));
    }
}
