//! `frog_py.simulate` and `frog_py.segmentation_labels`, over `frog_core::sim`.

use crate::arrays;
use crate::geometry::{resolve, ScanGeometry};
use frog_core::sim::{segmentation_labels as labels_of, simulate as simulate_core, SimConfig};
use numpy::PyArrayDyn;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `n` simulated scans as `read_dataset` returns a file's arrays.
// The Python keyword arguments, one parameter each (pyo3 maps them so).
#[allow(clippy::too_many_arguments)]
#[pyfunction]
#[pyo3(signature = (n, *, seed=0, geometry=None, scene_length=50, val_fraction=0.2, touching_legs=0.0, blob_people=0.0))]
pub fn simulate<'py>(
    py: Python<'py>,
    n: usize,
    seed: u64,
    geometry: Option<&ScanGeometry>,
    scene_length: usize,
    val_fraction: f64,
    touching_legs: f64,
    blob_people: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if !(1..=10_000_000).contains(&n) {
        return Err(PyValueError::new_err(format!(
            "`n` = {n}: expected 1 to 10000000 scans"
        )));
    }
    if !(1..=100_000).contains(&scene_length) {
        return Err(PyValueError::new_err(format!(
            "`scene_length` = {scene_length}: expected 1 to 100000 scans per scene"
        )));
    }
    if !(0.0..=1.0).contains(&val_fraction) {
        return Err(PyValueError::new_err(format!(
            "`val_fraction` = {val_fraction}: expected a fraction in [0, 1]"
        )));
    }
    if !(0.0..=1.0).contains(&touching_legs) {
        return Err(PyValueError::new_err(format!(
            "`touching_legs` = {touching_legs}: expected a share of people in [0, 1]"
        )));
    }
    if !(0.0..=1.0).contains(&blob_people) {
        return Err(PyValueError::new_err(format!(
            "`blob_people` = {blob_people}: expected a share of people in [0, 1]"
        )));
    }
    let geometry = match geometry {
        Some(g) => g.inner,
        None => resolve(None, 720)?,
    };
    let config = SimConfig {
        scene_length,
        validation_fraction: val_fraction,
        touching_legs,
        blob_people,
        ..SimConfig::new(geometry)
    };
    if n.saturating_mul(geometry.num_beams()) > frog_core::sim::MAX_VALUES {
        return Err(PyValueError::new_err(format!(
            "`n` = {n} scans of {} beams exceed {} ranges (4 GiB); draw them in several calls",
            geometry.num_beams(),
            frog_core::sim::MAX_VALUES
        )));
    }
    let d = py.detach(|| simulate_core(&config, n, seed));
    let out = PyDict::new(py);
    out.set_item("scans", arrays::output(py, &[n, d.num_beams], d.scans)?)?;
    out.set_item("timestamps", arrays::output(py, &[n], d.timestamps)?)?;
    let m = d.circles.len();
    let flat: Vec<f32> = d.circles.into_iter().flatten().collect();
    out.set_item("circles", arrays::output(py, &[m, 6], flat)?)?;
    out.set_item("circle_idx", arrays::output(py, &[n], d.circle_idx)?)?;
    out.set_item("circle_num", arrays::output(py, &[n], d.circle_num)?)?;
    out.set_item("split", arrays::output(py, &[n], d.split)?)?;
    out.set_item("geometry", ScanGeometry { inner: geometry })?;
    out.set_item("settings", py.None())?;
    Ok(out)
}

/// Per-beam person labels (uint8 `(N, W)`): a beam is 1 when its point lies
/// inside one of its scan's annotated circles (columns x, y, radius).
#[pyfunction]
#[pyo3(signature = (scans, circles, circle_idx, circle_num, geometry=None))]
pub fn segmentation_labels<'py>(
    py: Python<'py>,
    scans: &Bound<'py, PyAny>,
    circles: &Bound<'py, PyAny>,
    circle_idx: &Bound<'py, PyAny>,
    circle_num: &Bound<'py, PyAny>,
    geometry: Option<&ScanGeometry>,
) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
    let input = arrays::float32(scans, "scans")?;
    arrays::expect_ndim("scans", &input.shape, &[2], "(N, W)")?;
    let (n, w) = (input.shape[0], input.shape[1]);
    let g = resolve(geometry, w)?;
    let circ = arrays::float32(circles, "circles")?;
    let cols = match circ.shape.as_slice() {
        [_, c] if *c >= 3 => *c,
        [0] | [0, _] => 3,
        _ => {
            return Err(PyValueError::new_err(format!(
                "`circles` must have shape (M, 3) or more columns (x, y, radius, ...), got {:?}",
                circ.shape
            )))
        }
    };
    let rows: Vec<(f32, f32, f32)> = circ
        .data()
        .chunks_exact(cols)
        .map(|r| (r[0], r[1], r[2]))
        .collect();
    // A NaN, infinite or negative radius (or centre) would label beams
    // silently wrong: refuse it, naming the row.
    if let Some((i, r)) = rows
        .iter()
        .enumerate()
        .find(|(_, r)| !(r.0.is_finite() && r.1.is_finite() && r.2.is_finite() && r.2 >= 0.0))
    {
        return Err(PyValueError::new_err(format!(
            "`circles` row {i} is (x {}, y {}, radius {}): expected a finite centre and a finite radius >= 0",
            r.0, r.1, r.2
        )));
    }
    let per_scan = arrays::per_scan(rows, circle_idx, circle_num, "circle")?;
    if per_scan.num_scans() != n {
        return Err(PyValueError::new_err(format!(
            "`circle_idx`/`circle_num` describe {} scans but `scans` has {n}",
            per_scan.num_scans()
        )));
    }
    let data = input.data();
    let labels = py.detach(|| {
        let mut out = Vec::with_capacity(n * w);
        for s in 0..n {
            out.extend(labels_of(&g, &data[s * w..(s + 1) * w], per_scan.scan(s)));
        }
        out
    });
    arrays::output(py, &[n, w], labels)
}
