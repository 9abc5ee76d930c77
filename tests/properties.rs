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
                prop_assert!((0.0..=1.0).contains(&c.precision[i]));
                if total_gt > 0.0 {
                    prop_assert!((0.0..=1.0).contains(&c.recall[i]));
                } else {
                    prop_assert!(c.recall[i].is_nan());
                }
                if i > 0 {
                    prop_assert!(c.threshold[i] <= c.threshold[i - 1]);
                    prop_assert!(c.recall[i] >= c.recall[i - 1] || total_gt == 0.0);
                }
            }
        }
    }
}
