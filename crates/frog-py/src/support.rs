//! `frog_py.support`, over `frog_core::support`.

use crate::arrays::{self, value_error};
use crate::geometry::{resolve, ScanGeometry};
use numpy::PyArrayDyn;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Per detection row, the returns of its scan within `radius` of it.
#[pyfunction]
#[pyo3(signature = (scans, det, det_idx, det_num, geometry=None, radius=None))]
pub fn support<'py>(
    py: Python<'py>,
    scans: &Bound<'py, PyAny>,
    det: &Bound<'py, PyAny>,
    det_idx: &Bound<'py, PyAny>,
    det_num: &Bound<'py, PyAny>,
    geometry: Option<&ScanGeometry>,
    radius: Option<f64>,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let ranges = arrays::float32(scans, "scans")?;
    arrays::expect_ndim("scans", &ranges.shape, &[2], "(B, W)")?;
    let (b, w) = (ranges.shape[0], ranges.shape[1]);
    let g = resolve(geometry, w)?;
    let radius = radius.unwrap_or(g.person_radius());
    if !(radius.is_finite() && radius >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "`radius` = {radius}: expected metres >= 0"
        )));
    }
    let rows = arrays::detections(det, "det")?;
    let n = rows.len();
    // The readers' checks (lengths, bounds, overlaps), arguments named.
    let per_scan = arrays::per_scan(rows, det_idx, det_num, "det")?;
    if per_scan.num_scans() != b {
        return Err(value_error(format!(
            "`det_idx`/`det_num` describe {} scans but `scans` has {b}",
            per_scan.num_scans()
        )));
    }
    let r = ranges.data();
    // Counts in the rows' own order (a row no scan names supports 0).
    let counts: Vec<i64> = py.detach(|| {
        let mut counts = vec![0i64; n];
        for (s, scan) in per_scan.iter().enumerate() {
            let beams = frog_core::support::Beams::of(&g, &r[s * w..(s + 1) * w]);
            for (k, d) in scan.iter().enumerate() {
                counts[per_scan.starts()[s] + k] =
                    beams.support(d.x as f64, d.y as f64, radius) as i64;
            }
        }
        counts
    });
    arrays::output(py, &[n], counts)
}
