//! The NumPy `.npy` format (versions 1 to 3): a magic string, a Python-dict
//! header (`descr`, `fortran_order`, `shape`) and the raw elements.

use super::{Elements, RawArray};

/// Why bytes are not a valid `.npy` array; the caller adds file and array names.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct NpyError(pub String);

fn err<T>(msg: impl Into<String>) -> Result<T, NpyError> {
    Err(NpyError(msg.into()))
}

const MAGIC: &[u8] = b"\x93NUMPY";

/// A value in the header dictionary.
#[derive(Debug, Clone, PartialEq)]
enum HeaderValue {
    Str(String),
    Bool(bool),
    Tuple(Vec<u64>),
}

/// Parses the Python-literal header dict, e.g.
/// `{'descr': '<f4', 'fortran_order': False, 'shape': (3, 2), }`.
fn parse_header(text: &str) -> Result<Vec<(String, HeaderValue)>, NpyError> {
    let mut chars = text.trim().chars().peekable();
    let mut out = Vec::new();
    let skip_ws = |c: &mut std::iter::Peekable<std::str::Chars>| {
        while c.peek().is_some_and(|ch| ch.is_whitespace()) {
            c.next();
        }
    };
    fn string(c: &mut std::iter::Peekable<std::str::Chars>) -> Result<String, NpyError> {
        let quote = match c.next() {
            Some(q @ ('\'' | '"')) => q,
            other => return err(format!("expected a quoted string, found {other:?}")),
        };
        let mut s = String::new();
        loop {
            match c.next() {
                Some(ch) if ch == quote => return Ok(s),
                Some(ch) => s.push(ch),
                None => return err("unterminated string in header"),
            }
        }
    }
    if chars.next() != Some('{') {
        return err("header does not start with '{'");
    }
    loop {
        skip_ws(&mut chars);
        if chars.peek() == Some(&'}') {
            chars.next();
            break;
        }
        let key = string(&mut chars)?;
        skip_ws(&mut chars);
        if chars.next() != Some(':') {
            return err(format!("expected ':' after key '{key}'"));
        }
        skip_ws(&mut chars);
        let value = match chars.peek() {
            Some('\'' | '"') => HeaderValue::Str(string(&mut chars)?),
            Some('(') => {
                chars.next();
                let mut dims = Vec::new();
                let mut current = String::new();
                loop {
                    match chars.next() {
                        Some(ch) if ch.is_ascii_digit() => current.push(ch),
                        Some(ch) if ch == ',' || ch == ')' || ch.is_whitespace() => {
                            if !current.is_empty() {
                                let dim = current.parse::<u64>().map_err(|_| {
                                    NpyError(format!("shape entry {current} is too large"))
                                })?;
                                dims.push(dim);
                                current.clear();
                            }
                            if ch == ')' {
                                break;
                            }
                        }
                        Some('L') => {} // Python 2 long suffix
                        other => return err(format!("unexpected {other:?} in shape")),
                    }
                }
                HeaderValue::Tuple(dims)
            }
            _ => {
                let mut word = String::new();
                while let Some(&ch) = chars.peek().filter(|c| c.is_ascii_alphabetic()) {
                    word.push(ch);
                    chars.next();
                }
                match word.as_str() {
                    "True" => HeaderValue::Bool(true),
                    "False" => HeaderValue::Bool(false),
                    _ => return err(format!("unexpected value '{word}' for key '{key}'")),
                }
            }
        };
        out.push((key, value));
        skip_ws(&mut chars);
        match chars.peek() {
            Some(',') => {
                chars.next();
            }
            Some('}') => {}
            other => return err(format!("expected ',' or '}}' in header, found {other:?}")),
        }
    }
    Ok(out)
}

/// Element type and byte order parsed from a `descr` such as `<f4`.
#[derive(Debug, Clone, Copy)]
struct Descr {
    kind: char,
    size: usize,
    big_endian: bool,
}

fn parse_descr(descr: &str) -> Result<Descr, NpyError> {
    let mut chars = descr.chars();
    let (order, rest) = match chars.next() {
        Some(c @ ('<' | '>' | '|' | '=')) => (c, chars.as_str()),
        _ => ('=', descr),
    };
    let mut rest_chars = rest.chars();
    let kind = rest_chars
        .next()
        .ok_or_else(|| NpyError(format!("empty dtype '{descr}'")))?;
    let size: usize = rest_chars.as_str().parse().map_err(|_| {
        NpyError(format!(
            "unsupported dtype '{descr}' (expected e.g. '<f4' or '<u4')"
        ))
    })?;
    let supported = matches!((kind, size), ('f', 4 | 8) | ('i' | 'u', 1 | 2 | 4 | 8));
    if !supported {
        return err(format!(
            "unsupported dtype '{descr}' (expected a float32/float64 or integer array)"
        ));
    }
    Ok(Descr {
        kind,
        size,
        big_endian: order == '>',
    })
}

/// A human name for a dtype, as NumPy spells it.
fn dtype_name(d: Descr) -> String {
    match d.kind {
        'f' => format!("float{}", d.size * 8),
        'i' => format!("int{}", d.size * 8),
        _ => format!("uint{}", d.size * 8),
    }
}

/// Longest `.npy` header accepted (NumPy writes well under 1 KiB).
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// Where the data of a `.npy` file starts, from its first 12 bytes (fewer
/// for a version 1 file): magic, version and header length.
pub fn header_end(prefix: &[u8]) -> Result<usize, NpyError> {
    if prefix.len() < 10 || &prefix[..6] != MAGIC {
        return err("not a .npy array (bad magic)");
    }
    let (header_len, header_start) = match prefix[6] {
        1 => (u16::from_le_bytes([prefix[8], prefix[9]]) as usize, 10usize),
        2 | 3 => {
            if prefix.len() < 12 {
                return err("truncated .npy header");
            }
            (
                u32::from_le_bytes([prefix[8], prefix[9], prefix[10], prefix[11]]) as usize,
                12,
            )
        }
        v => return err(format!("unsupported .npy version {v}")),
    };
    if header_len > MAX_HEADER_BYTES {
        return err(format!(
            "header of {header_len} bytes; at most {MAX_HEADER_BYTES}"
        ));
    }
    Ok(header_start + header_len)
}

/// What a `.npy` header declares.
struct Meta {
    descr: Descr,
    fortran: bool,
    shape: Vec<usize>,
    data_start: usize,
    /// Bytes of data the shape and dtype imply.
    data_len: usize,
}

fn parse_meta(bytes: &[u8]) -> Result<Meta, NpyError> {
    let data_start = header_end(bytes)?;
    let header_start = if bytes[6] == 1 { 10 } else { 12 };
    if data_start > bytes.len() {
        return err("truncated .npy header");
    }
    let header = std::str::from_utf8(&bytes[header_start..data_start])
        .map_err(|_| NpyError("header is not UTF-8".into()))?;
    let mut descr = None;
    let mut fortran = false;
    let mut shape = None;
    for (key, value) in parse_header(header)? {
        match (key.as_str(), value) {
            ("descr", HeaderValue::Str(s)) => descr = Some(parse_descr(&s)?),
            ("fortran_order", HeaderValue::Bool(b)) => fortran = b,
            ("shape", HeaderValue::Tuple(t)) => shape = Some(t),
            (k, v) => return err(format!("unexpected header entry '{k}': {v:?}")),
        }
    }
    let descr = descr.ok_or_else(|| NpyError("header has no 'descr'".into()))?;
    let shape: Vec<usize> = shape
        .ok_or_else(|| NpyError("header has no 'shape'".into()))?
        .into_iter()
        .map(|d| usize::try_from(d).map_err(|_| NpyError("shape too large".into())))
        .collect::<Result<_, _>>()?;
    let data_len = shape
        .iter()
        .try_fold(descr.size, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| NpyError("shape too large".into()))?;
    Ok(Meta {
        descr,
        fortran,
        shape,
        data_start,
        data_len,
    })
}

/// The number of data bytes a `.npy` header (all of it, see
/// [`header_end`]) declares: what a reader may inflate, and no more.
pub fn declared_data_len(header: &[u8]) -> Result<usize, NpyError> {
    parse_meta(header).map(|m| m.data_len)
}

/// Parses a whole `.npy` file.
pub fn parse(bytes: &[u8]) -> Result<RawArray, NpyError> {
    let Meta {
        descr,
        fortran,
        shape,
        data_start,
        data_len: expected,
    } = parse_meta(bytes)?;
    let data = &bytes[data_start..];
    if data.len() != expected {
        return err(format!(
            "data has {} bytes, expected {expected} for shape {shape:?} of {} (truncated or corrupt)",
            data.len(),
            dtype_name(descr)
        ));
    }
    let mut elements = decode(data, descr);
    if fortran && shape.len() > 1 {
        elements = fortran_to_c(elements, &shape);
    }
    Ok(RawArray {
        shape,
        dtype: dtype_name(descr),
        elements,
    })
}

fn decode(data: &[u8], d: Descr) -> Elements {
    macro_rules! read {
        ($t:ty, $n:expr) => {
            data.chunks_exact($n).map(|c| {
                let arr: [u8; $n] = c.try_into().expect("chunk has the element size");
                if d.big_endian {
                    <$t>::from_be_bytes(arr)
                } else {
                    <$t>::from_le_bytes(arr)
                }
            })
        };
    }
    match (d.kind, d.size) {
        ('f', 4) => Elements::F32(read!(f32, 4).collect()),
        ('f', _) => Elements::F64(read!(f64, 8).collect()),
        ('i', 1) => Elements::Int(read!(i8, 1).map(i64::from).collect()),
        ('i', 2) => Elements::Int(read!(i16, 2).map(i64::from).collect()),
        ('i', 4) => Elements::Int(read!(i32, 4).map(i64::from).collect()),
        ('i', _) => Elements::Int(read!(i64, 8).collect()),
        (_, 1) => Elements::UInt(read!(u8, 1).map(u64::from).collect()),
        (_, 2) => Elements::UInt(read!(u16, 2).map(u64::from).collect()),
        (_, 4) => Elements::UInt(read!(u32, 4).map(u64::from).collect()),
        (_, _) => Elements::UInt(read!(u64, 8).collect()),
    }
}

/// Reorders column-major elements into row-major order.
fn fortran_to_c(elements: Elements, shape: &[usize]) -> Elements {
    fn reorder<T: Copy>(v: Vec<T>, shape: &[usize]) -> Vec<T> {
        let n = v.len();
        let mut out = Vec::with_capacity(n);
        let mut index = vec![0usize; shape.len()];
        for _ in 0..n {
            // Column-major offset of the current row-major multi-index.
            let mut offset = 0;
            let mut stride = 1;
            for (i, &dim) in index.iter().zip(shape) {
                offset += i * stride;
                stride *= dim;
            }
            out.push(v[offset]);
            for axis in (0..shape.len()).rev() {
                index[axis] += 1;
                if index[axis] < shape[axis] {
                    break;
                }
                index[axis] = 0;
            }
        }
        out
    }
    match elements {
        Elements::F32(v) => Elements::F32(reorder(v, shape)),
        Elements::F64(v) => Elements::F64(reorder(v, shape)),
        Elements::Int(v) => Elements::Int(reorder(v, shape)),
        Elements::UInt(v) => Elements::UInt(reorder(v, shape)),
    }
}

/// Element types that [`write()`] can store.
pub trait NpyElement: Copy {
    const DESCR: &'static str;
    fn put(self, out: &mut Vec<u8>);
}
impl NpyElement for f32 {
    const DESCR: &'static str = "<f4";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}
impl NpyElement for f64 {
    const DESCR: &'static str = "<f8";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}
impl NpyElement for u32 {
    const DESCR: &'static str = "<u4";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}
impl NpyElement for u8 {
    const DESCR: &'static str = "|u1";
    fn put(self, out: &mut Vec<u8>) {
        out.push(self);
    }
}

/// Serialises a row-major array as `.npy` version 1.0.
pub fn write<T: NpyElement>(shape: &[usize], data: &[T]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape_text}, }}",
        T::DESCR
    );
    // Pad so that the data starts at a multiple of 64 bytes, ending in '\n'.
    let unpadded = MAGIC.len() + 4 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 8);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for &x in data {
        x.put(&mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let bytes = write(&[2, 3], &[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(
            (MAGIC.len() + 4 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize) % 64,
            0
        );
        let a = parse(&bytes).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(
            a.elements,
            Elements::F32(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
        );
    }

    #[test]
    fn fortran_order_is_transposed() {
        let mut bytes = write(&[2, 3], &[1u32, 4, 2, 5, 3, 6]);
        let pos = bytes.windows(5).position(|w| w == b"False").unwrap();
        bytes.splice(pos..pos + 5, b"True ".iter().copied());
        let a = parse(&bytes).unwrap();
        assert_eq!(a.elements, Elements::UInt(vec![1, 2, 3, 4, 5, 6]));
    }

    #[test]
    fn truncated_data_is_an_error() {
        let bytes = write(&[4], &[1.0f32; 4]);
        assert!(parse(&bytes[..bytes.len() - 1])
            .unwrap_err()
            .0
            .contains("truncated"));
        assert!(parse(&bytes[..5]).is_err());
    }

    #[test]
    fn big_endian_and_ints() {
        let header = "{'descr': '>i2', 'fortran_order': False, 'shape': (2,), }";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(&[0xff, 0xfe, 0x00, 0x07]);
        assert_eq!(parse(&bytes).unwrap().elements, Elements::Int(vec![-2, 7]));
    }
}
