//! `frog_py`: the Python face of `frog`, a pyo3 + numpy extension.
//!
//! It owns only the translation between numpy arrays and the Rust crates:
//! argument checks that become `TypeError` / `ValueError`, zero-copy reads of
//! contiguous inputs, outputs moved into numpy, and the GIL released around
//! every heavy call. Its modules mirror the Rust ones: `geometry`
//! (`frog_core::geometry`), `ppn` (`frog_core::ppn`), `peaks`
//! (`frog_core::peaks`), `evaluate` (`frog_eval::report`), `io`
//! (`frog_eval::io`), `sim` (`frog_core::sim`) and `infer` (`frog_infer`,
//! and `frog_core::legs`); `arrays` holds the numpy conversions they share.
//!
//! Architecture invariant: no detection, matching or metric logic lives here;
//! every number comes from `frog-core` or `frog-eval`, so Python, the CLI and
//! the ROS node agree bit for bit. Nothing reachable from Python may panic on
//! bad input.

mod arrays;
mod evaluate;
mod geometry;
mod infer;
mod io;
mod peaks;
mod ppn;
mod sim;
mod support;

use pyo3::prelude::*;

#[pymodule]
fn frog_py(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // NumPy's C API is looked up on first use; looked up while a Ctrl-C is
    // pending (the first call returning arrays, after long work without
    // the GIL), the lookup fails and the numpy crate panics. Once, here.
    // (NumPy imported first: a missing or broken one is an ImportError.)
    m.py().import("numpy")?;
    numpy::PyArray1::<f32>::zeros(m.py(), 0, false);
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_MIN_SUPPORT", frog_infer::DEFAULT_MIN_SUPPORT)?;
    // Benchmarks refuse to report numbers of an unoptimised build.
    m.add(
        "__build__",
        if cfg!(debug_assertions) {
            "debug"
        } else {
            "release"
        },
    )?;
    m.add_class::<geometry::ScanGeometry>()?;
    m.add_class::<ppn::AnchorGrid>()?;
    m.add_class::<evaluate::Evaluator>()?;
    m.add_class::<infer::Detector>()?;
    m.add_function(wrap_pyfunction!(infer::legs, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::normalize, m)?)?;
    m.add_function(wrap_pyfunction!(peaks::peaks, m)?)?;
    m.add_function(wrap_pyfunction!(support::support, m)?)?;
    m.add_function(wrap_pyfunction!(peaks::find_peaks, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(io::read_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::segmentation_labels, m)?)?;
    Ok(())
}
