//! `frog_py.AnchorGrid`, over `frog_core::ppn`.

use crate::arrays::{self, value_error, Ragged};
use crate::geometry::ScanGeometry;
use frog_core::ppn::{AnchorGrid as CoreGrid, CHANNELS, DEFAULT_POSITIVE_OVERLAP};
use frog_core::{PerScan, Point};
use numpy::{PyArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// The PPN anchor grid of one scan geometry (SPEC section 6).
#[pyclass(name = "AnchorGrid", module = "frog_py", frozen)]
pub struct AnchorGrid {
    inner: CoreGrid,
}

impl AnchorGrid {
    fn ground_truth(
        &self,
        gt: &Bound<'_, PyAny>,
        gt_idx: Option<&Bound<'_, PyAny>>,
        gt_num: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PerScan<Point>> {
        match (gt_idx, gt_num) {
            (Some(idx), Some(num)) => arrays::per_scan(arrays::points(gt, "gt")?, idx, num, "gt"),
            (None, None) => {
                let not_a_list = || {
                    PyTypeError::new_err(
                        "`gt` must be a list of (n_i, 2) float32 arrays, one per scan, or a flat (N, 2) array with `gt_idx` and `gt_num`",
                    )
                };
                if gt.cast::<PyUntypedArray>().is_ok() {
                    return Err(not_a_list());
                }
                let mut out = PerScan::from_scans(Vec::<Vec<Point>>::new());
                for (b, item) in gt.try_iter().map_err(|_| not_a_list())?.enumerate() {
                    out.push_scan(arrays::points(&item?, &format!("gt[{b}]"))?);
                }
                Ok(out)
            }
            _ => Err(PyValueError::new_err(
                "give both `gt_idx` and `gt_num`, or neither",
            )),
        }
    }
}

#[pymethods]
impl AnchorGrid {
    #[new]
    #[pyo3(signature = (geometry=None))]
    fn new(geometry: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let g = match geometry {
            None => frog_core::ScanGeometry::frog(),
            Some(obj) => {
                if let Ok(g) = obj.cast::<ScanGeometry>() {
                    g.get().inner
                } else if let Ok(w) = obj.extract::<usize>() {
                    frog_core::ScanGeometry::from_width(w).map_err(value_error)?
                } else {
                    return Err(PyTypeError::new_err(
                        "`geometry` must be a ScanGeometry or a known beam count (720, 450)",
                    ));
                }
            }
        };
        CoreGrid::new(g)
            .map(|inner| AnchorGrid { inner })
            .map_err(value_error)
    }

    #[getter]
    fn geometry(&self) -> ScanGeometry {
        ScanGeometry {
            inner: *self.inner.geometry(),
        }
    }
    #[getter]
    fn sectors(&self) -> usize {
        self.inner.sectors()
    }
    #[getter]
    fn anchors(&self) -> usize {
        self.inner.anchors()
    }
    /// Anchor depth Δ in metres.
    #[getter]
    fn depth(&self) -> f64 {
        self.inner.depth()
    }
    /// Shape of one scan's grid, `(S, A, 3)`.
    #[getter]
    fn shape(&self) -> (usize, usize, usize) {
        (self.inner.sectors(), self.inner.anchors(), CHANNELS)
    }

    /// Centre angle of every sector, float64 `(S,)`.
    fn sector_angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let s = self.inner.sectors();
        arrays::output(
            py,
            &[s],
            (0..s).map(|i| self.inner.sector_angle(i)).collect(),
        )
    }

    /// Distance of every anchor, float64 `(A,)`.
    fn anchor_distances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let a = self.inner.anchors();
        arrays::output(
            py,
            &[a],
            (0..a).map(|i| self.inner.anchor_distance(i)).collect(),
        )
    }

    /// Cartesian anchor centres, float64 `(S, A, 2)`.
    fn centres<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (s, a) = (self.inner.sectors(), self.inner.anchors());
        let xy = (0..s * a).flat_map(|i| {
            let (x, y) = self.inner.centre(i);
            [x, y]
        });
        arrays::output(py, &[s, a, 2], xy.collect())
    }

    /// Training targets `(B, S, A, 3)` float32 of a batch of ground truths.
    #[pyo3(signature = (gt, gt_idx=None, gt_num=None, positive_overlap=DEFAULT_POSITIVE_OVERLAP))]
    fn encode<'py>(
        &self,
        py: Python<'py>,
        gt: &Bound<'py, PyAny>,
        gt_idx: Option<&Bound<'py, PyAny>>,
        gt_num: Option<&Bound<'py, PyAny>>,
        positive_overlap: f64,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let truth = self.ground_truth(gt, gt_idx, gt_num)?;
        let b = truth.num_scans();
        let mut out = vec![0.0f32; b * self.inner.grid_len()];
        py.detach(|| {
            self.inner
                .encode_batch_into(&truth, positive_overlap, &mut out)
        })
        .map_err(value_error)?;
        arrays::output(
            py,
            &[b, self.inner.sectors(), self.inner.anchors(), CHANNELS],
            out,
        )
    }

    /// Detections of network outputs `(S, A, 3)` or `(B, S, A, 3)` float32.
    #[pyo3(signature = (grid, threshold=0.01, nms_distance=None, vote_radius=0.0))]
    fn decode<'py>(
        &self,
        py: Python<'py>,
        grid: &Bound<'py, PyAny>,
        threshold: f32,
        nms_distance: Option<f64>,
        vote_radius: f64,
    ) -> PyResult<Ragged<'py>> {
        let input = arrays::float32(grid, "grid")?;
        let (s, a) = (self.inner.sectors(), self.inner.anchors());
        let ok = match input.shape.as_slice() {
            [gs, ga, 3] | [_, gs, ga, 3] => (*gs, *ga) == (s, a),
            _ => false,
        };
        if !ok {
            return Err(PyValueError::new_err(format!(
                "`grid` must have shape ({s}, {a}, 3) or (B, {s}, {a}, 3) for this grid, got {:?}",
                input.shape
            )));
        }
        if threshold.is_nan() {
            return Err(PyValueError::new_err(
                "`threshold` must be a number, got NaN",
            ));
        }
        let nms = nms_distance.unwrap_or(2.0 * self.inner.geometry().person_radius());
        let data = input.data();
        let dets = py
            .detach(|| self.inner.decode_batch(&data, threshold, nms, vote_radius))
            .map_err(value_error)?;
        arrays::ragged_detections(py, &dets)
    }

    fn __repr__(&self) -> String {
        format!(
            "AnchorGrid(sectors={}, anchors={}, depth={})",
            self.inner.sectors(),
            self.inner.anchors(),
            self.inner.depth()
        )
    }
}
