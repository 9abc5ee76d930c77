//! Thin HDF5 access through `hdf5-metno`: open a file with a clear error, and
//! read one dataset into a [`RawArray`] without silent type conversion.

use super::{Elements, RawArray, ReadError};
use hdf5::types::{FloatSize, IntSize, TypeDescriptor};
use std::path::Path;

/// The 8-byte HDF5 signature (at offset 0 in files written by h5py / this crate).
pub const SIGNATURE: &[u8] = b"\x89HDF\r\n\x1a\n";

/// Opens an HDF5 file for reading.
pub fn open(path: &Path) -> Result<hdf5::File, ReadError> {
    let metadata = std::fs::metadata(path).map_err(|error| ReadError::Io {
        path: path.into(),
        error,
    })?;
    if metadata.is_dir() {
        return Err(ReadError::Format {
            path: path.into(),
            expected: "an HDF5 file".into(),
            detail: "it is a directory".into(),
        });
    }
    if !has_signature(path)? {
        return Err(ReadError::Format {
            path: path.into(),
            expected: "an HDF5 file".into(),
            detail: "no HDF5 signature at offset 0, 512, 1024 or 2048".into(),
        });
    }
    hdf5::File::open(path).map_err(|e| ReadError::Hdf5 {
        path: path.into(),
        array: "(file)".into(),
        detail: format!("cannot open: {e}"),
    })
}

/// Whether the HDF5 superblock signature is where the format allows it.
fn has_signature(path: &Path) -> Result<bool, ReadError> {
    use std::io::Read;
    let mut head = Vec::with_capacity(2048 + SIGNATURE.len());
    std::fs::File::open(path)
        .and_then(|f| f.take(2048 + SIGNATURE.len() as u64).read_to_end(&mut head))
        .map_err(|error| ReadError::Io {
            path: path.into(),
            error,
        })?;
    Ok([0usize, 512, 1024, 2048]
        .iter()
        .any(|&o| head.get(o..o + SIGNATURE.len()) == Some(SIGNATURE)))
}

/// Whether `file` has a dataset called `name` at its root.
pub fn has(file: &hdf5::File, name: &str) -> bool {
    file.link_exists(name) && file.dataset(name).is_ok()
}

/// Most bytes one array may declare (16 GiB): a FROG recording's `scans`
/// array is a few GB.
pub const MAX_ARRAY_BYTES: u64 = 16 << 30;

/// Declared bytes beyond which the stored bytes must account for them.
const SMALL_ARRAY_BYTES: u64 = 1 << 20;

/// Deflate cannot compress more than about 1032:1; an array declaring far
/// more than its stored bytes allow was never written, and reading it would
/// allocate its whole declared size for fill values.
const MAX_COMPRESSION_RATIO: u64 = 1100;

/// Rejects, before anything is allocated, an array whose declared size is
/// absurd or not backed by the bytes stored in the file.
fn check_declared_size(
    path: &Path,
    name: &str,
    shape: &[usize],
    element_size: usize,
    stored: u64,
) -> Result<(), ReadError> {
    let declared = shape
        .iter()
        .try_fold(element_size as u64, |acc, &d| acc.checked_mul(d as u64));
    let shape_text = format!("{shape:?}");
    let fail = |detail: String| ReadError::InvalidValue {
        path: path.into(),
        array: name.into(),
        detail,
    };
    match declared {
        None => Err(fail(format!("shape {shape_text} overflows 64 bits; the file is damaged"))),
        Some(bytes) if bytes > MAX_ARRAY_BYTES => Err(fail(format!(
            "shape {shape_text} declares {bytes} bytes; at most {MAX_ARRAY_BYTES} (16 GiB) per array are read"
        ))),
        Some(bytes) if bytes > SMALL_ARRAY_BYTES && bytes / MAX_COMPRESSION_RATIO > stored => Err(fail(format!(
            "shape {shape_text} declares {bytes} bytes but the file stores only {stored} bytes of it: the data were never written (the file is damaged or truncated)"
        ))),
        Some(_) => Ok(()),
    }
}

/// Reads the root dataset `name`; `expected` describes it for the error when absent.
pub fn read(
    file: &hdf5::File,
    path: &Path,
    name: &str,
    expected: &str,
) -> Result<RawArray, ReadError> {
    read_shaped(file, path, name, expected, "", |_| true)
}

/// [`read`], rejecting before anything is read a shape for which `shape_ok`
/// is false (`expected_shape` says what was wanted): a wrong shape never
/// costs the allocation of a whole array.
pub fn read_shaped(
    file: &hdf5::File,
    path: &Path,
    name: &str,
    expected: &str,
    expected_shape: &str,
    shape_ok: impl Fn(&[usize]) -> bool,
) -> Result<RawArray, ReadError> {
    if !has(file, name) {
        return Err(ReadError::MissingArray {
            path: path.into(),
            array: name.into(),
            expected: expected.into(),
        });
    }
    let h5err = |e: hdf5::Error| ReadError::Hdf5 {
        path: path.into(),
        array: name.into(),
        detail: e.to_string(),
    };
    let ds = file.dataset(name).map_err(h5err)?;
    let descriptor =
        ds.dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| ReadError::WrongDtype {
                path: path.into(),
                array: name.into(),
                found: format!("a type this reader does not know ({e})"),
                expected: format!("a numeric array ({expected})"),
            })?;
    let shape = ds.shape();
    if !shape_ok(&shape) {
        return Err(ReadError::WrongShape {
            path: path.into(),
            array: name.into(),
            found: shape,
            expected: expected_shape.into(),
        });
    }
    // Data kept in other files (external storage, virtual datasets) is not
    // this file's: its size says nothing about what a read would pull in.
    let plist = ds.dcpl().map_err(h5err)?;
    if !plist.external().is_empty()
        || plist.layout() == hdf5::plist::dataset_create::Layout::Virtual
    {
        return Err(ReadError::InvalidValue {
            path: path.into(),
            array: name.into(),
            detail: "its data live in other files (external storage or a virtual dataset), which are not read; store the array in the file itself".into(),
        });
    }
    // Integers are widened to 64 bits in memory: count what that costs too.
    let in_memory = match descriptor {
        TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_) => 8,
        _ => descriptor.size(),
    };
    check_declared_size(path, name, &shape, descriptor.size(), ds.storage_size())?;
    check_declared_size(path, name, &shape, in_memory, u64::MAX)?;
    // Read as the stored class and size (chosen from the descriptor below),
    // converting only what is exact: nothing ("no-op"), a hard-coded path,
    // or a byte swap (HDF5 routes big-endian IEEE through its "soft"
    // converter). A soft conversion of a same-order type means a custom bit
    // layout (1e-60 would become 0), so such a type is refused.
    let stored = ds.dtype().map_err(h5err)?;
    let exact = |native: hdf5::Result<hdf5::Datatype>| -> Result<(), ReadError> {
        let native = native.map_err(h5err)?;
        let byte_swap = stored.byte_order() != native.byte_order()
            && stored.byte_order() == hdf5::datatype::ByteOrder::BigEndian;
        match stored.conv_path(&native) {
            Some(hdf5::Conversion::NoOp) | Some(hdf5::Conversion::Hard) => Ok(()),
            Some(hdf5::Conversion::Soft) if byte_swap => Ok(()),
            _ => Err(ReadError::WrongDtype {
                path: path.into(),
                array: name.into(),
                found: format!(
                    "{descriptor} with a non-standard layout (only a soft conversion exists)"
                ),
                expected: format!("a standard IEEE float or two's-complement integer ({expected})"),
            }),
        }
    };
    let reader = || ds.as_reader();
    macro_rules! ints {
        ($t:ty, $variant:ident, $wide:ty) => {{
            exact(hdf5::Datatype::from_type::<$t>())?;
            Elements::$variant(
                reader()
                    .read_raw::<$t>()
                    .map_err(h5err)?
                    .into_iter()
                    .map(<$wide>::from)
                    .collect(),
            )
        }};
    }
    let (dtype, elements) = match &descriptor {
        TypeDescriptor::Float(FloatSize::U4) => {
            exact(hdf5::Datatype::from_type::<f32>())?;
            (
                "float32",
                Elements::F32(reader().read_raw::<f32>().map_err(h5err)?),
            )
        }
        TypeDescriptor::Float(FloatSize::U8) => {
            exact(hdf5::Datatype::from_type::<f64>())?;
            (
                "float64",
                Elements::F64(reader().read_raw::<f64>().map_err(h5err)?),
            )
        }
        TypeDescriptor::Integer(IntSize::U1) => ("int8", ints!(i8, Int, i64)),
        TypeDescriptor::Integer(IntSize::U2) => ("int16", ints!(i16, Int, i64)),
        TypeDescriptor::Integer(IntSize::U4) => ("int32", ints!(i32, Int, i64)),
        TypeDescriptor::Integer(IntSize::U8) => ("int64", ints!(i64, Int, i64)),
        TypeDescriptor::Unsigned(IntSize::U1) => ("uint8", ints!(u8, UInt, u64)),
        TypeDescriptor::Unsigned(IntSize::U2) => ("uint16", ints!(u16, UInt, u64)),
        TypeDescriptor::Unsigned(IntSize::U4) => ("uint32", ints!(u32, UInt, u64)),
        TypeDescriptor::Unsigned(IntSize::U8) => ("uint64", ints!(u64, UInt, u64)),
        other => {
            return Err(ReadError::WrongDtype {
                path: path.into(),
                array: name.into(),
                found: format!("{other}"),
                expected: format!("a numeric array ({expected})"),
            })
        }
    };
    Ok(RawArray {
        shape,
        dtype: dtype.into(),
        elements,
    })
}
