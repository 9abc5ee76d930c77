//! Property tests of the anchor grid: sparse encoding equals the literal one,
//! encode -> decode returns the people, and NMS invariants.

use frog_core::geometry::{polar_to_point, ScanGeometry};
use frog_core::ppn::{nms, nms_literal, AnchorGrid};
use frog_core::{Detection, Point};
use proptest::prelude::*;

fn person(max_range: f64, fov: f64) -> impl Strategy<Value = Point> {
    (0.05f64..max_range, -fov / 2.0..fov / 2.0).prop_map(|(d, a)| polar_to_point(d, a))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn sparse_encoding_equals_literal(
        people in prop::collection::vec(prop_oneof![3 => person(11.0, std::f64::consts::PI * 1.1), 1 => person(16.0, std::f64::consts::TAU)], 0..5),
        threshold in prop_oneof![Just(0.25), Just(1.0), 1e-9f64..1.0],
        drow in any::<bool>(),
    ) {
        let geometry = if drow { ScanGeometry::drow() } else { ScanGeometry::frog() };
        let grid = AnchorGrid::new(geometry).unwrap();
        prop_assert_eq!(grid.encode(&people, threshold).unwrap(), grid.encode_literal(&people, threshold));
    }

    #[test]
    fn encode_decode_round_trip(people in prop::collection::vec(person(9.6, std::f64::consts::PI * 0.98), 1..6)) {
        let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        // People farther apart than the NMS diameter (and than the
        // positive-anchor reach, so no anchor prefers a neighbour) and not on
        // top of the sensor, where anchors exist.
        let mut separated: Vec<Point> = Vec::new();
        for p in people {
            let far_enough = separated.iter().all(|q| ((p.x - q.x).powi(2) + (p.y - q.y).powi(2)).sqrt() > 1.7);
            if far_enough && (p.x.hypot(p.y) as f64) > 0.35 {
                separated.push(p);
            }
        }
        let targets = grid.encode(&separated, 0.25).unwrap();
        let decoded = grid.decode(&targets, 0.5).unwrap();
        prop_assert_eq!(decoded.len(), separated.len(), "{:?} -> {:?}", separated, decoded);
        for p in &separated {
            let best = decoded.iter().map(|d| ((d.x - p.x).powi(2) + (d.y - p.y).powi(2)).sqrt()).fold(f32::INFINITY, f32::min);
            prop_assert!(best < 1e-4, "{:?} decoded {} m away", p, best);
        }
    }

    #[test]
    fn grid_nms_equals_literal(
        raw in prop::collection::vec((0.0f32..1.0, prop_oneof![8 => -12.0f32..12.0, 1 => Just(f32::NAN), 1 => Just(f32::INFINITY), 1 => -1e30f32..1e30], -12.0f32..12.0), 0..400),
        r in prop_oneof![Just(0.8), Just(0.0), 0.01f64..5.0, Just(f64::INFINITY)],
        quantise in any::<bool>(),
    ) {
        // Quantised positions put many points exactly on cell borders and at distance r.
        let mut dets: Vec<Detection> = raw.into_iter().map(|(score, x, y)| {
            if quantise { Detection { score, x: (x * 5.0).round() * 0.2, y: (y * 5.0).round() * 0.2 } } else { Detection { score, x, y } }
        }).collect();
        dets.sort_by(|a, b| b.score.total_cmp(&a.score));
        prop_assert_eq!(format!("{:?}", nms(&dets, r)), format!("{:?}", nms_literal(&dets, r)));
        // And both equal the formula of SPEC 6 written out here.
        let mut plain: Vec<Detection> = Vec::new();
        for &d in &dets {
            let close = plain.iter().any(|k| ((d.x as f64 - k.x as f64).powi(2) + (d.y as f64 - k.y as f64).powi(2)).sqrt() < r);
            if !close { plain.push(d); }
        }
        prop_assert_eq!(format!("{:?}", nms(&dets, r)), format!("{:?}", plain));
    }

    #[test]
    fn nms_invariants(raw in prop::collection::vec((0.0f32..1.0, -3.0f32..3.0, -3.0f32..3.0), 0..40), r in 0.1f64..1.0) {
        let mut dets: Vec<Detection> = raw.into_iter().map(|(score, x, y)| Detection { score, x, y }).collect();
        dets.sort_by(|a, b| b.score.total_cmp(&a.score));
        let kept = nms(&dets, r);
        if let Some(first) = dets.first() {
            prop_assert_eq!(kept.first(), Some(first), "the highest score is always kept");
        }
        for (i, a) in kept.iter().enumerate() {
            prop_assert!(dets.contains(a), "kept is a subset");
            for b in &kept[i + 1..] {
                let d = ((a.x as f64 - b.x as f64).powi(2) + (a.y as f64 - b.y as f64).powi(2)).sqrt();
                prop_assert!(d >= r, "two kept detections {} m apart", d);
            }
        }
        // Every suppressed detection is within r of a kept one with a higher priority.
        for d in dets.iter().filter(|d| !kept.contains(d)) {
            prop_assert!(kept.iter().any(|k| ((k.x as f64 - d.x as f64).powi(2) + (k.y as f64 - d.y as f64).powi(2)).sqrt() < r));
        }
    }

    #[test]
    fn decode_rejects_wrong_sizes_and_never_panics(values in prop::collection::vec(any::<f32>(), 0..50)) {
        let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        prop_assert!(grid.decode(&values, 0.01).is_err());
        let mut full = vec![0.0f32; grid.grid_len()];
        let len = full.len();
        for (i, v) in values.iter().enumerate() {
            full[i * 37 % len] = *v;
        }
        let _ = grid.decode(&full, 0.01).unwrap();
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, ..ProptestConfig::default() })]

    #[test]
    fn batch_encode_and_decode_equal_per_scan(
        scenes in prop::collection::vec(prop::collection::vec(person(10.5, std::f64::consts::PI), 0..4), 0..6),
    ) {
        let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        let batch = frog_core::PerScan::from_scans(scenes.clone());
        let targets = grid.encode_batch(&batch, 0.25).unwrap();
        prop_assert_eq!(targets.len(), scenes.len() * grid.grid_len());
        for (b, scene) in scenes.iter().enumerate() {
            let one = grid.encode(scene, 0.25).unwrap();
            prop_assert_eq!(&targets[b * grid.grid_len()..(b + 1) * grid.grid_len()], &one[..]);
        }
        let decoded = grid.decode_batch(&targets, 0.5, 0.8).unwrap();
        prop_assert_eq!(decoded.num_scans(), scenes.len());
        for b in 0..scenes.len() {
            let one = grid.decode(&targets[b * grid.grid_len()..(b + 1) * grid.grid_len()], 0.5).unwrap();
            prop_assert_eq!(decoded.scan(b), &one[..]);
        }
    }

    #[test]
    fn encode_rejects_non_finite_and_bad_overlap(x in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY)], overlap in prop_oneof![Just(0.0), Just(-1.0), Just(1.5), Just(f64::NAN)]) {
        let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        let bad_point = grid.encode(&[Point { x: 1.0, y: 0.0 }, Point { x, y: 1.0 }], 0.25);
        prop_assert!(bad_point.is_err());
        let bad_overlap = grid.encode(&[Point { x: 1.0, y: 0.0 }], overlap);
        prop_assert!(bad_overlap.is_err());
        prop_assert!(grid.decode_batch(&vec![0.0; grid.grid_len() + 1], 0.5, 0.8).is_err());
        prop_assert!(grid.decode_with(&vec![0.0; grid.grid_len()], 0.5, f64::NAN).is_err());
    }
}
