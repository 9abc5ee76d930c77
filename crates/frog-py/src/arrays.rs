//! numpy in, Rust slices out (and back): dtype, shape and value checks that
//! turn bad input into `TypeError` / `ValueError` naming the argument.
//!
//! Contiguous inputs of the documented dtype are read in place (zero-copy);
//! strided views are copied once. Outputs move their `Vec` into numpy.

use frog_core::{Detection, Point};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{
    Element, IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::borrow::Cow;

/// A borrowed numpy array of one dtype with its shape.
pub struct Input<'py, T: Element> {
    array: PyReadonlyArrayDyn<'py, T>,
    pub shape: Vec<usize>,
}

impl<'py, T: Element + Copy> Input<'py, T> {
    /// The elements in C (row-major) order: borrowed when the array is
    /// C-contiguous, else copied in logical order. `as_slice` alone would also
    /// hand out Fortran-ordered memory, which is the right elements in the
    /// wrong order.
    pub fn data(&self) -> Cow<'_, [T]> {
        if self.array.is_c_contiguous() {
            if let Ok(s) = self.array.as_slice() {
                return Cow::Borrowed(s);
            }
        }
        // ndarray iterates in logical (row-major) order whatever the strides.
        Cow::Owned(self.array.as_array().iter().copied().collect())
    }
}

fn untyped<'a, 'py>(
    obj: &'a Bound<'py, PyAny>,
    name: &str,
) -> PyResult<&'a Bound<'py, PyUntypedArray>> {
    obj.cast::<PyUntypedArray>().map_err(|_| {
        let found = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        PyTypeError::new_err(format!(
            "`{name}` must be a numpy array, got {found} (convert with np.asarray(...), or .numpy() for a CPU tensor)"
        ))
    })
}

fn dtype_name(arr: &Bound<'_, PyUntypedArray>) -> String {
    arr.dtype()
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// Fails for data stored in the other byte order than this machine's:
/// numpy calls such a dtype by the same name (`float32`), so without this
/// check the message would read "cannot convert float32 to float32".
fn check_byte_order(arr: &Bound<'_, PyUntypedArray>, name: &str) -> PyResult<()> {
    let foreign = if cfg!(target_endian = "little") {
        b'>'
    } else {
        b'<'
    };
    if arr.dtype().byteorder() == foreign {
        return Err(PyTypeError::new_err(format!(
            "`{name}` has dtype {} in {} byte order; convert with `{name}.astype({name}.dtype.newbyteorder('='))`",
            dtype_name(arr),
            if foreign == b'>' { "big-endian" } else { "little-endian" }
        )));
    }
    Ok(())
}

/// `obj` as an array of exactly dtype `T` (named `dtype` in messages).
pub fn typed<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
) -> PyResult<Input<'py, T>> {
    let arr = untyped(obj, name)?;
    check_byte_order(arr, name)?;
    if !arr.dtype().is_equiv_to(&numpy::dtype::<T>(obj.py())) {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must have dtype {dtype}, got {}; convert with `{name}.astype(np.{dtype})`",
            dtype_name(arr)
        )));
    }
    let shape = arr.shape().to_vec();
    let array = arr
        .cast::<PyArrayDyn<T>>()?
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("`{name}` cannot be read: {e}")))?;
    Ok(Input { array, shape })
}

/// A float32 array.
pub fn float32<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Input<'py, f32>> {
    typed::<f32>(obj, name, "float32")
}

fn shape_str(shape: &[usize]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

/// Fails unless `shape` has `ndim` axes (a message naming `expected`).
pub fn expect_ndim(name: &str, shape: &[usize], ndims: &[usize], expected: &str) -> PyResult<()> {
    if ndims.contains(&shape.len()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "`{name}` must have shape {expected}, got {}",
            shape_str(shape)
        )))
    }
}

macro_rules! try_integer {
    ($obj:expr, $name:expr, $($t:ty),*) => {{
        $(
            if let Ok(arr) = $obj.cast::<PyArrayDyn<$t>>() {
                let arr = arr
                    .try_readonly()
                    .map_err(|e| PyValueError::new_err(format!("`{}` cannot be read: {e}", $name)))?;
                let view = arr.as_array();
                let mut out = Vec::with_capacity(view.len());
                for (i, &v) in view.iter().enumerate() {
                    #[allow(unused_comparisons)]
                    if v < 0 {
                        return Err(PyValueError::new_err(format!(
                            "`{}[{i}]` = {v}: indices and counts must be >= 0", $name
                        )));
                    }
                    // The dataset format's uint32 range, as the file readers.
                    if v as u64 > frog_core::scans::MAX_INDEX {
                        return Err(PyValueError::new_err(format!(
                            "`{}[{i}]` = {v}: indices and counts must be <= {}", $name, frog_core::scans::MAX_INDEX
                        )));
                    }
                    out.push(v as u64);
                }
                return Ok(out);
            }
        )*
    }};
}

/// A 1-D array of any integer dtype as `u64`, every value `>= 0`.
pub fn indices(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<u64>> {
    let arr = untyped(obj, name)?;
    expect_ndim(name, arr.shape(), &[1], "(N,) of integers")?;
    check_byte_order(arr, name)?;
    try_integer!(obj, name, i64, i32, u64, u32, i16, u16, i8, u8);
    Err(PyTypeError::new_err(format!(
        "`{name}` must have an integer dtype (int64, uint32, ...), got {}",
        dtype_name(arr)
    )))
}

/// Points from a float32 `(N, k >= 2)` array (columns 0 and 1 are x and y,
/// so a dataset's `(M, 6)` `circles` work as they are); every value finite.
pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Point>> {
    let input = float32(obj, name)?;
    let shape = &input.shape;
    if !(shape.len() == 2 && shape[1] >= 2) {
        // `np.array([])` and `(0, k)` mean "no points"; `(2, 0)` is two
        // rows without coordinates, an error.
        if shape == &[0] || (shape.len() == 2 && shape[0] == 0) {
            return Ok(Vec::new());
        }
        return Err(PyValueError::new_err(format!(
            "`{name}` must have shape (N, 2) (x, y per row; extra columns are ignored), got {}",
            shape_str(shape)
        )));
    }
    let cols = shape[1];
    // The file readers' rule (frog-core), with the argument named.
    frog_core::scans::points_from_rows(&input.data(), cols)
        .map_err(|e| PyValueError::new_err(format!("`{name}`: {e}")))
}

/// Detections from a float32 `(N, 3)` array of rows `score, x, y`, all finite.
pub fn detections(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Detection>> {
    let input = float32(obj, name)?;
    let shape = &input.shape;
    if !(shape.len() == 2 && shape[1] == 3) {
        if shape == &[0] || (shape.len() == 2 && shape[0] == 0) {
            return Ok(Vec::new());
        }
        return Err(PyValueError::new_err(format!(
            "`{name}` must have shape (N, 3) (score, x, y per row), got {}",
            shape_str(shape)
        )));
    }
    frog_core::scans::detections_from_rows(&input.data())
        .map_err(|e| PyValueError::new_err(format!("`{name}`: {e}")))
}

/// `items` split into scans by the index arrays `{what}_idx` and `{what}_num`.
pub fn per_scan<T>(
    items: Vec<T>,
    idx: &Bound<'_, PyAny>,
    num: &Bound<'_, PyAny>,
    what: &str,
) -> PyResult<frog_core::PerScan<T>> {
    let idx = indices(idx, &format!("{what}_idx"))?;
    let num = indices(num, &format!("{what}_num"))?;
    frog_core::PerScan::from_idx_num(items, &idx, &num)
        .map_err(|e| PyValueError::new_err(format!("{what}_idx/{what}_num: {e}")))
}

/// A `Vec` as a numpy array of `shape`, without copying.
pub fn output<'py, T: Element>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<T>,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    // A Ctrl-C during the work (done without the GIL) is a
    // KeyboardInterrupt now, before the result is built.
    py.check_signals()?;
    let array = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
    Ok(array.into_pyarray(py))
}

/// Ragged detections as returned to Python: rows, idx, num.
pub type Ragged<'py> = (
    Bound<'py, PyArrayDyn<f32>>,
    Bound<'py, PyArrayDyn<i64>>,
    Bound<'py, PyArrayDyn<i64>>,
);

/// Ragged per-scan detections as the FROG arrays: `(N, 3)` float32 rows
/// `score, x, y`, and int64 `idx`, `num` per scan.
pub fn ragged_detections<'py>(
    py: Python<'py>,
    per_scan: &frog_core::PerScan<Detection>,
) -> PyResult<Ragged<'py>> {
    let mut rows = Vec::with_capacity(per_scan.num_items() * 3);
    let mut idx = Vec::with_capacity(per_scan.num_scans());
    let mut num = Vec::with_capacity(per_scan.num_scans());
    for scan in per_scan.iter() {
        idx.push((rows.len() / 3) as i64);
        num.push(scan.len() as i64);
        for d in scan {
            rows.extend([d.score, d.x, d.y]);
        }
    }
    let n = rows.len() / 3;
    let scans = idx.len();
    Ok((
        output(py, &[n, 3], rows)?,
        output(py, &[scans], idx)?,
        output(py, &[scans], num)?,
    ))
}

/// A Rust error as a Python `ValueError` carrying its message.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}
