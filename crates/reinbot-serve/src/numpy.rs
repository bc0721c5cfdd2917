//! openpi-client's msgpack-numpy: an array is a map with *binary* keys `__ndarray__`, `data`,
//! `dtype` (numpy's dtype string, e.g. `<f4`, `|u1`) and `shape`; a numpy scalar is a map
//! with `__npgeneric__`, `data` and `dtype`.

use rmpv::Value;

/// A decoded array, its values widened to f32.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub dtype: String,
    pub values: Vec<f32>,
}

fn key<'a>(map: &'a [(Value, Value)], name: &str) -> Option<&'a Value> {
    map.iter().find_map(|(k, v)| {
        let matches = match k {
            Value::Binary(b) => b.as_slice() == name.as_bytes(),
            Value::String(s) => s.as_str() == Some(name),
            _ => false,
        };
        matches.then_some(v)
    })
}

/// Looks a field up in a msgpack map by its text key (openpi sends str keys for fields).
pub fn field<'a>(v: &'a Value, name: &str) -> Option<&'a Value> {
    match v {
        Value::Map(m) => key(m, name),
        _ => None,
    }
}

/// `v` as an array, or why not (naming `what`).
pub fn decode_array(v: &Value, what: &str) -> Result<Array, String> {
    let Value::Map(m) = v else {
        return Err(format!(
            "`{what}` is not a numpy array (msgpack map with __ndarray__)"
        ));
    };
    if key(m, "__ndarray__").is_none() {
        return Err(format!("`{what}` is a map without __ndarray__"));
    }
    let data = match key(m, "data") {
        Some(Value::Binary(b)) => b.as_slice(),
        _ => return Err(format!("`{what}`: `data` must be bytes")),
    };
    let dtype = match key(m, "dtype") {
        Some(Value::String(s)) => s.as_str().unwrap_or("").to_string(),
        Some(Value::Binary(b)) => String::from_utf8_lossy(b).into_owned(),
        _ => return Err(format!("`{what}`: `dtype` must be a string")),
    };
    let shape: Vec<usize> = match key(m, "shape") {
        Some(Value::Array(a)) => a
            .iter()
            .map(|d| {
                d.as_u64()
                    .map(|x| x as usize)
                    .ok_or_else(|| format!("`{what}`: shape entries must be non-negative integers"))
            })
            .collect::<Result<_, _>>()?,
        _ => return Err(format!("`{what}`: `shape` must be a list")),
    };
    let count: usize = shape.iter().product();
    let width = match dtype.trim_start_matches(['<', '|', '=']) {
        "f4" | "i4" | "u4" => 4,
        "f8" | "i8" | "u8" => 8,
        "u1" | "i1" | "b1" => 1,
        "f2" | "i2" | "u2" => 2,
        _ => {
            return Err(format!(
                "`{what}`: dtype `{dtype}` is not supported (expected a little-endian int, uint or float)"
            ));
        }
    };
    if dtype.starts_with('>') {
        return Err(format!(
            "`{what}`: big-endian dtype `{dtype}` is not supported"
        ));
    }
    if data.len() != count * width {
        return Err(format!(
            "`{what}`: {} bytes of data for shape {shape:?} of {dtype}",
            data.len()
        ));
    }
    let kind = dtype.trim_start_matches(['<', '|', '=']);
    let values: Vec<f32> = data
        .chunks_exact(width)
        .map(|b| match kind {
            "f4" => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            "f8" => f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32,
            "i4" => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            "u4" => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            "i8" => i64::from_le_bytes(b.try_into().expect("8 bytes")) as f32,
            "u8" => u64::from_le_bytes(b.try_into().expect("8 bytes")) as f32,
            "u1" | "b1" => b[0] as f32,
            "i1" => b[0] as i8 as f32,
            "i2" => i16::from_le_bytes([b[0], b[1]]) as f32,
            "u2" => u16::from_le_bytes([b[0], b[1]]) as f32,
            _ => half_to_f32(u16::from_le_bytes([b[0], b[1]])),
        })
        .collect();
    Ok(Array {
        shape,
        dtype,
        values,
    })
}

fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = ((h >> 10) & 0x1f) as i32;
    let frac = (h & 0x3ff) as f32;
    match exp {
        0 => sign * frac * 2f32.powi(-24),
        31 => {
            if frac == 0.0 {
                sign * f32::INFINITY
            } else {
                f32::NAN
            }
        }
        e => sign * (1.0 + frac / 1024.0) * 2f32.powi(e - 15),
    }
}

/// An f32 array as openpi-client packs it.
pub fn encode_f32(values: &[f32], shape: &[usize]) -> Value {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    Value::Map(vec![
        (Value::Binary(b"__ndarray__".to_vec()), Value::Boolean(true)),
        (Value::Binary(b"data".to_vec()), Value::Binary(bytes)),
        (
            Value::Binary(b"dtype".to_vec()),
            Value::String("<f4".into()),
        ),
        (
            Value::Binary(b"shape".to_vec()),
            Value::Array(shape.iter().map(|&d| Value::from(d as u64)).collect()),
        ),
    ])
}

/// A u8 array (images) as openpi-client packs it.
pub fn encode_u8(values: &[u8], shape: &[usize]) -> Value {
    Value::Map(vec![
        (Value::Binary(b"__ndarray__".to_vec()), Value::Boolean(true)),
        (
            Value::Binary(b"data".to_vec()),
            Value::Binary(values.to_vec()),
        ),
        (
            Value::Binary(b"dtype".to_vec()),
            Value::String("|u1".into()),
        ),
        (
            Value::Binary(b"shape".to_vec()),
            Value::Array(shape.iter().map(|&d| Value::from(d as u64)).collect()),
        ),
    ])
}

pub fn pack(v: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    rmpv::encode::write_value(&mut out, v).expect("writing to a Vec cannot fail");
    out
}

pub fn unpack(bytes: &[u8]) -> Result<Value, String> {
    let mut r = bytes;
    let v = rmpv::decode::read_value(&mut r).map_err(|e| format!("not a msgpack message: {e}"))?;
    if !r.is_empty() {
        return Err(format!(
            "{} trailing bytes after the msgpack message",
            r.len()
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_and_bad_ones_are_named() {
        let v = encode_f32(&[1.0, -2.5, 3.0, 4.0], &[2, 2]);
        let a = decode_array(&unpack(&pack(&v)).unwrap(), "x").unwrap();
        assert_eq!(a.shape, vec![2, 2]);
        assert_eq!(a.values, vec![1.0, -2.5, 3.0, 4.0]);
        let img = decode_array(&encode_u8(&[0, 128, 255], &[1, 1, 3]), "img").unwrap();
        assert_eq!(img.values, vec![0.0, 128.0, 255.0]);
        let mut bad = encode_f32(&[1.0], &[1]);
        if let Value::Map(m) = &mut bad {
            m[2].1 = Value::String("<c8".into());
        }
        assert!(decode_array(&bad, "state").unwrap_err().contains("state"));
        assert!(
            decode_array(&encode_f32(&[1.0], &[2]), "s")
                .unwrap_err()
                .contains("bytes")
        );
        assert!(unpack(b"\xc1garbage").is_err());
        assert!((half_to_f32(0x3c00) - 1.0).abs() < 1e-6);
    }
}
