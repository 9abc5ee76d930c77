//! A model's metadata (any keys and values) and declared input/output
//! shapes (any names, ranks, dims): parsing and the contract check never
//! panic, and whatever they accept is consistent: a geometry that
//! validates, thresholds in [0, 1], a score calibration whose floor is
//! below 1 and whose scores are probabilities, an LFE-PPN grid that
//! matches the geometry's anchor grid.
#![no_main]
use frog_infer::model::{check_contract, ModelKind, ModelMetadata};
use libfuzzer_sys::fuzz_target;
use std::collections::HashMap;

const KEYS: [&str; 13] = [
    "kind", "num_beams", "angle_min", "angle_increment", "near", "far", "person_radius", "score_threshold", "training_data",
    "score_calibration", "score_calibration_weights", "score_calibration_floor", "score_threshold_uncalibrated",
];

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut parts = text.split('\u{1}');
    let mut raw = HashMap::new();
    for key in KEYS {
        match parts.next() {
            Some(v) if !v.is_empty() => {
                raw.insert(key.to_string(), v.to_string());
            }
            _ => {}
        }
    }
    let Ok(meta) = ModelMetadata::parse(raw) else { return };
    for t in [meta.score_threshold, meta.score_threshold_uncalibrated].into_iter().flatten() {
        assert!((0.0..=1.0).contains(&t));
    }
    if let Some(c) = meta.calibration {
        assert!((0.0..1.0).contains(&c.floor));
        for (score, support, range) in [(0.0f32, 0.0, 0.0), (1.0, 1e9, 1e9), (f32::NAN, f64::NAN, f64::INFINITY), (0.5, 7.0, 4.0)] {
            assert!((0.0..=1.0).contains(&c.map.apply(score, support, range)));
        }
    }
    // Declared shapes from the remaining bytes.
    let dims: Vec<Option<usize>> = data
        .iter()
        .rev()
        .take(7)
        .map(|&b| if b < 16 { None } else { Some(b as usize * 6) })
        .collect();
    let (a, b) = dims.split_at(dims.len().min(3));
    let names = ["scan", "grid", "confidence", "x"];
    let pick = |k: usize| names[k % names.len()].to_string();
    let inputs = vec![(pick(data.len()), true, a.to_vec())];
    let outputs = vec![(pick(data.len() / 3 + 1), data.len() % 5 != 0, b.to_vec())];
    if let Ok((kind, g)) = check_contract(&inputs, &outputs, &meta, None) {
        if let ModelKind::Ppn { anchors } = kind {
            let grid = frog_core::AnchorGrid::new(g).expect("the contract check built this grid");
            assert_eq!(anchors, grid.anchors());
        }
        assert!(g.num_beams() > 0);
    }
});
