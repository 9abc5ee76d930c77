//! `frog_py.evaluate` and the streaming `frog_py.Evaluator`, over
//! `frog_eval::report::evaluate_model` (the CLI's own evaluation).

use crate::arrays::{self, value_error};
use frog_core::{Detection, PerScan, Point, Protocol};
use frog_eval::report::ModelReport;
use frog_eval::{evaluate_model, DetectionFilter, EvalOptions, EvalRequest};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// What to evaluate: one protocol at some distances, and the filter.
#[derive(Clone)]
struct Setup {
    protocol: Protocol,
    options: EvalOptions,
}

impl Setup {
    fn new(
        protocol: &str,
        distances: Option<Vec<f64>>,
        min_score: f32,
        max_range: f64,
        ap_points: i128,
    ) -> PyResult<Self> {
        // Python ints of either sign up to 2^127 get the library's message,
        // not an OverflowError from the conversion.
        let ap_points = usize::try_from(ap_points).map_err(|_| {
            PyValueError::new_err(format!(
                "ap_points (--ap-points) must be an integer in 2..=100000, got {ap_points}"
            ))
        })?;
        let max_range = frog_eval::options::max_range_f32(max_range).map_err(value_error)?;
        let protocol = Protocol::from_name(protocol).ok_or_else(|| {
            PyValueError::new_err(format!(
                "`protocol` must be \"frog\" or \"drow\", got {protocol:?}"
            ))
        })?;
        // The CLI's defaults: FROG 0.30:0.05:0.50 m, DROW 0.3 and 0.5 m.
        let defaults = EvalOptions::default().request;
        let distances = distances.unwrap_or(match protocol {
            Protocol::Frog => defaults.frog,
            Protocol::Drow => defaults.drow,
        });
        if distances.is_empty() {
            return Err(PyValueError::new_err(
                "`distances` must name at least one distance (metres)",
            ));
        }
        let request = match protocol {
            Protocol::Frog => EvalRequest {
                frog: distances,
                drow: Vec::new(),
            },
            Protocol::Drow => EvalRequest {
                frog: Vec::new(),
                drow: distances,
            },
        };
        let options = EvalOptions {
            request,
            filter: DetectionFilter {
                min_score,
                max_range,
            },
            ap_points,
            ..EvalOptions::default()
        };
        // The library's rules and messages, as the CLI applies them.
        options.validate().map_err(value_error)?;
        Ok(Setup { protocol, options })
    }

    fn run<'py>(
        &self,
        py: Python<'py>,
        gt: &PerScan<Point>,
        dets: &PerScan<Detection>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let report = py
            .detach(|| evaluate_model("python", "", gt, dets, &self.options))
            .map_err(value_error)?;
        self.to_dict(py, &report, gt)
    }

    fn to_dict<'py>(
        &self,
        py: Python<'py>,
        report: &ModelReport,
        gt: &PerScan<Point>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        let curves: Vec<_> = report.protocol(self.protocol).collect();
        let n = curves.len();
        out.set_item("protocol", self.protocol.name())?;
        out.set_item("scans", gt.num_scans())?;
        out.set_item("ground_truth", gt.num_items())?;
        // `kept_detections` as in the CLI's JSON; `detections` is the same
        // count under its first name, kept for existing callers.
        out.set_item("kept_detections", report.kept_detections)?;
        out.set_item("detections", report.kept_detections)?;
        let bins = PyList::empty(py);
        for b in &report.range_bins {
            let d = PyDict::new(py);
            d.set_item("min_range", b.min_range)?;
            d.set_item("max_range", b.max_range)?;
            d.set_item("ground_truth", b.ground_truth)?;
            d.set_item("detected", b.detected)?;
            d.set_item("detections", b.detections)?;
            d.set_item("true_positives", b.true_positives)?;
            d.set_item("recall", b.recall)?;
            d.set_item("precision", b.precision)?;
            bins.append(d)?;
        }
        out.set_item("range_bins", bins)?;
        out.set_item("range_bins_distance", report.range_bins_distance)?;
        out.set_item("range_bins_threshold", report.range_bins_threshold)?;
        out.set_item(
            "distances",
            arrays::output(py, &[n], curves.iter().map(|c| c.distance).collect())?,
        )?;
        let metric = |f: fn(&frog_eval::Metrics) -> f64| {
            curves.iter().map(|c| f(&c.metrics)).collect::<Vec<f64>>()
        };
        for (name, values) in [
            ("ap", metric(|m| m.ap)),
            ("ap11", metric(|m| m.ap11)),
            ("auc", metric(|m| m.auc)),
            ("peak_f1", metric(|m| m.peak_f1)),
            ("peak_f1_threshold", metric(|m| m.peak_f1_threshold)),
            ("eer", metric(|m| m.eer)),
        ] {
            out.set_item(name, arrays::output(py, &[n], values)?)?;
        }
        let list = PyList::empty(py);
        for c in &curves {
            let d = PyDict::new(py);
            d.set_item("distance", c.distance)?;
            let len = c.curve.len();
            d.set_item(
                "recall",
                arrays::output(py, &[len], c.curve.recall().to_vec())?,
            )?;
            d.set_item(
                "precision",
                arrays::output(py, &[len], c.curve.precision().to_vec())?,
            )?;
            d.set_item(
                "threshold",
                arrays::output(py, &[len], c.curve.threshold().to_vec())?,
            )?;
            list.append(d)?;
        }
        out.set_item("curves", list)?;
        if let Some(mean) = report.mean(self.protocol) {
            let m = PyDict::new(py);
            m.set_item("ap", mean.ap)?;
            m.set_item("ap11", mean.ap11)?;
            m.set_item("auc", mean.auc)?;
            m.set_item("peak_f1", mean.peak_f1)?;
            m.set_item("eer", mean.eer)?;
            out.set_item("mean", m)?;
        }
        Ok(out)
    }
}

/// Evaluates detections against ground truth, both in the FROG layout.
#[pyfunction]
#[pyo3(signature = (gt, gt_idx, gt_num, det, det_idx, det_num, protocol="frog", distances=None, *, min_score=0.01, max_range=10.0, ap_points=101))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate<'py>(
    py: Python<'py>,
    gt: &Bound<'py, PyAny>,
    gt_idx: &Bound<'py, PyAny>,
    gt_num: &Bound<'py, PyAny>,
    det: &Bound<'py, PyAny>,
    det_idx: &Bound<'py, PyAny>,
    det_num: &Bound<'py, PyAny>,
    protocol: &str,
    distances: Option<Vec<f64>>,
    min_score: f32,
    max_range: f64,
    ap_points: i128,
) -> PyResult<Bound<'py, PyDict>> {
    let setup = Setup::new(protocol, distances, min_score, max_range, ap_points)?;
    let truth = arrays::per_scan(arrays::points(gt, "gt")?, gt_idx, gt_num, "gt")?;
    let dets = arrays::per_scan(arrays::detections(det, "det")?, det_idx, det_num, "det")?;
    setup.run(py, &truth, &dets)
}

/// Collects scans batch by batch (a validation loop) and evaluates them at the end.
#[pyclass(name = "Evaluator", module = "frog_py")]
pub struct Evaluator {
    setup: Setup,
    gt: PerScan<Point>,
    dets: PerScan<Detection>,
}

#[pymethods]
impl Evaluator {
    #[new]
    #[pyo3(signature = (protocol="frog", distances=None, *, min_score=0.01, max_range=10.0, ap_points=101))]
    fn new(
        protocol: &str,
        distances: Option<Vec<f64>>,
        min_score: f32,
        max_range: f64,
        ap_points: i128,
    ) -> PyResult<Self> {
        Ok(Evaluator {
            setup: Setup::new(protocol, distances, min_score, max_range, ap_points)?,
            gt: PerScan::from_scans(Vec::<Vec<Point>>::new()),
            dets: PerScan::from_scans(Vec::<Vec<Detection>>::new()),
        })
    }

    /// Adds a batch of scans in the FROG layout; all-or-nothing on bad input.
    #[allow(clippy::too_many_arguments)]
    fn add(
        &mut self,
        gt: &Bound<'_, PyAny>,
        gt_idx: &Bound<'_, PyAny>,
        gt_num: &Bound<'_, PyAny>,
        det: &Bound<'_, PyAny>,
        det_idx: &Bound<'_, PyAny>,
        det_num: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let truth = arrays::per_scan(arrays::points(gt, "gt")?, gt_idx, gt_num, "gt")?;
        let dets = arrays::per_scan(arrays::detections(det, "det")?, det_idx, det_num, "det")?;
        if truth.num_scans() != dets.num_scans() {
            return Err(PyValueError::new_err(format!(
                "the batch has {} ground-truth scans but {} detection scans; give one entry per scan in both",
                truth.num_scans(),
                dets.num_scans()
            )));
        }
        for (g, d) in truth.iter().zip(dets.iter()) {
            self.gt.push_scan(g.iter().copied());
            self.dets.push_scan(d.iter().copied());
        }
        Ok(())
    }

    /// Adds one scan: ground truth `(n, 2)` and detections `(k, 3)` float32.
    fn add_scan(&mut self, gt: &Bound<'_, PyAny>, det: &Bound<'_, PyAny>) -> PyResult<()> {
        let (g, d) = (arrays::points(gt, "gt")?, arrays::detections(det, "det")?);
        self.gt.push_scan(g);
        self.dets.push_scan(d);
        Ok(())
    }

    /// Scans added so far.
    #[getter]
    fn num_scans(&self) -> usize {
        self.gt.num_scans()
    }

    /// The metrics of every scan added, as `frog_py.evaluate` returns them.
    fn compute<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.setup.run(py, &self.gt, &self.dets)
    }

    /// Forgets every scan (the settings stay).
    fn reset(&mut self) {
        self.gt = PerScan::from_scans(Vec::<Vec<Point>>::new());
        self.dets = PerScan::from_scans(Vec::<Vec<Detection>>::new());
    }
}
