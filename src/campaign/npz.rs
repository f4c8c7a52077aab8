//! A NumPy `.npz` written as a stream: a ZIP archive of `.npy` arrays, each entry stored (not
//! compressed) so that it can be written as its rows arrive and never held whole. The sizes are
//! known before an entry starts (shape x item size); its CRC-32 follows it in a data descriptor;
//! the central directory closes the archive. Times are the ZIP epoch (1980-01-01), so the same
//! arrays give the same bytes. `numpy.load` opens the result as it is.

/// Largest archive without ZIP64 (offsets and sizes are 32-bit).
pub const MAX_NPZ_BYTES: u64 = u32::MAX as u64;

/// The `.npy` (format 1.0) header of a C-order array of `descr` (e.g. `<f4`) and `shape`, padded
/// so that the data starts on a 64-byte boundary.
pub fn npy_header(descr: &str, shape: &[u64]) -> Vec<u8> {
    let dims = match shape {
        [one] => format!("({one},)"),
        many => format!("({})", many.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {dims}, }}");
    // magic (6) + version (2) + length (2) + dict + '\n', a multiple of 64.
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// One finished entry, for the central directory.
#[derive(Debug, Clone)]
struct Entry {
    name: String,
    offset: u32,
    size: u32,
    crc: u32,
}

/// Writes the archive's framing; the caller sends the bytes it returns, in order, with each entry's
/// data between [`NpzStream::begin`] and [`NpzStream::end`] passed through [`NpzStream::data`].
#[derive(Debug, Default)]
pub struct NpzStream {
    written: u64,
    entries: Vec<Entry>,
    current: Option<(String, u32, flate2::Crc, u64)>,
}

const DOS_TIME: u16 = 0;
const DOS_DATE: u16 = (1 << 5) | 1; // 1980-01-01
/// General purpose flags: bit 3, sizes and CRC in a data descriptor after the data.
const FLAGS: u16 = 1 << 3;

impl NpzStream {
    /// A new archive.
    pub fn new() -> Self {
        Self::default()
    }

    fn count(&mut self, bytes: Vec<u8>) -> Vec<u8> {
        self.written += bytes.len() as u64;
        bytes
    }

    /// The local header of entry `name` (`.npy` appended).
    pub fn begin(&mut self, name: &str) -> Vec<u8> {
        let name = format!("{name}.npy");
        let mut h = Vec::with_capacity(30 + name.len());
        h.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        h.extend_from_slice(&20u16.to_le_bytes()); // version needed: 2.0
        h.extend_from_slice(&FLAGS.to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes()); // stored
        h.extend_from_slice(&DOS_TIME.to_le_bytes());
        h.extend_from_slice(&DOS_DATE.to_le_bytes());
        h.extend_from_slice(&[0; 12]); // CRC and sizes: in the data descriptor
        h.extend_from_slice(&(name.len() as u16).to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes());
        h.extend_from_slice(name.as_bytes());
        self.current = Some((name, self.written as u32, flate2::Crc::new(), 0));
        self.count(h)
    }

    /// Entry data, passed through (counted and summed).
    pub fn data(&mut self, bytes: Vec<u8>) -> Vec<u8> {
        if let Some((_, _, crc, size)) = &mut self.current {
            crc.update(&bytes);
            *size += bytes.len() as u64;
        }
        self.count(bytes)
    }

    /// The data descriptor closing the current entry.
    pub fn end(&mut self) -> Vec<u8> {
        let Some((name, offset, crc, size)) = self.current.take() else { return Vec::new() };
        let entry = Entry { name, offset, size: size as u32, crc: crc.sum() };
        let mut d = Vec::with_capacity(16);
        d.extend_from_slice(&0x0807_4b50u32.to_le_bytes());
        d.extend_from_slice(&entry.crc.to_le_bytes());
        d.extend_from_slice(&entry.size.to_le_bytes());
        d.extend_from_slice(&entry.size.to_le_bytes());
        self.entries.push(entry);
        self.count(d)
    }

    /// A whole small entry at once.
    pub fn entry(&mut self, name: &str, bytes: Vec<u8>) -> Vec<u8> {
        let mut out = self.begin(name);
        out.extend(self.data(bytes));
        out.extend(self.end());
        out
    }

    /// The central directory and its end record.
    pub fn finish(&mut self) -> Vec<u8> {
        let start = self.written as u32;
        let mut c = Vec::new();
        for e in &self.entries {
            c.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
            c.extend_from_slice(&20u16.to_le_bytes()); // made by
            c.extend_from_slice(&20u16.to_le_bytes()); // needed
            c.extend_from_slice(&FLAGS.to_le_bytes());
            c.extend_from_slice(&0u16.to_le_bytes());
            c.extend_from_slice(&DOS_TIME.to_le_bytes());
            c.extend_from_slice(&DOS_DATE.to_le_bytes());
            c.extend_from_slice(&e.crc.to_le_bytes());
            c.extend_from_slice(&e.size.to_le_bytes());
            c.extend_from_slice(&e.size.to_le_bytes());
            c.extend_from_slice(&(e.name.len() as u16).to_le_bytes());
            c.extend_from_slice(&[0; 12]); // extra, comment, disk, internal and external attributes
            c.extend_from_slice(&e.offset.to_le_bytes());
            c.extend_from_slice(e.name.as_bytes());
        }
        let size = c.len() as u32;
        let n = self.entries.len() as u16;
        c.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
        c.extend_from_slice(&[0; 4]); // this disk, the directory's disk
        c.extend_from_slice(&n.to_le_bytes());
        c.extend_from_slice(&n.to_le_bytes());
        c.extend_from_slice(&size.to_le_bytes());
        c.extend_from_slice(&start.to_le_bytes());
        c.extend_from_slice(&0u16.to_le_bytes());
        self.count(c)
    }
}

/// A 1-D array of little-endian numbers as `.npy` bytes.
pub fn npy_f64(values: &[f64]) -> Vec<u8> {
    let mut out = npy_header("<f8", &[values.len() as u64]);
    values.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    out
}

/// A 1-D array of 64-bit integers as `.npy` bytes.
pub fn npy_i64(values: &[i64]) -> Vec<u8> {
    let mut out = npy_header("<i8", &[values.len() as u64]);
    values.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    out
}

/// A 1-D array of unsigned 64-bit integers as `.npy` bytes.
pub fn npy_u64(values: &[u64]) -> Vec<u8> {
    let mut out = npy_header("<u8", &[values.len() as u64]);
    values.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    out
}

/// A 1-D array of strings as fixed-width UTF-32 (`<U{n}`, n the longest), as NumPy stores text.
pub fn npy_str(values: &[String]) -> Vec<u8> {
    let width = values.iter().map(|v| v.chars().count()).max().unwrap_or(0).max(1);
    let mut out = npy_header(&format!("<U{width}"), &[values.len() as u64]);
    for v in values {
        let mut n = 0;
        for c in v.chars() {
            out.extend_from_slice(&(c as u32).to_le_bytes());
            n += 1;
        }
        out.extend(std::iter::repeat_n(0u8, 4 * (width - n)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_headers_are_64_byte_aligned_and_say_the_shape() {
        for shape in [&[3u64][..], &[6, 1280], &[123456789, 7]] {
            let h = npy_header("<f4", shape);
            assert_eq!(h.len() % 64, 0);
            assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
            let text = std::str::from_utf8(&h[10..]).unwrap();
            assert!(text.ends_with('\n'));
            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            assert!(text.contains(&dims.join(", ")), "{text}");
        }
        assert!(std::str::from_utf8(&npy_header("<i8", &[5])[10..]).unwrap().contains("'shape': (5,)"));
    }

    #[test]
    fn strings_are_fixed_width_utf32() {
        let bytes = npy_str(&["outer".into(), "ball".into()]);
        let data = &bytes[npy_header("<U5", &[2]).len()..];
        assert_eq!(data.len(), 2 * 5 * 4);
        assert_eq!(&data[20..24], &(u32::from('b')).to_le_bytes());
        assert_eq!(&data[36..40], &[0; 4], "padded with NUL");
    }
}
