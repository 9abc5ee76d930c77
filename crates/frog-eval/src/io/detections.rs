//! Detections in the benchmark layout (SPEC section 3): `people` (M, 3) rows
//! `score, x, y` with per-scan `idxs`/`nums`, in `.npz` or HDF5, or a DR-SPAAM
//! directory of KITTI files.

use super::{h5, kitti, npz, RawArray, ReadError};
use frog_core::{Detection, PerScan};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Detections of one model, read from one file or directory.
#[derive(Debug, Clone)]
pub struct DetectionsFile {
    pub path: PathBuf,
    pub detections: PerScan<Detection>,
}

/// Accepted spellings of each array: the benchmark's `.npz` names first, then
/// its README's names.
const PEOPLE: [&str; 2] = ["people", "circles"];
const IDXS: [&str; 2] = ["idxs", "circle_idx"];
const NUMS: [&str; 2] = ["nums", "circle_num"];

/// Reads detections from a `.npz` file, an HDF5 file or a KITTI directory.
pub fn read_detections(path: &Path) -> Result<DetectionsFile, ReadError> {
    let meta = std::fs::metadata(path).map_err(|error| ReadError::Io {
        path: path.into(),
        error,
    })?;
    let detections = if meta.is_dir() {
        kitti::read_dir(path)?
    } else {
        // Only regular files: `/dev/zero` or a FIFO would be read forever.
        if !meta.is_file() {
            return Err(ReadError::Format {
                path: path.into(),
                expected: "a detections file (.npz, HDF5) or a DR-SPAAM directory".into(),
                detail: "it is not a regular file".into(),
            });
        }
        // The signature first, so a large file of another kind is not loaded.
        let mut head = [0u8; 8];
        let head_len = {
            use std::io::Read;
            let mut f = std::fs::File::open(path).map_err(|error| ReadError::Io {
                path: path.into(),
                error,
            })?;
            f.read(&mut head).map_err(|error| ReadError::Io {
                path: path.into(),
                error,
            })?
        };
        let head = &head[..head_len];
        if !(head.starts_with(b"PK") || head.starts_with(h5::SIGNATURE)) {
            return Err(ReadError::Format {
                path: path.into(),
                expected: "a detections file (.npz, HDF5) or a DR-SPAAM directory".into(),
                detail: "unrecognised file signature".into(),
            });
        }
        let arrays = if head.starts_with(b"PK") {
            let bytes = std::fs::read(path).map_err(|error| ReadError::Io {
                path: path.into(),
                error,
            })?;
            let wanted: Vec<&str> = PEOPLE.iter().chain(&IDXS).chain(&NUMS).copied().collect();
            npz::read(path, &bytes, &wanted)?
        } else if head.starts_with(h5::SIGNATURE) {
            read_h5_arrays(path)?
        } else {
            return Err(ReadError::Format {
                path: path.into(),
                expected: "a detections file (.npz, HDF5) or a DR-SPAAM directory".into(),
                detail: "unrecognised file signature".into(),
            });
        };
        from_arrays(path, arrays)?
    };
    Ok(DetectionsFile {
        path: path.into(),
        detections,
    })
}

fn read_h5_arrays(path: &Path) -> Result<BTreeMap<String, RawArray>, ReadError> {
    let file = h5::open(path)?;
    let mut out = BTreeMap::new();
    for name in PEOPLE.iter().chain(&IDXS).chain(&NUMS) {
        if h5::has(&file, name) {
            out.insert(name.to_string(), h5::read(&file, path, name, "")?);
        }
    }
    Ok(out)
}

fn take(
    path: &Path,
    arrays: &mut BTreeMap<String, RawArray>,
    names: [&str; 2],
    expected: &str,
) -> Result<(String, RawArray), ReadError> {
    // Both spellings are accepted (SPEC 3); when a file has both (say a
    // dataset file that also holds detections), the benchmark's names win.
    for name in names {
        if let Some(a) = arrays.remove(name) {
            return Ok((name.to_string(), a));
        }
    }
    Err(ReadError::MissingArray {
        path: path.into(),
        array: names.join("` or `"),
        expected: expected.into(),
    })
}

/// Validates the three benchmark arrays and builds per-scan detections.
pub fn from_arrays(
    path: &Path,
    mut arrays: BTreeMap<String, RawArray>,
) -> Result<PerScan<Detection>, ReadError> {
    let (people_name, people) = take(path, &mut arrays, PEOPLE, "float32 (M, 3) rows score, x, y")?;
    let (idx_name, idx) = take(path, &mut arrays, IDXS, "uint32 (N,) first row per scan")?;
    let (num_name, num) = take(path, &mut arrays, NUMS, "uint32 (N,) rows per scan")?;
    let shape_ok = match people.shape.as_slice() {
        [_, 3] => true,
        [n] => n % 3 == 0,
        _ => false,
    };
    if !shape_ok {
        return Err(ReadError::WrongShape {
            path: path.into(),
            array: people_name,
            found: people.shape.clone(),
            expected: "(M, 3) or a flat (3M,) of rows score, x, y".into(),
        });
    }
    let values = people.into_f32(path, &people_name)?;
    let detections =
        frog_core::scans::detections_from_rows(&values).map_err(|e| ReadError::InvalidValue {
            path: path.into(),
            array: people_name.clone(),
            detail: e.to_string(),
        })?;
    idx.expect_1d(path, &idx_name, None)?;
    num.expect_1d(path, &num_name, Some(idx.shape[0]))?;
    let idx = idx.into_index(path, &idx_name)?;
    let num = num.into_index(path, &num_name)?;
    PerScan::from_idx_num(detections, &idx, &num).map_err(|e| ReadError::InvalidValue {
        path: path.into(),
        array: format!("{idx_name}/{num_name}"),
        detail: e.to_string(),
    })
}
