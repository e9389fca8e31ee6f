//! A minimal `.npy` reader: version 1–3 headers, little-endian `f8`/`f4`, C order.

use std::path::Path;

use crate::error::DataError;

/// A 2-D float array read from a `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let start = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[start..].trim_start().strip_prefix(':')?.trim_start();
    if let Some(r) = rest.strip_prefix('(') {
        return r.find(')').map(|end| &r[..end]);
    }
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    Some(rest[..end].trim())
}

/// Parses `.npy` bytes; `path` names the file in errors.
pub fn parse_npy(bytes: &[u8], path: &Path) -> Result<NpyArray, DataError> {
    let bad = |message: String| DataError::Npy { path: path.to_path_buf(), message };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file (bad magic)".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(bad(format!("unsupported .npy version {v}"))),
    };
    let header = bytes
        .get(start..start + header_len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("truncated or non-UTF-8 header".into()))?;
    let descr =
        header_value(header, "descr").ok_or_else(|| bad("header has no descr".into()))?.trim_matches(['\'', '"']);
    let width: usize = match descr {
        "<f8" | "=f8" | "f8" => 8,
        "<f4" | "=f4" | "f4" => 4,
        other => {
            return Err(bad(format!("dtype {other} is not supported (expected little-endian float64 or float32)")));
        }
    };
    if header_value(header, "fortran_order").is_some_and(|v| v.starts_with("True")) {
        return Err(bad("Fortran-ordered arrays are not supported".into()));
    }
    let shape_text = header_value(header, "shape").ok_or_else(|| bad("header has no shape".into()))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad(format!("bad shape ({shape_text})"))))
        .collect::<Result<_, _>>()?;
    let needed = shape
        .iter()
        .try_fold(width, |a, &d| a.checked_mul(d))
        .ok_or_else(|| bad(format!("shape ({shape_text}) is larger than any file (its size overflows)")))?;
    let body = &bytes[start + header_len..];
    if body.len() != needed {
        return Err(bad(format!("shape ({shape_text}) needs {needed} bytes of data, the file has {}", body.len())));
    }
    let data = if width == 8 {
        body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()
    } else {
        body.chunks_exact(4).map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap_or([0; 4])))).collect()
    };
    Ok(NpyArray { shape, data })
}

/// Reads a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray, DataError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DataError::NotFound { path: path.to_path_buf() });
        }
        Err(source) => return Err(DataError::Io { path: path.to_path_buf(), source }),
    };
    parse_npy(&bytes, path)
}

/// Writes a C-order little-endian float64 `.npy` (for tests and tools).
pub fn npy_bytes(shape: &[usize], data: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let shape_text = if dims.len() == 1 { format!("{},", dims[0]) } else { dims.join(", ") };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({shape_text}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let p = Path::new("t.npy");
        let bytes = npy_bytes(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        let a = parse_npy(&bytes, p).expect("parse");
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data[5], 6.5);
        assert!(parse_npy(&bytes[..bytes.len() - 3], p).expect_err("short").to_string().contains("needs 48 bytes"));
        assert!(parse_npy(b"PK\x03\x04 zip file", p).expect_err("magic").to_string().contains("bad magic"));
        let mut i8 = bytes.clone();
        let at = i8.windows(3).position(|w| w == b"<f8").expect("descr");
        i8[at + 1] = b'i';
        assert!(parse_npy(&i8, p).expect_err("dtype").to_string().contains("<i8"));
    }

    #[test]
    fn a_shape_whose_size_overflows_is_refused_not_wrapped() {
        let p = Path::new("big.npy");
        // 2^61 · 8 bytes wraps to 0 in 64 bits: an empty body would match a wrapped size.
        for shape in [vec![1usize << 61], vec![1 << 61, 17], vec![usize::MAX, 2]] {
            let mut bytes = npy_bytes(&shape, &[]);
            let e = parse_npy(&bytes, p).expect_err("overflow").to_string();
            assert!(e.contains("overflows") && e.contains("big.npy"), "{shape:?}: {e}");
            bytes.extend_from_slice(&[0; 16]);
            assert!(parse_npy(&bytes, p).is_err());
        }
    }
}
