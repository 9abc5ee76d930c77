//! Evaluation of whole models against a dataset, and the reports made from
//! it: the paper's table, the JSON document and per-curve CSV files.

use crate::curve::{Metrics, PrCurve};
use crate::evaluate::{evaluate_with_metrics, EvalError};
use crate::range_bins::RangeBin;
use frog_core::{Detection, PerScan, Point, Protocol};
use serde_json::{json, Map, Value};
use std::fmt::Write as _;

pub use crate::options::{paper_distances, EvalOptions};

/// One curve with its metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveReport {
    pub protocol: Protocol,
    pub distance: f64,
    pub curve: PrCurve,
    pub metrics: Metrics,
}

/// Means of the metrics over a protocol's distances (`mAP`, `mPeak-F1`, `mEER`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanMetrics {
    pub ap: f64,
    pub ap11: f64,
    /// Mean trapezoidal area: DROW's mAP (DR-SPAAM reports `auc` as AP).
    pub auc: f64,
    pub peak_f1: f64,
    pub eer: f64,
}

/// The evaluation of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelReport {
    pub name: String,
    pub detections_path: String,
    /// Detections left after the filter (`kept_detections` in the JSON).
    pub kept_detections: usize,
    pub curves: Vec<CurveReport>,
    /// Per-range recall/precision at the FROG Peak-F1 threshold (d = 0.5 m
    /// when evaluated, else the largest FROG distance); empty without FROG.
    pub range_bins: Vec<RangeBin>,
    pub range_bins_distance: Option<f64>,
    pub range_bins_threshold: Option<f64>,
}

impl ModelReport {
    /// The curves of one protocol, in request order.
    pub fn protocol(&self, protocol: Protocol) -> impl Iterator<Item = &CurveReport> {
        self.curves.iter().filter(move |c| c.protocol == protocol)
    }

    /// The curve of `protocol` at `distance` (to the centimetre).
    pub fn at(&self, protocol: Protocol, distance: f64) -> Option<&CurveReport> {
        self.protocol(protocol)
            .find(|c| (c.distance - distance).abs() < 0.005)
    }

    /// Means over all distances of `protocol`, when any was evaluated.
    pub fn mean(&self, protocol: Protocol) -> Option<MeanMetrics> {
        let curves: Vec<&CurveReport> = self.protocol(protocol).collect();
        if curves.is_empty() {
            return None;
        }
        let n = curves.len() as f64;
        let mean = |f: fn(&Metrics) -> f64| curves.iter().map(|c| f(&c.metrics)).sum::<f64>() / n;
        Some(MeanMetrics {
            ap: mean(|m| m.ap),
            ap11: mean(|m| m.ap11),
            auc: mean(|m| m.auc),
            peak_f1: mean(|m| m.peak_f1),
            eer: mean(|m| m.eer),
        })
    }
}

/// Filters, evaluates and summarises one model's detections.
pub fn evaluate_model(
    name: &str,
    detections_path: &str,
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
    options: &EvalOptions,
) -> Result<ModelReport, EvalError> {
    options.validate()?;
    let kept = options.filter.apply(detections);
    let mut evaluation = evaluate_with_metrics(
        ground_truth,
        &kept,
        &options.request,
        options.ap_points,
        options.keep_curves,
    )?;
    // Moved, not copied: a kept curve can have millions of points.
    let curves: Vec<CurveReport> = std::mem::take(&mut evaluation.curves)
        .into_iter()
        .map(|c| CurveReport {
            protocol: c.protocol,
            distance: c.distance,
            curve: c.curve,
            metrics: c.metrics,
        })
        .collect();
    let mut report = ModelReport {
        name: name.into(),
        detections_path: detections_path.into(),
        kept_detections: kept.num_items(),
        curves,
        range_bins: Vec::new(),
        range_bins_distance: None,
        range_bins_threshold: None,
    };
    let anchor = report.at(Protocol::Frog, 0.5).or_else(|| {
        report
            .protocol(Protocol::Frog)
            .max_by(|a, b| a.distance.total_cmp(&b.distance))
    });
    if let Some(anchor) = anchor {
        let (d, threshold) = (anchor.distance, anchor.metrics.peak_f1_threshold);
        if threshold.is_finite() {
            let max_range = if options.filter.max_range.is_finite() {
                options.filter.max_range as f64
            } else {
                ground_truth
                    .iter()
                    .flatten()
                    .map(|&p| frog_core::geometry::point_range(p))
                    .fold(0.0, f64::max)
                    + 1e-9
            };
            report.range_bins = evaluation
                .frog_range_bins(d, threshold as f32, options.range_bin_width, max_range)
                .unwrap_or_default();
            report.range_bins_distance = Some(d);
            report.range_bins_threshold = Some(threshold);
        }
    }
    Ok(report)
}

/// The key of a distance in reports: two decimals, e.g. `"0.30"`.
pub fn distance_key(d: f64) -> String {
    format!("{d:.2}")
}

fn metrics_json(m: &Metrics) -> Value {
    json!({
        "ap": m.ap, "ap11": m.ap11, "auc": m.auc, "peak_f1": m.peak_f1,
        "peak_f1_threshold": m.peak_f1_threshold, "eer": m.eer, "points": m.points,
    })
}

/// The `--json` document (schema in the README).
pub fn to_json(
    dataset: &str,
    scans: usize,
    ground_truth: usize,
    options: &EvalOptions,
    models: &[ModelReport],
) -> Value {
    let models: Vec<Value> = models
        .iter()
        .map(|model| {
            let mut entry = Map::new();
            entry.insert("name".into(), json!(model.name));
            entry.insert("detections".into(), json!(model.detections_path));
            entry.insert("kept_detections".into(), json!(model.kept_detections));
            for protocol in [Protocol::Frog, Protocol::Drow] {
                let Some(mean) = model.mean(protocol) else { continue };
                let distances: Map<String, Value> =
                    model.protocol(protocol).map(|c| (distance_key(c.distance), metrics_json(&c.metrics))).collect();
                entry.insert(
                    protocol.name().into(),
                    json!({
                        "distances": distances,
                        "mean": {"ap": mean.ap, "ap11": mean.ap11, "auc": mean.auc, "peak_f1": mean.peak_f1, "eer": mean.eer},
                    }),
                );
            }
            entry.insert("range_bins".into(), json!(model.range_bins));
            entry.insert("range_bins_distance".into(), json!(model.range_bins_distance));
            entry.insert("range_bins_threshold".into(), json!(model.range_bins_threshold));
            Value::Object(entry)
        })
        .collect();
    json!({
        "dataset": dataset,
        "scans": scans,
        "ground_truth": ground_truth,
        "options": {
            "min_score": options.filter.min_score,
            "max_range": if options.filter.max_range.is_finite() { json!(options.filter.max_range) } else { Value::Null },
            "ap_points": options.ap_points,
        },
        "models": models,
    })
}

fn cell(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{:.4}", x),
        _ => "-".into(),
    }
}

/// The paper's table for one protocol: mean AP, Peak-F1 and EER over the
/// protocol's distances, then AP, Peak-F1 and EER at 0.5 and at 0.3, one row
/// per model, and each model's Peak-F1 threshold at 0.5.
///
/// Each protocol's AP is its own: FROG's interpolated AP at `ap_points`
/// recall levels; DROW's is the trapezoidal area under the curve (`auc`),
/// which is what DR-SPAAM's evaluation prints as AP.
pub fn table(protocol: Protocol, models: &[ModelReport], ap_points: usize) -> String {
    let mut out = String::new();
    let name_width = models
        .iter()
        .map(|m| m.name.len())
        .max()
        .unwrap_or(5)
        .max(5);
    /// A protocol's AP: column name, table title, per-curve and mean value.
    type ApColumn = (
        &'static str,
        String,
        fn(&Metrics) -> f64,
        fn(&MeanMetrics) -> f64,
    );
    let (ap_name, title, ap_of, mean_ap): ApColumn =
        match protocol {
            Protocol::Frog => (
                "AP",
                format!("FROG protocol (AP: interpolated over {ap_points} recall levels; means over its distances)"),
                |m| m.ap,
                |m| m.ap,
            ),
            Protocol::Drow => (
                "AUC",
                "DROW protocol (AP = AUC, the trapezoidal area under the PR curve, as DR-SPAAM's evaluation reports it; means over its distances)".to_string(),
                |m| m.auc,
                |m| m.auc,
            ),
        };
    let headers = [
        format!("m{ap_name}"),
        "mPeak-F1".into(),
        "mEER".into(),
        format!("{ap_name}@0.5"),
        "F1@0.5".into(),
        "EER@0.5".into(),
        format!("{ap_name}@0.3"),
        "F1@0.3".into(),
        "EER@0.3".into(),
        "thr@0.5".into(),
    ];
    let _ = writeln!(out, "{title}");
    let _ = write!(out, "{:<name_width$}", "model");
    for h in &headers {
        let _ = write!(out, " {h:>8}");
    }
    out.push('\n');
    for m in models {
        let mean = m.mean(protocol);
        let at = |d: f64| m.at(protocol, d).map(|c| c.metrics);
        let (m5, m3) = (at(0.5), at(0.3));
        let cells = [
            cell(mean.as_ref().map(mean_ap)),
            cell(mean.map(|x| x.peak_f1)),
            cell(mean.map(|x| x.eer)),
            cell(m5.as_ref().map(ap_of)),
            cell(m5.map(|x| x.peak_f1)),
            cell(m5.map(|x| x.eer)),
            cell(m3.as_ref().map(ap_of)),
            cell(m3.map(|x| x.peak_f1)),
            cell(m3.map(|x| x.eer)),
            cell(m5.map(|x| x.peak_f1_threshold)),
        ];
        let _ = write!(out, "{:<name_width$}", m.name);
        for c in cells {
            let _ = write!(out, " {c:>8}");
        }
        out.push('\n');
    }
    out
}

/// A curve as CSV (`recall,precision,threshold`); float32 values are printed
/// in their shortest form that parses back to the same bits.
pub fn curve_csv(curve: &PrCurve) -> String {
    let mut out = String::with_capacity(curve.len() * 30 + 32);
    out.push_str("recall,precision,threshold\n");
    for i in 0..curve.len() {
        let _ = writeln!(
            out,
            "{},{},{}",
            curve.recall[i], curve.precision[i], curve.threshold[i]
        );
    }
    out
}

/// The CSV file name of a curve: `<name>.<protocol>.d<0.30>.csv`.
pub fn curve_file_name(model: &str, protocol: Protocol, distance: f64) -> String {
    format!(
        "{model}.{}.d{}.csv",
        protocol.name(),
        distance_key(distance)
    )
}
