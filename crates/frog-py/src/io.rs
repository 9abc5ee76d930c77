//! `frog_py.read_dataset`, over `frog_eval::io`.

use crate::arrays;
use frog_eval::io::{dataset::read_dataset_arrays, ReadError};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

fn to_py(e: ReadError) -> PyErr {
    match &e {
        ReadError::Io { error, .. } if error.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        ReadError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// Every array of a FROG dataset file, as stored.
#[pyfunction]
pub fn read_dataset<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let a = py.detach(|| read_dataset_arrays(&path)).map_err(to_py)?;
    let (n, num_beams) = (a.circle_idx.len(), a.num_beams);
    let out = PyDict::new(py);
    // The reader checked that `scans` has one row per scan: `n` rows, even
    // when a row has no beams (a division by the width would lose them).
    out.set_item("scans", arrays::output(py, &[n, num_beams], a.scans)?)?;
    out.set_item(
        "timestamps",
        arrays::output(py, &[a.timestamps.len()], a.timestamps)?,
    )?;
    let m = a.circles.len() / 6;
    out.set_item("circles", arrays::output(py, &[m, 6], a.circles)?)?;
    out.set_item("circle_idx", arrays::output(py, &[n], a.circle_idx)?)?;
    out.set_item("circle_num", arrays::output(py, &[n], a.circle_num)?)?;
    match a.split {
        Some(split) => out.set_item("split", arrays::output(py, &[split.len()], split)?)?,
        None => out.set_item("split", py.None())?,
    }
    // The sensor the file records (what `frog-eval sim` writes), so callers
    // never have to guess it from the width: pass it on as `geometry=`.
    let settings = py
        .detach(|| frog_eval::io::dataset::read_settings(&path))
        .map_err(to_py)?;
    let recorded = match settings.as_deref() {
        Some(text) => {
            frog_eval::io::dataset::geometry_in_settings(&path, text, num_beams).map_err(to_py)?
        }
        None => None,
    };
    out.set_item("settings", settings)?;
    match recorded {
        Some(g) => out.set_item("geometry", crate::geometry::ScanGeometry { inner: g })?,
        None => out.set_item("geometry", py.None())?,
    }
    Ok(out)
}
