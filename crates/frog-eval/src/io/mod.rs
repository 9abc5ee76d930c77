//! Readers and writers of the file formats `frog` meets: the FROG HDF5
//! dataset, the benchmark's detections (`.npz`, the same arrays in HDF5, a
//! DR-SPAAM directory of KITTI-style text files), and `.npy`/`.npz` output.
//!
//! Every reader validates what it reads (dtype, shape, layout, finiteness) and
//! reports a [`ReadError`] naming the file, the array and what was expected.

mod array;
pub mod dataset;
pub mod detections;
mod error;
mod h5;
pub mod kitti;
pub mod npy;
pub mod npz;

pub use array::{Elements, RawArray};
pub use dataset::{read_dataset, Dataset, DatasetArrays, Split};
pub use detections::{read_detections, DetectionsFile};
pub use error::ReadError;

use std::path::Path;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// then a rename, so that readers never see a half-written file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomically_with(path, |tmp| std::fs::write(tmp, bytes))
}

/// Writes `path` by letting `write` fill a temporary file beside it, then
/// renaming it into place: readers never see a half-written file, and on
/// any error the temporary file is removed and `path` is left as it was.
pub fn write_atomically_with<E: From<std::io::Error>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(E::from));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
