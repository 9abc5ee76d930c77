//! Whole-dataset properties: the fast evaluator equals the oracle on random
//! multi-scan sets with many ties, and FROG results do not depend on the
//! order of equal-score detections within a scan.

use frog_core::{Detection, PerScan, Point};
use frog_eval::{evaluate, evaluate_oracle, EvalRequest};
use proptest::prelude::*;

fn detection() -> impl Strategy<Value = Detection> {
    // Scores on a coarse grid: ties within and across scans are common.
    (1u32..=20, -20i32..=20, -20i32..=20).prop_map(|(s, x, y)| Detection {
        score: s as f32 * 0.05,
        x: x as f32 * 0.05,
        y: y as f32 * 0.05,
    })
}

fn dataset() -> impl Strategy<Value = (PerScan<Point>, PerScan<Detection>)> {
    prop::collection::vec(
        (
            prop::collection::vec(
                (-20i32..=20, -20i32..=20).prop_map(|(x, y)| Point {
                    x: x as f32 * 0.05,
                    y: y as f32 * 0.05,
                }),
                0..5,
            ),
            prop::collection::vec(detection(), 0..9),
        ),
        1..8,
    )
    .prop_map(|scans| {
        let (gt, dets): (Vec<_>, Vec<_>) = scans.into_iter().unzip();
        (PerScan::from_scans(gt), PerScan::from_scans(dets))
    })
}

fn request() -> EvalRequest {
    EvalRequest {
        frog: vec![0.3, 0.35, 0.4, 0.45, 0.5],
        drow: vec![0.3, 0.5],
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, ..ProptestConfig::default() })]

    #[test]
    fn fast_equals_oracle((gt, dets) in dataset()) {
        let fast = evaluate(&gt, &dets, &request()).unwrap();
        let slow = evaluate_oracle(&gt, &dets, &request()).unwrap();
        prop_assert_eq!(fast, slow);
    }

    #[test]
    fn frog_invariant_to_order_of_equal_scores((gt, dets) in dataset(), seed in any::<u64>()) {
        // Shuffle each scan, then restore descending score order with a
        // stable sort: equal-score detections end up permuted.
        let mut state = seed | 1;
        let shuffled = PerScan::from_scans(dets.iter().map(|scan| {
            let mut scan = scan.to_vec();
            for i in (1..scan.len()).rev() {
                state ^= state << 13; state ^= state >> 7; state ^= state << 17;
                scan.swap(i, (state % (i as u64 + 1)) as usize);
            }
            scan.sort_by(|a, b| b.score.total_cmp(&a.score));
            scan
        }));
        let frog_only = EvalRequest { frog: request().frog, drow: vec![] };
        prop_assert_eq!(evaluate(&gt, &dets, &frog_only).unwrap(), evaluate(&gt, &shuffled, &frog_only).unwrap());
    }

    #[test]
    fn curves_are_well_formed((gt, dets) in dataset()) {
        let total_gt = gt.num_items() as f32;
        for result in evaluate(&gt, &dets, &request()).unwrap() {
            let c = &result.curve;
            for i in 0..c.len() {
                prop_assert!((0.0..=1.0).contains(&c.precision()[i]));
                if total_gt > 0.0 {
                    prop_assert!((0.0..=1.0).contains(&c.recall()[i]));
                } else {
                    prop_assert!(c.recall()[i].is_nan());
                }
                if i > 0 {
                    prop_assert!(c.threshold()[i] <= c.threshold()[i - 1]);
                    prop_assert!(c.recall()[i] >= c.recall()[i - 1] || total_gt == 0.0);
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    /// The metrics fed while walking equal those computed from the stored
    /// curve by each metric's own definition, kept curves or not; the range
    /// bins taken from the evaluation's credits equal the ones recomputed
    /// from scratch at every threshold.
    #[test]
    fn walked_metrics_and_range_bins_equal_their_oracles(
        (gt, dets) in dataset(),
        threshold in prop_oneof![Just(0.05f32), Just(0.5), Just(0.55), 0.0f32..1.1],
        width in prop_oneof![Just(0.25f64), Just(2.0), 0.05f64..3.0],
    ) {
        use frog_eval::curve::{EerRule, Metrics};
        use frog_eval::evaluate::evaluate_with_metrics;
        let kept = evaluate_with_metrics(&gt, &dets, &request(), 101, true).unwrap();
        let bare = evaluate_with_metrics(&gt, &dets, &request(), 101, false).unwrap();
        let oracle = evaluate_oracle(&gt, &dets, &request()).unwrap();
        prop_assert_eq!(kept.curves.len(), oracle.len());
        for ((k, b), o) in kept.curves.iter().zip(&bare.curves).zip(&oracle) {
            prop_assert_eq!(&k.curve, &o.curve);
            prop_assert!(b.curve.is_empty());
            let rule = match o.protocol { frog_core::Protocol::Frog => EerRule::Frog, frog_core::Protocol::Drow => EerRule::Drow };
            let mut literal = Metrics::of_separately(&o.curve, 101, rule);
            if gt.num_items() == 0 {
                // No ground truth: recall, and with it AP and AUC, undefined.
                prop_assert!(literal.ap.is_nan() || o.curve.is_empty());
                (literal.ap, literal.ap11, literal.auc) = (f64::NAN, f64::NAN, f64::NAN);
            }
            for m in [k.metrics, b.metrics] {
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 || (a.is_nan() && b.is_nan());
                prop_assert!(close(m.ap, literal.ap) && close(m.ap11, literal.ap11), "{:?} vs {:?}", m, literal);
                for (a, l) in [(m.auc, literal.auc), (m.peak_f1, literal.peak_f1), (m.peak_f1_threshold, literal.peak_f1_threshold), (m.eer, literal.eer)] {
                    prop_assert!(a.to_bits() == l.to_bits() || (a.is_nan() && l.is_nan()), "{:?} vs {:?}", m, literal);
                }
                prop_assert_eq!(m.points, o.curve.len());
            }
        }
        for d in [0.3, 0.5] {
            let fast = bare.frog_range_bins(d, threshold, width, 1.5).unwrap();
            let slow = frog_eval::range_bins::range_bins(&gt, &dets, d as f32, threshold, width, 1.5);
            prop_assert_eq!(format!("{fast:?}"), format!("{slow:?}"));
        }
        // A distance that was not evaluated has no bins.
        prop_assert!(bare.frog_range_bins(0.42, threshold, width, 1.5).is_none());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, ..ProptestConfig::default() })]

    /// More distances than one byte (9) and than one mask word (70) of
    /// credits: the multi-byte rows and the 64-distance chunks equal the
    /// oracle, distance by distance.
    #[test]
    fn many_distances_equal_the_oracle((gt, dets) in dataset(), many in prop_oneof![Just(9usize), Just(70)]) {
        let distances: Vec<f64> = (0..many).map(|i| 0.05 + i as f64 * 0.013).collect();
        let request = EvalRequest { frog: distances.clone(), drow: distances[..many.min(12)].to_vec() };
        prop_assert_eq!(evaluate(&gt, &dets, &request).unwrap(), evaluate_oracle(&gt, &dets, &request).unwrap());
    }
}

/// SPEC 3's range filter at 10 m, one float32 ulp either side, along the
/// axes and on a diagonal: `hypot(x, y) <= 10` keeps the detection.
#[test]
fn range_filter_at_ten_metres_to_the_ulp() {
    use frog_eval::DetectionFilter;
    let filter = DetectionFilter::default();
    let keeps = |x: f32, y: f32| filter.keeps(&Detection { score: 0.5, x, y });
    let up = |v: f32| f32::from_bits(v.to_bits() + 1);
    let down = |v: f32| f32::from_bits(v.to_bits() - 1);
    assert!(keeps(10.0, 0.0) && keeps(0.0, -10.0) && keeps(-10.0, 0.0));
    assert!(!keeps(up(10.0), 0.0) && !keeps(0.0, -up(10.0)));
    assert!(keeps(down(10.0), 0.0));
    // (6, 8) is exactly 10 m; float32 sqrt(x*x + y*y) rounds some nearby
    // points to 10 that are beyond it, and hypot does not.
    assert!(keeps(6.0, 8.0) && keeps(8.0, -6.0));
    assert!(!keeps(up(6.0), 8.0) && !keeps(6.0, up(8.0)));
    let mut beyond_but_f32_rounds_in = 0;
    let mut x = 6.0f32;
    for _ in 0..2000 {
        x = up(x);
        let y = (100.0f64 - (x as f64).powi(2)).sqrt() as f32;
        let exact = ((x as f64).powi(2) + (y as f64).powi(2)).sqrt();
        assert_eq!(keeps(x, y), exact <= 10.0, "({x}, {y})");
        if exact > 10.0 && (x * x + y * y).sqrt() <= 10.0 {
            beyond_but_f32_rounds_in += 1;
        }
    }
    // The case the old float32 filter got wrong does occur on this arc.
    assert!(beyond_but_f32_rounds_in > 0);
    // Scores: `>= min_score` is kept.
    assert!(filter.keeps(&Detection {
        score: 0.01,
        x: 1.0,
        y: 0.0
    }));
    assert!(!filter.keeps(&Detection {
        score: f32::from_bits(0.01f32.to_bits() - 1),
        x: 1.0,
        y: 0.0
    }));
}

/// A scan too big for the dense DROW matcher is a clear error, not an
/// allocation of |D| x |G| distances; FROG handles it.
#[test]
fn oversized_drow_scan_is_an_error() {
    let gt = PerScan::from_scans([vec![Point { x: 0.0, y: 0.0 }; 5000]]);
    let dets = PerScan::from_scans([vec![
        Detection {
            score: 0.5,
            x: 0.1,
            y: 0.0
        };
        4000
    ]]);
    let drow = EvalRequest {
        frog: vec![],
        drow: vec![0.5],
    };
    let err = evaluate(&gt, &dets, &drow).unwrap_err();
    assert!(
        matches!(
            err,
            frog_eval::EvalError::ScanTooLarge {
                scan: 0,
                detections: 4000,
                ground_truth: 5000,
                ..
            }
        ),
        "{err}"
    );
    assert!(evaluate_oracle(&gt, &dets, &drow).is_err());
    let frog = EvalRequest {
        frog: vec![0.5],
        drow: vec![],
    };
    assert_eq!(evaluate(&gt, &dets, &frog).unwrap()[0].curve.len(), 1);
}
