//! NumPy `.npy` / `.npz` reading (what CALVIN ships), including object arrays whose payload
//! is a pickle.

use std::io::Read;
use std::path::Path;

use crate::DataError;
use crate::pickle::{self, Value};

/// A decoded array: numbers as f64 (exact for every dtype CALVIN uses), bytes kept for u8.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    F64(Vec<f64>),
    U8(Vec<u8>),
    /// An object array (its pickle decoded).
    Object(Value),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Npy {
    pub descr: String,
    pub shape: Vec<usize>,
    pub data: NpyData,
}

impl Npy {
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
    pub fn to_f32(&self) -> Vec<f32> {
        match &self.data {
            NpyData::F64(v) => v.iter().map(|x| *x as f32).collect(),
            NpyData::U8(v) => v.iter().map(|x| *x as f32).collect(),
            NpyData::Object(_) => Vec::new(),
        }
    }
}

fn bad(file: &str, message: impl Into<String>) -> DataError {
    DataError::Invalid(format!("{file}: {}", message.into()))
}

fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let i = header.find(&format!("'{key}'"))?;
    let rest = header[i + key.len() + 2..]
        .trim_start()
        .strip_prefix(':')?
        .trim_start();
    Some(rest)
}

/// Parses one `.npy` file's bytes; `file` names it in errors.
pub fn parse(bytes: &[u8], file: &str) -> Result<Npy, DataError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad(file, "not a .npy file (no \\x93NUMPY magic)"));
    }
    let major = bytes[6];
    let (hlen, start) = if major == 1 {
        (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
    } else {
        if bytes.len() < 12 {
            return Err(bad(file, "truncated .npy header"));
        }
        (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        )
    };
    let header = std::str::from_utf8(
        bytes
            .get(start..start + hlen)
            .ok_or_else(|| bad(file, "truncated .npy header"))?,
    )
    .map_err(|_| bad(file, ".npy header is not text"))?;
    let descr = header_value(header, "descr")
        .and_then(|r| r.strip_prefix('\''))
        .and_then(|r| r.split('\'').next())
        .ok_or_else(|| bad(file, "no 'descr' in the .npy header"))?
        .to_string();
    if header_value(header, "fortran_order").is_some_and(|r| r.starts_with("True")) {
        return Err(bad(file, "Fortran-ordered arrays are not supported"));
    }
    let shape_text = header_value(header, "shape")
        .and_then(|r| r.strip_prefix('('))
        .and_then(|r| r.split(')').next())
        .ok_or_else(|| bad(file, "no 'shape' in the .npy header"))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| bad(file, format!("bad shape `{shape_text}`")))
        })
        .collect::<Result<_, _>>()?;
    let payload = &bytes[start + hlen..];
    // A header can claim any shape: its element count is checked against the bytes present
    // before anything is allocated.
    let n = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| {
            bad(
                file,
                format!("shape {shape:?} has more elements than memory"),
            )
        })?;
    let need = |size: usize| -> Result<&[u8], DataError> {
        let bytes = n.checked_mul(size);
        bytes.and_then(|b| payload.get(..b)).ok_or_else(|| {
            bad(
                file,
                format!(
                    "{} bytes of data for shape {shape:?} of {descr}, expected {n} × {size}",
                    payload.len(),
                ),
            )
        })
    };
    let data = match descr.as_str() {
        "|u1" | "<u1" => NpyData::U8(need(1)?.to_vec()),
        "|b1" => NpyData::F64(need(1)?.iter().map(|b| (*b != 0) as u8 as f64).collect()),
        "<f8" => NpyData::F64(
            need(8)?
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .collect(),
        ),
        "<f4" => NpyData::F64(
            need(4)?
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")) as f64)
                .collect(),
        ),
        "<i8" => NpyData::F64(
            need(8)?
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")) as f64)
                .collect(),
        ),
        "<i4" => NpyData::F64(
            need(4)?
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes")) as f64)
                .collect(),
        ),
        "|O" | "<O" => NpyData::Object(
            pickle::load(payload).map_err(|e| bad(file, format!("object array pickle: {e}")))?,
        ),
        other => {
            return Err(bad(
                file,
                format!("dtype `{other}` is not supported (expected f8, f4, i8, i4, u1, b1 or O)"),
            ));
        }
    };
    Ok(Npy { descr, shape, data })
}

pub fn read(path: &Path) -> Result<Npy, DataError> {
    let bytes = std::fs::read(path).map_err(crate::open_error(path))?;
    parse(&bytes, &path.display().to_string())
}

/// Reads the named arrays of an `.npz` (a zip of `.npy` files).
pub fn read_npz(path: &Path, keys: &[&str]) -> Result<Vec<Npy>, DataError> {
    let file = std::fs::File::open(path).map_err(crate::open_error(path))?;
    parse_npz(file, &path.display().to_string(), keys)
}

/// The largest `.npy` member of an `.npz` that is decompressed (a zip bomb stops here).
pub const NPZ_MEMBER_LIMIT: u64 = 256 << 20;

/// [`read_npz`] on any seekable reader; `name` names it in errors.
pub fn parse_npz<R: Read + std::io::Seek>(
    reader: R,
    name: &str,
    keys: &[&str],
) -> Result<Vec<Npy>, DataError> {
    let mut zip =
        zip::ZipArchive::new(reader).map_err(|e| bad(name, format!("not an .npz archive: {e}")))?;
    keys.iter()
        .map(|k| {
            let entry = zip
                .by_name(&format!("{k}.npy"))
                .map_err(|_| DataError::Missing {
                    file: name.to_string(),
                    what: format!("array `{k}`"),
                })?;
            let mut bytes = Vec::new();
            entry
                .take(NPZ_MEMBER_LIMIT + 1)
                .read_to_end(&mut bytes)
                .map_err(|e| DataError::Io {
                    path: name.to_string(),
                    source: e,
                })?;
            if bytes.len() as u64 > NPZ_MEMBER_LIMIT {
                return Err(bad(
                    name,
                    format!("`{k}.npy` decompresses to more than {NPZ_MEMBER_LIMIT} bytes"),
                ));
            }
            parse(&bytes, &format!("{name}:{k}"))
        })
        .collect()
}

/// Writes one `.npy` (version 1) of little-endian f64 or u8 data; used to build fixtures.
pub fn to_bytes(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let shape_s = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy_with_header(header: &str, payload: &[u8]) -> Vec<u8> {
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        out.extend(payload);
        out
    }

    #[test]
    fn a_shape_larger_than_memory_is_an_error_before_anything_is_allocated() {
        // 2^32 · 2^32 · 2^32 elements wrap to 0 in a plain product, so an unchecked reader
        // would accept an empty payload for it.
        let huge = "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296, 4294967296), }";
        let e = parse(&npy_with_header(huge, &[]), "huge.npy")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("huge.npy") && e.contains("more elements than memory"),
            "{e}"
        );
        // An element count that fits but whose byte count does not.
        let wide = format!("{{'descr': '<f8', 'shape': ({}, ), }}", usize::MAX / 4);
        let e = parse(&npy_with_header(&wide, &[0; 16]), "wide.npy")
            .unwrap_err()
            .to_string();
        assert!(e.contains("16 bytes of data"), "{e}");
        let ok = "{'descr': '<f8', 'shape': (2, ), }";
        let arr = parse(&npy_with_header(ok, &[0; 16]), "ok.npy").unwrap();
        assert_eq!(arr.shape, vec![2]);
    }
}
