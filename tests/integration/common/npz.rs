//! A reader of the `.npz` files the dataset endpoint writes, independent of the writer: the ZIP's
//! central directory and end record, each entry's local header and CRC-32, and the `.npy` header
//! (format 1.0: descr, fortran_order, shape) of each array, as `numpy.load` reads them.
#![allow(dead_code)]

/// One array of an archive.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// The entry's name without `.npy`.
    pub name: String,
    /// The dtype, e.g. `<f4`.
    pub descr: String,
    /// The shape.
    pub shape: Vec<usize>,
    /// The raw little-endian data, row-major.
    pub data: Vec<u8>,
}

impl Array {
    pub fn f32(&self) -> Vec<f32> {
        assert_eq!(self.descr, "<f4", "{}", self.name);
        self.data.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
    }

    pub fn f64(&self) -> Vec<f64> {
        assert_eq!(self.descr, "<f8", "{}", self.name);
        self.data.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
    }

    pub fn i64(&self) -> Vec<i64> {
        assert_eq!(self.descr, "<i8", "{}", self.name);
        self.data.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().unwrap())).collect()
    }

    pub fn u64(&self) -> Vec<u64> {
        assert_eq!(self.descr, "<u8", "{}", self.name);
        self.data.chunks_exact(8).map(|b| u64::from_le_bytes(b.try_into().unwrap())).collect()
    }

    /// A `<U{n}` array's strings (NULs trimmed).
    pub fn strings(&self) -> Vec<String> {
        let width: usize = self.descr.strip_prefix("<U").expect("a unicode array").parse().unwrap();
        self.data
            .chunks_exact(4 * width)
            .map(|item| {
                item.chunks_exact(4)
                    .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                    .take_while(|&c| c != 0)
                    .map(|c| char::from_u32(c).unwrap())
                    .collect()
            })
            .collect()
    }
}

fn u16_at(b: &[u8], at: usize) -> usize {
    u16::from_le_bytes([b[at], b[at + 1]]) as usize
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// Every array of the archive, in directory order; panics on anything `numpy.load` would refuse.
pub fn read(bytes: &[u8]) -> Vec<Array> {
    let end = bytes.len() - 22;
    assert_eq!(u32_at(bytes, end), 0x0605_4b50, "the archive ends with its end record (no comment)");
    let entries = u16_at(bytes, end + 10);
    let mut at = u32_at(bytes, end + 16) as usize;
    assert_eq!(at + u32_at(bytes, end + 12) as usize, end, "the directory ends where the end record starts");
    let mut arrays = Vec::new();
    for _ in 0..entries {
        assert_eq!(u32_at(bytes, at), 0x0201_4b50);
        assert_eq!(u16_at(bytes, at + 10), 0, "stored");
        let crc = u32_at(bytes, at + 16);
        let size = u32_at(bytes, at + 20) as usize;
        assert_eq!(size, u32_at(bytes, at + 24) as usize);
        let name_len = u16_at(bytes, at + 28);
        let skip = u16_at(bytes, at + 30) + u16_at(bytes, at + 32);
        let offset = u32_at(bytes, at + 42) as usize;
        let name = std::str::from_utf8(&bytes[at + 46..at + 46 + name_len]).unwrap().to_string();
        at += 46 + name_len + skip;
        assert_eq!(u32_at(bytes, offset), 0x0403_4b50, "{name}: a local header at its offset");
        let local_name_len = u16_at(bytes, offset + 26);
        assert_eq!(&bytes[offset + 30..offset + 30 + local_name_len], name.as_bytes());
        let start = offset + 30 + local_name_len + u16_at(bytes, offset + 28);
        let data = &bytes[start..start + size];
        let mut sum = flate2::Crc::new();
        sum.update(data);
        assert_eq!(sum.sum(), crc, "{name}: CRC-32");
        arrays.push(npy(name.strip_suffix(".npy").expect("entries are .npy files"), data));
    }
    arrays
}

fn npy(name: &str, file: &[u8]) -> Array {
    assert_eq!(&file[..8], b"\x93NUMPY\x01\x00", "{name}: npy 1.0");
    let header_len = u16_at(file, 8);
    assert_eq!((10 + header_len) % 64, 0, "{name}: data aligned to 64 bytes");
    let header = std::str::from_utf8(&file[10..10 + header_len]).unwrap();
    let field = |key: &str| -> &str {
        let start = header.find(&format!("'{key}': ")).unwrap_or_else(|| panic!("{name}: no {key} in {header}"));
        &header[start + key.len() + 4..]
    };
    let descr = field("descr").trim_start_matches('\'').split('\'').next().unwrap().to_string();
    assert!(field("fortran_order").starts_with("False"), "{name}");
    let dims = field("shape").trim_start_matches('(').split(')').next().unwrap();
    let shape: Vec<usize> =
        dims.split(',').map(str::trim).filter(|d| !d.is_empty()).map(|d| d.parse().unwrap()).collect();
    let data = file[10 + header_len..].to_vec();
    let item: usize = match descr.as_str() {
        "<f4" => 4,
        d if d.starts_with("<U") => 4 * d[2..].parse::<usize>().unwrap(),
        _ => 8,
    };
    assert_eq!(data.len(), shape.iter().product::<usize>() * item, "{name}: the data fills the shape");
    Array { name: name.to_string(), descr, shape, data }
}
