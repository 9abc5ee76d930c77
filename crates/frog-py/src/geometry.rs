//! `frog_py.ScanGeometry` and `frog_py.normalize`, over `frog_core::geometry`.

use crate::arrays::{self, value_error};
use frog_core::geometry::{normalize_into, ScanGeometry as CoreGeometry};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

/// Where the beams of a scan point and which ranges count (SPEC section 1).
#[pyclass(name = "ScanGeometry", module = "frog_py", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct ScanGeometry {
    pub inner: CoreGeometry,
}

#[pymethods]
impl ScanGeometry {
    #[new]
    #[pyo3(signature = (num_beams=720, *, fov=None, near=None, far=None, person_radius=None))]
    fn new(
        num_beams: i128,
        fov: Option<f64>,
        near: Option<f64>,
        far: Option<f64>,
        person_radius: Option<f64>,
    ) -> PyResult<Self> {
        let num_beams = beam_count(num_beams, "num_beams")?;
        CoreGeometry::with_overrides(num_beams, fov, near, far, person_radius)
            .map(|inner| ScanGeometry { inner })
            .map_err(value_error)
    }

    /// The geometry of a `sensor_msgs/LaserScan` (fov = count x increment).
    #[staticmethod]
    #[pyo3(signature = (angle_min, angle_increment, count, range_min, range_max, person_radius=0.4))]
    fn from_laser_scan(
        angle_min: f32,
        angle_increment: f32,
        count: i128,
        range_min: f64,
        range_max: f64,
        person_radius: f64,
    ) -> PyResult<Self> {
        let count = beam_count(count, "count")?;
        CoreGeometry::from_laser_scan(
            angle_min,
            angle_increment,
            count,
            range_min,
            range_max,
            person_radius,
        )
        .map(|inner| ScanGeometry { inner })
        .map_err(value_error)
    }

    #[getter]
    fn num_beams(&self) -> usize {
        self.inner.num_beams()
    }
    #[getter]
    fn angle_min(&self) -> f64 {
        self.inner.angle_min()
    }
    #[getter]
    fn angle_increment(&self) -> f64 {
        self.inner.angle_increment()
    }
    #[getter]
    fn fov(&self) -> f64 {
        self.inner.fov()
    }
    #[getter]
    fn near(&self) -> f64 {
        self.inner.near()
    }
    #[getter]
    fn far(&self) -> f64 {
        self.inner.far()
    }
    #[getter]
    fn person_radius(&self) -> f64 {
        self.inner.person_radius()
    }

    /// Angle of every beam, float64 `(W,)`.
    fn beam_angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        arrays::output(py, &[self.inner.num_beams()], self.inner.beam_angles())
    }

    /// Cartesian points of a scan `(W,)` float32 as `(W, 2)` float32 (NaN where the range is not finite).
    fn to_points<'py>(
        &self,
        py: Python<'py>,
        ranges: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let input = arrays::float32(ranges, "ranges")?;
        let w = self.inner.num_beams();
        if input.shape != [w] {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "`ranges` must have shape ({w},) for this geometry, got {:?}",
                input.shape
            )));
        }
        let points = self.inner.to_points(&input.data());
        arrays::output(
            py,
            &[w, 2],
            points.iter().flat_map(|p| [p.x, p.y]).collect(),
        )
    }

    fn __repr__(&self) -> String {
        let g = &self.inner;
        format!(
            "ScanGeometry(num_beams={}, fov={}, near={}, far={}, person_radius={}, angle_min={})",
            g.num_beams(),
            g.fov(),
            g.near(),
            g.far(),
            g.person_radius(),
            g.angle_min()
        )
    }
}

/// A beam count from any Python int: a `ValueError` naming the argument
/// for zero, negative or absurd values, not an `OverflowError`.
fn beam_count(value: i128, name: &str) -> PyResult<usize> {
    match usize::try_from(value) {
        Ok(n) if (1..=frog_core::geometry::MAX_BEAMS).contains(&n) => Ok(n),
        _ => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "`{name}` = {value}: expected 1 to {} beams",
            frog_core::geometry::MAX_BEAMS
        ))),
    }
}

/// The geometry argument of a function: a `ScanGeometry`, or `None` for the
/// known sensor of width `num_beams`.
pub fn resolve(geometry: Option<&ScanGeometry>, num_beams: usize) -> PyResult<CoreGeometry> {
    match geometry {
        Some(g) => {
            if g.inner.num_beams() != num_beams {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "the scans have {num_beams} beams but the geometry has {}",
                    g.inner.num_beams()
                )));
            }
            Ok(g.inner)
        }
        None => CoreGeometry::from_width(num_beams).map_err(value_error),
    }
}

/// Network input normalisation of scans `(W,)` or `(B, W)` float32.
#[pyfunction]
#[pyo3(signature = (scans, geometry=None))]
pub fn normalize<'py>(
    py: Python<'py>,
    scans: &Bound<'py, PyAny>,
    geometry: Option<&ScanGeometry>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let input = arrays::float32(scans, "scans")?;
    arrays::expect_ndim("scans", &input.shape, &[1, 2], "(W,) or (B, W)")?;
    let w = *input.shape.last().unwrap_or(&0);
    let g = resolve(geometry, w)?;
    let data = input.data();
    let mut out = vec![0.0f32; data.len()];
    py.detach(|| normalize_into(&data, g.near(), g.far(), &mut out));
    arrays::output(py, &input.shape, out)
}
