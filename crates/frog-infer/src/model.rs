//! The model file contract (SPEC section 7 and its LFE-Peaks twin) and the
//! metadata the exporter writes into `metadata_props`.
//!
//! - LFE-PPN: input `scan` float32 `[B, W, 1]`, output `grid` float32
//!   `[B, W/6, A, 3]`, channel 0 already a probability.
//! - LFE-Peaks: input `scan` float32 `[B, W, 1]`, output `confidence` float32
//!   `[B, W]` after the sigmoid.
//!
//! Dimensions may be symbolic (dynamic) in the file; every fixed one is
//! checked against the geometry at load time and every output shape again
//! after each run.

use frog_core::calibration::{CalibrationError, ScoreCalibration};
use frog_core::{AnchorGrid, ScanGeometry};
use std::collections::HashMap;

/// What a model computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// LFE-PPN: an anchor grid of `anchors` per sector.
    Ppn { anchors: usize },
    /// LFE-Peaks: one person confidence per beam.
    Peaks,
}

impl ModelKind {
    /// The name used in metadata and reports (`lfe-ppn`, `lfe-peaks`).
    pub fn name(&self) -> &'static str {
        match self {
            ModelKind::Ppn { .. } => "lfe-ppn",
            ModelKind::Peaks => "lfe-peaks",
        }
    }
}

/// A tensor's declared shape: `None` for a symbolic dimension.
pub type DeclaredShape = Vec<Option<usize>>;

/// The model's metadata (`metadata_props`), parsed. Every field is optional:
/// the released LFE-PPN model carries none.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelMetadata {
    /// `kind`: `lfe-ppn` or `lfe-peaks`.
    pub kind: Option<String>,
    /// The sensor the model was trained for.
    pub geometry: Option<ScanGeometry>,
    /// Recommended `score_threshold`: the Peak-F1 threshold at 0.5 m on
    /// validation, or, in a file with a [`Calibration`], of the calibrated
    /// scores on the calibration scans.
    pub score_threshold: Option<f32>,
    /// `score_threshold_uncalibrated`: the recommended threshold of the
    /// network's own scores, kept when a calibration replaced
    /// `score_threshold` (used when the calibration is turned off).
    pub score_threshold_uncalibrated: Option<f32>,
    /// Free text: what the model was trained on.
    pub training_data: Option<String>,
    /// The score calibration fitted after training, if the file has one
    /// (`score_calibration`, `score_calibration_weights`,
    /// `score_calibration_floor`): [`frog_core::calibration`].
    pub calibration: Option<Calibration>,
    /// Every key and value as stored.
    pub raw: HashMap<String, String>,
}

/// A model's stored score calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The map from (network score, support, range) to the calibrated score.
    pub map: ScoreCalibration,
    /// Network scores below this are not candidates (the decoding threshold
    /// the calibration was fitted at); `score_threshold` then applies to the
    /// calibrated score.
    pub floor: f32,
}

/// The metadata keys of a stored [`Calibration`].
pub const CALIBRATION_KEYS: [&str; 3] = [
    "score_calibration",
    "score_calibration_weights",
    "score_calibration_floor",
];

/// How a model file breaks the contract.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContractError {
    #[error("expected one input named `scan`, found {0:?}")]
    Inputs(Vec<String>),
    #[error("expected one output named `grid` (LFE-PPN) or `confidence` (LFE-Peaks), found {0:?}")]
    Outputs(Vec<String>),
    #[error("`{name}` must be a float32 tensor, found {found}")]
    Type { name: &'static str, found: String },
    #[error("`{name}` has shape {found}, expected {expected}")]
    Shape {
        name: &'static str,
        found: String,
        expected: String,
    },
    #[error("metadata `{key}` = {value:?}: {expected}")]
    Metadata {
        key: &'static str,
        value: String,
        expected: String,
    },
    #[error("metadata says kind {metadata:?} but the output is `{output}`")]
    KindMismatch { metadata: String, output: String },
    #[error(
        "no sensor geometry: the model's metadata has none and its input width ({}) is no known sensor \
         (720 FROG, 450 DROW); give the geometry",
        width.map_or("dynamic".to_string(), |w| w.to_string())
    )]
    NoGeometry { width: Option<usize> },
    #[error("the model takes {model} beams but the geometry has {geometry}")]
    Width { model: usize, geometry: usize },
    #[error("geometry: {0}")]
    Geometry(String),
}

/// A declared shape as text, `?` for symbolic dimensions.
pub fn show(shape: &[Option<usize>]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|d| d.map_or("?".to_string(), |v| v.to_string()))
        .collect();
    format!("[{}]", dims.join(", "))
}

impl ModelMetadata {
    /// Parses the stored key/value pairs; a present but malformed value is
    /// an error (a model that lies about its sensor must not run silently).
    pub fn parse(raw: HashMap<String, String>) -> Result<Self, ContractError> {
        let number = |key: &'static str| -> Result<Option<f64>, ContractError> {
            match raw.get(key) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .map(Some)
                    .ok_or(ContractError::Metadata {
                        key,
                        value: v.clone(),
                        expected: "a finite number".into(),
                    }),
            }
        };
        let kind = raw.get("kind").cloned();
        if let Some(k) = &kind {
            if k != "lfe-ppn" && k != "lfe-peaks" {
                return Err(ContractError::Metadata {
                    key: "kind",
                    value: k.clone(),
                    expected: "lfe-ppn or lfe-peaks".into(),
                });
            }
        }
        let beams = match raw.get("num_beams") {
            None => None,
            Some(v) => Some(
                v.trim()
                    .parse::<usize>()
                    .map_err(|_| ContractError::Metadata {
                        key: "num_beams",
                        value: v.clone(),
                        expected: "a positive integer".into(),
                    })?,
            ),
        };
        let parts = (
            beams,
            number("angle_min")?,
            number("angle_increment")?,
            number("near")?,
            number("far")?,
            number("person_radius")?,
        );
        let geometry = match parts {
            (Some(w), Some(a), Some(inc), Some(n), Some(f), Some(r)) => Some(
                ScanGeometry::new(w, a, inc, n, f, r)
                    .map_err(|e| ContractError::Geometry(e.to_string()))?,
            ),
            (None, None, None, None, None, None) => None,
            _ => {
                return Err(ContractError::Metadata {
                    key: "num_beams",
                    value: raw.get("num_beams").cloned().unwrap_or_default(),
                    expected: "all of num_beams, angle_min, angle_increment, near, far, person_radius, or none".into(),
                })
            }
        };
        let probability = |key: &'static str| -> Result<Option<f32>, ContractError> {
            match number(key)? {
                None => Ok(None),
                Some(t) if (0.0..=1.0).contains(&t) => Ok(Some(t as f32)),
                Some(t) => Err(ContractError::Metadata {
                    key,
                    value: t.to_string(),
                    expected: "a probability in [0, 1]".into(),
                }),
            }
        };
        let score_threshold = probability("score_threshold")?;
        let score_threshold_uncalibrated = probability("score_threshold_uncalibrated")?;
        let calibration = match CALIBRATION_KEYS.map(|k| raw.get(k)) {
            [None, None, None] => None,
            [Some(form), Some(weights), Some(floor)] => {
                let map = ScoreCalibration::parse(form, weights).map_err(|e| {
                    let (key, value) = match e {
                        CalibrationError::Form { .. } => ("score_calibration", form.clone()),
                        _ => ("score_calibration_weights", weights.clone()),
                    };
                    ContractError::Metadata {
                        key,
                        value,
                        expected: format!("a calibration this build computes: {e}"),
                    }
                })?;
                // Below 1: a floor of 1 would keep no candidate at all.
                // Checked as the float32 it becomes (0.99999999 rounds to 1).
                let floor = match number("score_calibration_floor")? {
                    Some(f) if f >= 0.0 && (f as f32) < 1.0 => f as f32,
                    _ => {
                        return Err(ContractError::Metadata {
                            key: "score_calibration_floor",
                            value: floor.clone(),
                            expected: "a probability in [0, 1)".into(),
                        })
                    }
                };
                Some(Calibration { map, floor })
            }
            present => {
                let missing: Vec<&str> = CALIBRATION_KEYS
                    .iter()
                    .zip(present)
                    .filter(|(_, v)| v.is_none())
                    .map(|(k, _)| *k)
                    .collect();
                return Err(ContractError::Metadata {
                    key: missing.first().copied().unwrap_or("score_calibration"),
                    value: format!("(missing {})", missing.join(", ")),
                    expected: "all of score_calibration, score_calibration_weights, score_calibration_floor, or none".into(),
                });
            }
        };
        Ok(Self {
            kind,
            geometry,
            score_threshold,
            score_threshold_uncalibrated,
            training_data: raw.get("training_data").cloned(),
            calibration,
            raw,
        })
    }
}

/// Checks declared input/output shapes (name, is-float32, dims with `None`
/// for symbolic ones) against the contract and settles the model kind and
/// geometry (`override_geometry` wins over the metadata).
pub fn check_contract(
    inputs: &[(String, bool, DeclaredShape)],
    outputs: &[(String, bool, DeclaredShape)],
    metadata: &ModelMetadata,
    override_geometry: Option<ScanGeometry>,
) -> Result<(ModelKind, ScanGeometry), ContractError> {
    let [(in_name, in_f32, in_shape)] = inputs else {
        return Err(ContractError::Inputs(
            inputs.iter().map(|i| i.0.clone()).collect(),
        ));
    };
    if in_name != "scan" {
        return Err(ContractError::Inputs(vec![in_name.clone()]));
    }
    if !in_f32 {
        return Err(ContractError::Type {
            name: "scan",
            found: "another element type".into(),
        });
    }
    let bad_input = || ContractError::Shape {
        name: "scan",
        found: show(in_shape),
        expected: "[B, W, 1]".into(),
    };
    if in_shape.len() != 3 || !matches!(in_shape[2], None | Some(1)) {
        return Err(bad_input());
    }
    let width = in_shape[1];
    let [(out_name, out_f32, out_shape)] = outputs else {
        return Err(ContractError::Outputs(
            outputs.iter().map(|o| o.0.clone()).collect(),
        ));
    };
    if !out_f32 {
        return Err(ContractError::Type {
            name: if out_name == "grid" {
                "grid"
            } else {
                "confidence"
            },
            found: "another element type".into(),
        });
    }
    if let (Some(given), Some(trained)) = (override_geometry, metadata.geometry) {
        // The network learned one sensor: where its beams point, the range
        // normalised by `far`, and (LFE-PPN) anchors from near, far and the
        // person radius are all inside the graph. A different geometry
        // would give silently shifted detections.
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + a.abs().max(b.abs()));
        let same = given.num_beams() == trained.num_beams()
            && close(given.angle_increment(), trained.angle_increment())
            && close(given.angle_min(), trained.angle_min())
            && close(given.near(), trained.near())
            && close(given.far(), trained.far())
            && close(given.person_radius(), trained.person_radius());
        if !same {
            return Err(ContractError::Geometry(format!(
                "the model was trained for {trained:?}; the geometry given is {given:?} (resample the scans to the model's sensor instead)"
            )));
        }
    }
    let geometry = match override_geometry.or(metadata.geometry) {
        Some(g) => g,
        None => width
            .and_then(|w| ScanGeometry::from_width(w).ok())
            .ok_or(ContractError::NoGeometry { width })?,
    };
    let w = geometry.num_beams();
    if w < 6 || w % 6 != 0 {
        return Err(ContractError::Geometry(format!(
            "{w} beams: LFE models take a multiple of 6 beams (at least 6)"
        )));
    }
    if let Some(model_w) = width {
        if model_w != w {
            return Err(ContractError::Width {
                model: model_w,
                geometry: w,
            });
        }
    }
    let kind = match out_name.as_str() {
        "grid" => {
            let grid =
                AnchorGrid::new(geometry).map_err(|e| ContractError::Geometry(e.to_string()))?;
            let expected = [None, Some(grid.sectors()), Some(grid.anchors()), Some(3)];
            let ok = out_shape.len() == 4
                && out_shape
                    .iter()
                    .zip(expected)
                    .all(|(d, e)| d.is_none() || e.is_none() || *d == e);
            if !ok {
                return Err(ContractError::Shape {
                    name: "grid",
                    found: show(out_shape),
                    expected: format!(
                        "[B, {}, {}, 3] for {w} beams",
                        grid.sectors(),
                        grid.anchors()
                    ),
                });
            }
            ModelKind::Ppn {
                anchors: grid.anchors(),
            }
        }
        "confidence" => {
            let ok = out_shape.len() == 2 && (out_shape[1].is_none() || out_shape[1] == Some(w));
            if !ok {
                return Err(ContractError::Shape {
                    name: "confidence",
                    found: show(out_shape),
                    expected: format!("[B, {w}]"),
                });
            }
            ModelKind::Peaks
        }
        other => return Err(ContractError::Outputs(vec![other.to_string()])),
    };
    if let Some(k) = &metadata.kind {
        if k != kind.name() {
            return Err(ContractError::KindMismatch {
                metadata: k.clone(),
                output: out_name.clone(),
            });
        }
    }
    Ok((kind, geometry))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn io(name: &str, shape: &[Option<usize>]) -> Vec<(String, bool, DeclaredShape)> {
        vec![(name.to_string(), true, shape.to_vec())]
    }

    #[test]
    fn released_style_static_ppn_model_passes() {
        let (kind, g) = check_contract(
            &io("scan", &[None, Some(720), Some(1)]),
            &io("grid", &[None, Some(120), Some(30), Some(3)]),
            &ModelMetadata::default(),
            None,
        )
        .unwrap();
        assert_eq!(kind, ModelKind::Ppn { anchors: 30 });
        assert_eq!(g, ScanGeometry::frog());
    }

    #[test]
    fn wrong_grid_and_names_are_refused() {
        let meta = ModelMetadata::default();
        let scan = io("scan", &[None, Some(720), Some(1)]);
        let err = check_contract(
            &scan,
            &io("grid", &[None, Some(120), Some(29), Some(3)]),
            &meta,
            None,
        )
        .unwrap_err();
        assert!(err.to_string().contains("[B, 120, 30, 3]"), "{err}");
        assert!(matches!(
            check_contract(
                &io("input", &[None, Some(720), Some(1)]),
                &io("grid", &[None, None, None, Some(3)]),
                &meta,
                None
            ),
            Err(ContractError::Inputs(_))
        ));
        assert!(matches!(
            check_contract(&scan, &io("logits", &[None, Some(720)]), &meta, None),
            Err(ContractError::Outputs(_))
        ));
        assert!(matches!(
            check_contract(
                &io("scan", &[None, None, Some(1)]),
                &io("grid", &[None, None, None, Some(3)]),
                &meta,
                None
            ),
            Err(ContractError::NoGeometry { width: None })
        ));
        assert!(matches!(
            check_contract(
                &io("scan", &[None, Some(720), Some(2)]),
                &io("grid", &[None, None, None, Some(3)]),
                &meta,
                None
            ),
            Err(ContractError::Shape { name: "scan", .. })
        ));
        // A width that disagrees with the geometry.
        assert!(matches!(
            check_contract(
                &scan,
                &io("grid", &[None, None, None, Some(3)]),
                &meta,
                Some(ScanGeometry::drow())
            ),
            Err(ContractError::Width {
                model: 720,
                geometry: 450
            })
        ));
    }

    #[test]
    fn metadata_is_parsed_and_checked() {
        let mut raw: HashMap<String, String> = [
            ("kind", "lfe-peaks"),
            ("num_beams", "450"),
            ("angle_min", "-1.9634954084936207"),
            ("angle_increment", "0.008726646259971648"),
            ("near", "0.2"),
            ("far", "15"),
            ("person_radius", "0.35"),
            ("score_threshold", "0.42"),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
        let meta = ModelMetadata::parse(raw.clone()).unwrap();
        assert_eq!(meta.geometry.unwrap().num_beams(), 450);
        assert_eq!(meta.score_threshold, Some(0.42));
        let (kind, _) = check_contract(
            &io("scan", &[None, None, Some(1)]),
            &io("confidence", &[None, None]),
            &meta,
            None,
        )
        .unwrap();
        assert_eq!(kind, ModelKind::Peaks);
        // The kind must match the output.
        assert!(matches!(
            check_contract(
                &io("scan", &[None, None, Some(1)]),
                &io("grid", &[None, None, None, Some(3)]),
                &meta,
                None
            ),
            Err(ContractError::KindMismatch { .. })
        ));
        raw.insert("score_threshold".into(), "1.5".into());
        assert!(ModelMetadata::parse(raw.clone()).is_err());
        raw.insert("score_threshold".into(), "nan".into());
        assert!(ModelMetadata::parse(raw.clone()).is_err());
        raw.remove("score_threshold");
        raw.remove("far");
        assert!(
            ModelMetadata::parse(raw.clone()).is_err(),
            "a partial geometry is an error"
        );
        raw.insert("far".into(), "0.1".into());
        assert!(matches!(
            ModelMetadata::parse(raw),
            Err(ContractError::Geometry(_))
        ));
    }

    #[test]
    fn a_calibration_is_all_three_keys_or_none() {
        let base: HashMap<String, String> = [("kind", "lfe-ppn")]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        assert_eq!(
            ModelMetadata::parse(base.clone()).unwrap().calibration,
            None
        );
        let with = |form: &str, weights: &str, floor: &str| {
            let mut raw = base.clone();
            for (k, v) in CALIBRATION_KEYS.iter().zip([form, weights, floor]) {
                raw.insert(k.to_string(), v.to_string());
            }
            ModelMetadata::parse(raw)
        };
        let c = with("logistic-v1", "0.5,0,1.5,0,0,0,-3", "0.01")
            .unwrap()
            .calibration
            .unwrap();
        assert_eq!(c.floor, 0.01);
        assert_eq!(c.map.weights()[2], 1.5);
        for (form, weights, floor, key) in [
            (
                "logistic-v2",
                "0.5,0,1.5,0,0,0,-3",
                "0.01",
                "score_calibration",
            ),
            (
                "logistic-v1",
                "0.5,0,1.5",
                "0.01",
                "score_calibration_weights",
            ),
            (
                "logistic-v1",
                "0.5,0,inf,0,0,0,-3",
                "0.01",
                "score_calibration_weights",
            ),
            (
                "logistic-v1",
                "0.5,0,1.5,0,0,0,-3",
                "1.5",
                "score_calibration_floor",
            ),
            (
                "logistic-v1",
                "0.5,0,1.5,0,0,0,-3",
                "x",
                "score_calibration_floor",
            ),
            (
                "logistic-v1",
                "0.5,0,1.5,0,0,0,-3",
                "1",
                "score_calibration_floor",
            ),
            (
                "logistic-v1",
                "0.5,0,1.5,0,0,0,-3",
                "0.99999999",
                "score_calibration_floor",
            ),
        ] {
            match with(form, weights, floor) {
                Err(ContractError::Metadata { key: k, .. }) => {
                    assert_eq!(k, key, "{form} {weights} {floor}")
                }
                other => panic!("{form} {weights} {floor}: {other:?}"),
            }
        }
        // Two of the three keys.
        let mut raw = base;
        raw.insert("score_calibration".into(), "logistic-v1".into());
        raw.insert("score_calibration_floor".into(), "0.01".into());
        assert!(matches!(
            ModelMetadata::parse(raw),
            Err(ContractError::Metadata {
                key: "score_calibration_weights",
                ..
            })
        ));
    }
}
