//! NumPy `.npz` archives: a zip of `.npy` members (stored or deflated).

use super::{npy, RawArray, ReadError};
use std::collections::BTreeMap;
use std::io::{Cursor, Read, Write};
use std::path::Path;

/// Reads every `.npy` member of an `.npz` file, keyed by array name.
///
/// `wanted` limits which members are decoded (others are skipped unread).
pub fn read(
    path: &Path,
    bytes: &[u8],
    wanted: &[&str],
) -> Result<BTreeMap<String, RawArray>, ReadError> {
    let format = |detail: String| ReadError::Format {
        path: path.into(),
        expected: "a valid .npz archive".into(),
        detail,
    };
    let mut archive =
        zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| format(e.to_string()))?;
    let mut out = BTreeMap::new();
    for i in 0..archive.len() {
        let mut member = archive.by_index(i).map_err(|e| format(e.to_string()))?;
        let name = member
            .name()
            .map_err(|e| format(e.to_string()))?
            .trim_end_matches(".npy")
            .to_string();
        if !wanted.contains(&name.as_str()) {
            continue;
        }
        let invalid = |detail: String| ReadError::InvalidValue {
            path: path.into(),
            array: name.clone(),
            detail,
        };
        let read_err = |e: std::io::Error| format(format!("member `{name}`: {e}"));
        // Inflate only what the npy header implies (a zip bomb stops there):
        // the header first, then its declared data plus one byte, whose
        // presence means the member is longer than its header says.
        // The directory's compressed size is the file's word, not a fact: no
        // member holds more bytes than the archive.
        let compressed = member.compressed_size().min(bytes.len() as u64);
        let mut data = Vec::new();
        (&mut member)
            .take(12)
            .read_to_end(&mut data)
            .map_err(read_err)?;
        let header_end = npy::header_end(&data).map_err(|e| invalid(e.0))?;
        (&mut member)
            .take(header_end.saturating_sub(data.len()) as u64)
            .read_to_end(&mut data)
            .map_err(read_err)?;
        let expected = npy::declared_data_len(&data).map_err(|e| invalid(e.0))?;
        // Deflate compresses at most about 1032:1; a shape beyond that
        // cannot be in the archive, so nothing is allocated for it.
        let possible = compressed.saturating_mul(1100).saturating_add(1 << 16);
        if expected as u64 > possible {
            return Err(invalid(format!(
                "header declares {expected} bytes of data but the member has {compressed} compressed bytes; the archive is damaged"
            )));
        }
        data.reserve((expected + 1).min(possible as usize));
        (&mut member)
            .take(expected as u64 + 1)
            .read_to_end(&mut data)
            .map_err(read_err)?;
        let array = npy::parse(&data).map_err(|e| invalid(e.0))?;
        out.insert(name, array);
    }
    Ok(out)
}

/// An array to store in an `.npz` archive.
pub enum NpzMember<'a> {
    F32(&'a [usize], &'a [f32]),
    F64(&'a [usize], &'a [f64]),
    U32(&'a [usize], &'a [u32]),
    U8(&'a [usize], &'a [u8]),
}

/// Serialises named arrays as an uncompressed `.npz` archive.
pub fn write(members: &[(&str, NpzMember)]) -> Vec<u8> {
    let mut writer = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .large_file(false);
    for (name, member) in members {
        let bytes = match member {
            NpzMember::F32(s, d) => npy::write(s, d),
            NpzMember::F64(s, d) => npy::write(s, d),
            NpzMember::U32(s, d) => npy::write(s, d),
            NpzMember::U8(s, d) => npy::write(s, d),
        };
        writer
            .start_file(format!("{name}.npy"), options)
            .expect("writing to memory cannot fail");
        writer
            .write_all(&bytes)
            .expect("writing to memory cannot fail");
    }
    writer
        .finish()
        .expect("writing to memory cannot fail")
        .into_inner()
}
