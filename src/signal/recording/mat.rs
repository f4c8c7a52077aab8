//! MATLAB v5 `.mat` recordings (also v7's compressed variables).
//!
//! `matfile` decodes the numbers, but it reads a whole file at once, inflates compressed
//! variables without a bound, skips struct, cell and char variables silently, and trusts the
//! sizes it reads. So this module first walks the file's elements itself: it checks every tag
//! against the bytes present, reads each variable's class, size and name (inflating at most a
//! few kilobytes of a compressed one), bounds the chosen variable by `max_samples`, and hands
//! `matfile` only that one variable, already checked and inflated. A `sample_rate_hz` scalar in
//! the file is taken as its sample rate; CWRU files carry none.

use super::{DecodeOptions, RawSignal};
use crate::signal::error::SignalError;
use crate::validation::quote;
use flate2::read::ZlibDecoder;
use serde::Serialize;
use std::io::Read;

const HEADER_BYTES: usize = 128;
const MI_INT8: u32 = 1;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
/// How much of a compressed variable is inflated to read its class, size and name.
const HEAD_BYTES: u64 = 4096;
/// The name of the scalar taken as the file's sample rate.
pub const SAMPLE_RATE_VARIABLE: &str = "sample_rate_hz";

/// A variable of a `.mat` file, as listed in errors and by [`mat_variables`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct MatVariable {
    /// Its name.
    pub name: String,
    /// Its MATLAB class: `double`, `single`, `int16`, ..., `struct`, `cell`, `char`, `sparse`.
    pub class: String,
    /// Its dimensions.
    pub dims: Vec<usize>,
    /// True for complex numeric data.
    pub complex: bool,
}

impl MatVariable {
    /// `name (class AxB)`, as shown in errors.
    pub fn describe(&self) -> String {
        let dims: Vec<String> = self.dims.iter().map(|d| d.to_string()).collect();
        let complex = if self.complex { "complex " } else { "" };
        format!("{} ({complex}{} {})", self.name, self.class, dims.join("x"))
    }

    fn is_numeric(&self) -> bool {
        matches!(
            self.class.as_str(),
            "double" | "single" | "int8" | "uint8" | "int16" | "uint16" | "int32" | "uint32" | "int64" | "uint64"
        )
    }

    fn elements(&self) -> usize {
        self.dims.iter().product()
    }

    fn is_vector(&self) -> bool {
        self.dims.iter().filter(|&&d| d > 1).count() <= 1
    }
}

fn class_name(class: u32) -> String {
    match class {
        1 => "cell".into(),
        2 => "struct".into(),
        3 => "object".into(),
        4 => "char".into(),
        5 => "sparse".into(),
        6 => "double".into(),
        7 => "single".into(),
        8 => "int8".into(),
        9 => "uint8".into(),
        10 => "int16".into(),
        11 => "uint16".into(),
        12 => "int32".into(),
        13 => "uint32".into(),
        14 => "int64".into(),
        15 => "uint64".into(),
        16 => "function handle".into(),
        17 => "opaque object".into(),
        other => format!("class {other}"),
    }
}

fn mat_error(message: impl Into<String>) -> SignalError {
    SignalError::Mat { message: message.into() }
}

#[derive(Clone, Copy)]
struct Reader<'a> {
    data: &'a [u8],
    little: bool,
}

impl Reader<'_> {
    fn u32_at(&self, at: usize) -> Option<u32> {
        let b: [u8; 4] = self.data.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(if self.little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }

    /// A sub-element tag at `at`: (type, size, payload start, next element start).
    fn tag(&self, at: usize, what: &str) -> Result<(u32, usize, usize, usize), SignalError> {
        let first = self.u32_at(at).ok_or_else(|| mat_error(format!("truncated: {what} tag missing")))?;
        if first >> 16 != 0 {
            // Small element: type and size share the first word, data in the second.
            let (typ, size) = (first & 0xFFFF, (first >> 16) as usize);
            if size > 4 || at + 8 > self.data.len() {
                return Err(mat_error(format!("corrupt {what}: small element of {size} bytes")));
            }
            return Ok((typ, size, at + 4, at + 8));
        }
        let size = self.u32_at(at + 4).ok_or_else(|| mat_error(format!("truncated: {what} size missing")))? as usize;
        let start = at + 8;
        if size > self.data.len().saturating_sub(start) {
            return Err(mat_error(format!(
                "truncated: {what} claims {size} bytes, {} remain",
                self.data.len().saturating_sub(start)
            )));
        }
        let next = (start + size.div_ceil(8) * 8).min(self.data.len());
        Ok((first, size, start, next))
    }
}

/// Class, dimensions and name of a matrix element's payload, and where its data starts.
fn matrix_header(payload: &[u8], little: bool, offset: usize) -> Result<(MatVariable, usize), SignalError> {
    let r = Reader { data: payload, little };
    let at = |what: &str| format!("{what} of the variable at byte {offset}");
    let (typ, size, start, next) = r.tag(0, &at("array flags"))?;
    if typ != MI_UINT32 || size != 8 {
        return Err(mat_error(format!("corrupt {}", at("array flags"))));
    }
    let flags = r.u32_at(start).ok_or_else(|| mat_error(format!("truncated {}", at("array flags"))))?;
    let (typ, size, start, after_dims) = r.tag(next, &at("dimensions"))?;
    if typ != MI_INT32 || size < 8 || size % 4 != 0 {
        return Err(mat_error(format!("corrupt {}", at("dimensions"))));
    }
    let mut dims = Vec::with_capacity(size / 4);
    for i in 0..size / 4 {
        let d = r.u32_at(start + 4 * i).ok_or_else(|| mat_error(format!("truncated {}", at("dimensions"))))? as i32;
        if d < 0 {
            return Err(mat_error(format!("corrupt {}: {d}", at("dimensions"))));
        }
        dims.push(d as usize);
    }
    let (typ, size, start, data_start) = r.tag(after_dims, &at("name"))?;
    if typ != MI_INT8 || size == 0 {
        return Err(mat_error(format!("corrupt {}", at("name"))));
    }
    let name = std::str::from_utf8(&payload[start..start + size])
        .map_err(|_| mat_error(format!("corrupt {}: not text", at("name"))))?
        .trim_end_matches('\0')
        .to_string();
    let variable = MatVariable { name, class: class_name(flags & 0xFF), dims, complex: flags & 0x0800 != 0 };
    Ok((variable, data_start))
}

/// A top-level variable: its description and where its bytes are.
struct Entry<'a> {
    variable: MatVariable,
    offset: usize,
    /// Uncompressed matrix payload, or compressed bytes to inflate.
    payload: &'a [u8],
    compressed: bool,
    /// Size of the inflated matrix payload (compressed variables).
    inflated_size: usize,
}

/// Checks the 128-byte header; returns the byte order (true: little endian).
fn header(bytes: &[u8]) -> Result<bool, SignalError> {
    if bytes.len() < HEADER_BYTES {
        return Err(mat_error(format!("truncated: {} bytes, a MAT header alone has {HEADER_BYTES}", bytes.len())));
    }
    if bytes.starts_with(b"MATLAB 7.3") {
        return Err(mat_error("MATLAB v7.3 (HDF5) files are not supported: save with -v7 or -v6"));
    }
    let little = match &bytes[126..128] {
        b"IM" => true,
        b"MI" => false,
        _ => return Err(mat_error("not a MATLAB v5 file: no byte-order mark at bytes 126-127")),
    };
    Ok(little)
}

fn inflate(compressed: &[u8], limit: u64, offset: usize) -> Result<Vec<u8>, SignalError> {
    let mut out = Vec::new();
    ZlibDecoder::new(compressed)
        .take(limit)
        .read_to_end(&mut out)
        .map_err(|e| mat_error(format!("corrupt compressed variable at byte {offset}: {e}")))?;
    Ok(out)
}

/// Every variable of the file, checked against the bytes present.
fn entries(bytes: &[u8]) -> Result<(bool, Vec<Entry<'_>>), SignalError> {
    let little = header(bytes)?;
    let top = Reader { data: bytes, little };
    let mut out = Vec::new();
    let mut at = HEADER_BYTES;
    while at < bytes.len() {
        if bytes.len() - at < 8 {
            return Err(mat_error(format!("truncated: {} stray bytes at byte {at}", bytes.len() - at)));
        }
        let typ = top.u32_at(at).unwrap_or(0);
        let size = top.u32_at(at + 4).unwrap_or(0) as usize;
        let start = at + 8;
        if size > bytes.len() - start {
            return Err(mat_error(format!(
                "truncated: the variable at byte {at} claims {size} bytes, {} remain",
                bytes.len() - start
            )));
        }
        let payload = &bytes[start..start + size];
        match typ {
            MI_MATRIX => {
                let (variable, _) = matrix_header(payload, little, at)?;
                out.push(Entry { variable, offset: at, payload, compressed: false, inflated_size: size });
                at = start + size.div_ceil(8) * 8;
            }
            MI_COMPRESSED => {
                let head = inflate(payload, HEAD_BYTES, at)?;
                let r = Reader { data: &head, little };
                let inner_type =
                    r.u32_at(0).ok_or_else(|| mat_error(format!("truncated compressed variable at byte {at}")))?;
                let inner_size =
                    r.u32_at(4).ok_or_else(|| mat_error(format!("truncated compressed variable at byte {at}")))?
                        as usize;
                if inner_type == MI_MATRIX {
                    let visible = &head[8..head.len().min(8 + inner_size)];
                    let (variable, _) = matrix_header(visible, little, at)?;
                    out.push(Entry { variable, offset: at, payload, compressed: true, inflated_size: inner_size });
                }
                at = start + size;
            }
            // Other top-level elements hold no variable; step over them.
            _ => at = start + size.div_ceil(8) * 8,
        }
    }
    Ok((little, out))
}

/// The variables of a `.mat` file, with their class and dimensions (struct and cell too).
pub fn mat_variables(bytes: &[u8]) -> Result<Vec<MatVariable>, SignalError> {
    Ok(entries(bytes)?.1.into_iter().map(|e| e.variable).collect())
}

/// The values of one numeric vector variable, read by `matfile` from that variable alone.
fn read_values(bytes: &[u8], little: bool, entry: &Entry<'_>, max_samples: usize) -> Result<Vec<f64>, SignalError> {
    let v = &entry.variable;
    if v.complex || !v.is_numeric() {
        let class = if v.complex { format!("complex {}", v.class) } else { v.class.clone() };
        return Err(SignalError::VariableUnsupported { name: v.name.clone(), class });
    }
    if !v.is_vector() {
        return Err(SignalError::VariableNotVector { name: v.name.clone(), dims: v.dims.clone() });
    }
    let elements = v.dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).unwrap_or(usize::MAX);
    if elements > max_samples {
        return Err(SignalError::TooManySamples { format: "MAT", samples: elements as u64, limit: max_samples });
    }
    // At most 8 bytes per element plus the headers: anything claiming more is not this variable.
    let limit = elements.saturating_mul(8).saturating_add(1024);
    let inflated;
    let payload: &[u8] = if entry.compressed {
        if entry.inflated_size > limit {
            return Err(mat_error(format!(
                "variable {} claims {} bytes for {elements} elements",
                quote(&v.name),
                entry.inflated_size
            )));
        }
        inflated = inflate(entry.payload, entry.inflated_size as u64 + 8, entry.offset)?;
        if inflated.len() < entry.inflated_size + 8 {
            return Err(mat_error(format!(
                "truncated compressed variable {} at byte {}",
                quote(&v.name),
                entry.offset
            )));
        }
        &inflated[8..8 + entry.inflated_size]
    } else {
        entry.payload
    };
    let (_, data_start) = matrix_header(payload, little, entry.offset)?;
    let r = Reader { data: payload, little };
    let (typ, size, _, _) = r.tag(data_start, &format!("data of {}", quote(&v.name)))?;
    let width = match typ {
        1 | 2 => 1,
        3 | 4 => 2,
        5..=7 => 4,
        9 | 12 | 13 => 8,
        other => return Err(mat_error(format!("variable {} stores its data as type {other}", quote(&v.name)))),
    };
    if size != elements * width {
        return Err(mat_error(format!(
            "variable {} holds {size} bytes of data for {elements} elements of {width} bytes",
            quote(&v.name)
        )));
    }
    // One-variable file for matfile: the original header, then this matrix uncompressed.
    let mut single = Vec::with_capacity(HEADER_BYTES + 8 + payload.len() + 8);
    single.extend_from_slice(&bytes[..HEADER_BYTES]);
    let word = |x: u32| if little { x.to_le_bytes() } else { x.to_be_bytes() };
    single.extend_from_slice(&word(MI_MATRIX));
    single.extend_from_slice(&word(payload.len() as u32));
    single.extend_from_slice(payload);
    single.resize(single.len().div_ceil(8) * 8, 0);
    // Everything matfile trusts was checked above; the guard only keeps a reader bug from
    // taking down the caller.
    let parsed = std::panic::catch_unwind(|| matfile::MatFile::parse(single.as_slice()))
        .map_err(|_| mat_error(format!("variable {} could not be read (matfile failed)", quote(&v.name))))?
        .map_err(|e| mat_error(format!("variable {} could not be read: {e}", quote(&v.name))))?;
    let array = parsed.arrays().first().ok_or_else(|| {
        mat_error(format!("variable {} could not be read: its data type does not fit its class", quote(&v.name)))
    })?;
    use matfile::NumericData as N;
    let values: Vec<f64> = match array.data() {
        N::Double { real, .. } => real.clone(),
        N::Single { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::Int8 { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::UInt8 { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::Int16 { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::UInt16 { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::Int32 { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::UInt32 { real, .. } => real.iter().map(|&x| f64::from(x)).collect(),
        N::Int64 { real, .. } => real.iter().map(|&x| x as f64).collect(),
        N::UInt64 { real, .. } => real.iter().map(|&x| x as f64).collect(),
    };
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        return Err(mat_error(format!("element {i} of {} is {}", quote(&v.name), values[i])));
    }
    Ok(values)
}

/// Decodes the chosen variable.
pub(crate) fn decode(bytes: &[u8], options: &DecodeOptions) -> Result<RawSignal, SignalError> {
    let (little, entries) = entries(bytes)?;
    if entries.is_empty() {
        return Err(SignalError::EmptyInput { format: "MAT" });
    }
    let available: Vec<String> = entries.iter().map(|e| e.variable.describe()).collect();
    let chosen = match &options.variable {
        Some(name) => entries
            .iter()
            .find(|e| &e.variable.name == name)
            .ok_or_else(|| SignalError::VariableMissing { name: name.clone(), available: available.clone() })?,
        None => {
            let candidates: Vec<&Entry<'_>> = entries
                .iter()
                .filter(|e| e.variable.is_numeric() && e.variable.is_vector() && e.variable.elements() > 1)
                .collect();
            if candidates.len() != 1 {
                return Err(SignalError::VariableRequired { available });
            }
            candidates[0]
        }
    };
    let values = read_values(bytes, little, chosen, options.max_samples)?;
    let file_sample_rate_hz = match entries.iter().find(|e| e.variable.name == SAMPLE_RATE_VARIABLE) {
        Some(e) => match read_values(bytes, little, e, 1)?.as_slice() {
            [rate] => Some(*rate),
            _ => return Err(mat_error(format!("{SAMPLE_RATE_VARIABLE} must be a scalar"))),
        },
        None => None,
    };
    Ok(RawSignal { values, file_sample_rate_hz, source: format!("variable {}", chosen.variable.name) })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::{Format, Unit, decode as decode_recording};
    use super::*;
    use flate2::Compression;
    use flate2::write::ZlibEncoder;
    use std::io::Write;

    fn pad8(v: &mut Vec<u8>) {
        v.resize(v.len().div_ceil(8) * 8, 0);
    }

    fn tag(v: &mut Vec<u8>, typ: u32, size: usize) {
        v.extend_from_slice(&typ.to_le_bytes());
        v.extend_from_slice(&(size as u32).to_le_bytes());
    }

    /// The payload of a miMATRIX element: flags, dims, name, and data of type `data_type`.
    pub(crate) fn matrix(class: u32, dims: &[i32], name: &str, data_type: u32, data: &[u8]) -> Vec<u8> {
        let mut m = Vec::new();
        tag(&mut m, MI_UINT32, 8);
        m.extend_from_slice(&class.to_le_bytes());
        m.extend_from_slice(&0u32.to_le_bytes());
        tag(&mut m, MI_INT32, 4 * dims.len());
        for d in dims {
            m.extend_from_slice(&d.to_le_bytes());
        }
        pad8(&mut m);
        tag(&mut m, MI_INT8, name.len());
        m.extend_from_slice(name.as_bytes());
        pad8(&mut m);
        if class != 2 {
            tag(&mut m, data_type, data.len());
            m.extend_from_slice(data);
            pad8(&mut m);
        }
        m
    }

    pub(crate) fn doubles(name: &str, values: &[f64]) -> Vec<u8> {
        let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        matrix(6, &[values.len() as i32, 1], name, 9, &data)
    }

    /// A MAT v5 file of the given matrix payloads, each compressed or not.
    pub(crate) fn mat_file(variables: &[(Vec<u8>, bool)]) -> Vec<u8> {
        let mut f = Vec::new();
        let mut text = b"MATLAB 5.0 MAT-file, written by spall tests".to_vec();
        text.resize(116, b' ');
        f.extend_from_slice(&text);
        f.extend_from_slice(&[0u8; 8]);
        f.extend_from_slice(&0x0100u16.to_le_bytes());
        f.extend_from_slice(b"IM");
        for (payload, compressed) in variables {
            if *compressed {
                let mut inner = Vec::new();
                tag(&mut inner, MI_MATRIX, payload.len());
                inner.extend_from_slice(payload);
                let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
                z.write_all(&inner).unwrap();
                let packed = z.finish().unwrap();
                tag(&mut f, MI_COMPRESSED, packed.len());
                f.extend_from_slice(&packed);
            } else {
                tag(&mut f, MI_MATRIX, payload.len());
                f.extend_from_slice(payload);
                pad8(&mut f);
            }
        }
        f
    }

    fn opts() -> DecodeOptions {
        DecodeOptions::new(Unit::G).with_sample_rate(12_000.0)
    }

    #[test]
    fn plain_and_compressed_variables_are_read() {
        for compressed in [false, true] {
            let file = mat_file(&[
                (doubles("X001_DE_time", &[0.5, -1.0, 2.0]), compressed),
                (doubles("X001RPM", &[1797.0]), compressed),
            ]);
            let r = decode_recording(&file, Format::Mat, &opts().with_variable("X001_DE_time")).unwrap();
            assert_eq!(r.samples_m_s2, vec![0.5 * 9.80665, -9.80665, 2.0 * 9.80665]);
            assert_eq!(r.source, "variable X001_DE_time");
            // The only vector is found without a name
            let r = decode_recording(&file, Format::Mat, &opts()).unwrap();
            assert_eq!(r.samples_m_s2.len(), 3);
            let rpm = decode_recording(&file, Format::Mat, &opts().with_variable("X001RPM")).unwrap();
            assert_eq!(rpm.samples_m_s2, vec![1797.0 * 9.80665]);
            let listed = mat_variables(&file).unwrap();
            assert_eq!(listed[0].describe(), "X001_DE_time (double 3x1)");
        }
    }

    #[test]
    fn integer_storage_and_a_file_sample_rate() {
        // MATLAB stores doubles that fit as int16: class double, data type miINT16
        let data: Vec<u8> = [-3i16, 4, 5].iter().flat_map(|v| v.to_le_bytes()).collect();
        let file =
            mat_file(&[(matrix(6, &[1, 3], "x", 3, &data), false), (doubles("sample_rate_hz", &[2000.0]), true)]);
        let r =
            decode_recording(&file, Format::Mat, &DecodeOptions::new(Unit::MetrePerSecondSquared).with_variable("x"))
                .unwrap();
        assert_eq!(r.samples_m_s2, vec![-3.0, 4.0, 5.0]);
        assert_eq!(r.sample_rate_hz, 2000.0);
        let e = decode_recording(&file, Format::Mat, &opts().with_variable("x")).unwrap_err();
        assert_eq!(e, SignalError::SampleRateContradicts { declared_hz: 12_000.0, file_hz: 2000.0 });
    }

    #[test]
    fn missing_struct_and_matrix_variables_are_explained() {
        let file = mat_file(&[
            (doubles("a", &[1.0, 2.0]), false),
            (matrix(2, &[1, 1], "settings", 0, &[]), false),
            (matrix(6, &[2, 2], "m", 9, &[0u8; 32]), true),
            (doubles("b", &[3.0, 4.0]), true),
        ]);
        let e = decode_recording(&file, Format::Mat, &opts().with_variable("c")).unwrap_err();
        assert!(matches!(&e, SignalError::VariableMissing { available, .. } if available.len() == 4), "{e}");
        assert!(e.to_string().contains("settings (struct 1x1)"), "{e}");
        assert_eq!(e.parameter(), "variable");
        let e = decode_recording(&file, Format::Mat, &opts().with_variable("settings")).unwrap_err();
        assert_eq!(e, SignalError::VariableUnsupported { name: "settings".into(), class: "struct".into() });
        assert!(e.to_string().contains("struct variables are not read"), "{e}");
        let e = decode_recording(&file, Format::Mat, &opts().with_variable("m")).unwrap_err();
        assert_eq!(e, SignalError::VariableNotVector { name: "m".into(), dims: vec![2, 2] });
        let e = decode_recording(&file, Format::Mat, &opts()).unwrap_err();
        assert!(matches!(e, SignalError::VariableRequired { .. }), "{e}");
    }

    #[test]
    fn corrupt_truncated_and_lying_files_are_errors() {
        let file = mat_file(&[(doubles("x", &[1.0, 2.0, 3.0, 4.0]), false), (doubles("y", &[1.0; 40]), true)]);
        for cut in (0..file.len()).step_by(3) {
            let r = decode_recording(&file[..cut], Format::Mat, &opts().with_variable("y"));
            assert!(r.is_err(), "cut at {cut} of {} decoded", file.len());
        }
        // Dimensions claiming 2^31 x 2^31 elements with four doubles of data
        let mut lying = mat_file(&[(matrix(6, &[i32::MAX, i32::MAX], "z", 9, &[0u8; 32]), false)]);
        let e = decode_recording(&lying, Format::Mat, &opts().with_variable("z")).unwrap_err();
        assert!(matches!(e, SignalError::VariableNotVector { .. }), "{e}");
        let v = mat_file(&[(matrix(6, &[i32::MAX, 1], "z", 9, &[0u8; 32]), false)]);
        let e = decode_recording(&v, Format::Mat, &opts().with_variable("z")).unwrap_err();
        assert!(matches!(e, SignalError::TooManySamples { .. }), "{e}");
        // An element claiming 4 GB
        let at = HEADER_BYTES + 4;
        lying[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = decode_recording(&lying, Format::Mat, &opts()).unwrap_err();
        assert!(e.to_string().contains("claims"), "{e}");
        // Data shorter than the dimensions say
        let short = mat_file(&[(matrix(6, &[10, 1], "s", 9, &[0u8; 16]), false)]);
        let e = decode_recording(&short, Format::Mat, &opts().with_variable("s")).unwrap_err();
        assert!(matches!(e, SignalError::Mat { .. }), "{e}");
        let e = decode_recording(b"MATLAB 7.3 MAT-file", Format::Mat, &opts()).unwrap_err();
        assert!(e.to_string().contains("truncated") || e.to_string().contains("7.3"), "{e}");
        let mut v73 = vec![b' '; 128];
        v73[..10].copy_from_slice(b"MATLAB 7.3");
        let e = decode_recording(&v73, Format::Mat, &opts()).unwrap_err();
        assert!(e.to_string().contains("HDF5"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config::with_cases(300))]
        #[test]
        fn damaged_files_never_panic(cut in 0usize..2000, flips in proptest::collection::vec((0usize..2000, 0u8..=255), 0..6)) {
            let file = mat_file(&[
                (doubles("x", &[1.0, -2.0, 3.5, 4.0, 5.0]), false),
                (matrix(2, &[1, 1], "s", 0, &[]), false),
                (doubles("y", &[0.25; 30]), true),
                (doubles("sample_rate_hz", &[1000.0]), false),
            ]);
            let mut damaged = file.clone();
            for (at, value) in flips {
                let at = at % damaged.len();
                damaged[at] = value;
            }
            damaged.truncate(cut.min(damaged.len()));
            for name in ["x", "y", "s", "sample_rate_hz"] {
                let _ = decode_recording(&damaged, Format::Mat, &DecodeOptions::new(Unit::G).with_variable(name));
            }
            let _ = mat_variables(&damaged);
        }
    }

    #[test]
    fn a_compression_bomb_is_not_inflated() {
        // 16 MB of zeros compresses to a few kB; the variable claims far more than its dims allow
        let zeros = vec![0u8; 16 << 20];
        let bomb = matrix(6, &[4, 1], "bomb", 9, &zeros);
        let file = mat_file(&[(bomb, true)]);
        assert!(file.len() < 100_000, "{}", file.len());
        let e = decode_recording(&file, Format::Mat, &opts().with_variable("bomb")).unwrap_err();
        assert!(e.to_string().contains("claims"), "{e}");
    }
}
