//! The fused one-pass `Metrics::of` equals the metrics computed one by one
//! from their definitions (`Metrics::of_separately`) on arbitrary curves:
//! monotone and not, with NaN and zero runs, both EER rules, any level count.

use frog_eval::curve::{EerRule, Metrics};
use frog_eval::PrCurve;
use proptest::prelude::*;

/// Values on a coarse grid (many ties and zeros), some NaN.
fn value() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => (0u32..=20).prop_map(|v| v as f32 / 20.0),
        1 => Just(0.0f32),
        1 => Just(f32::NAN),
        1 => (0u32..=1000).prop_map(|v| v as f32 / 997.0),
    ]
}

fn arbitrary_curve() -> impl Strategy<Value = PrCurve> {
    prop::collection::vec((value(), value(), value()), 0..60).prop_map(|points| {
        PrCurve::from_parts(
            points.iter().map(|p| p.0).collect(),
            points.iter().map(|p| p.1).collect(),
            points.iter().map(|p| p.2).collect(),
        )
        .unwrap()
    })
}

/// A curve as the evaluator builds it: running counts over admitted detections.
fn built_curve() -> impl Strategy<Value = PrCurve> {
    (prop::collection::vec(any::<bool>(), 0..200), 0u64..60).prop_map(|(credits, extra_gt)| {
        let total = credits.iter().filter(|&&c| c).count() as u64 + extra_gt;
        let mut curve = PrCurve::default();
        let mut tp = 0;
        for (i, &c) in credits.iter().enumerate() {
            tp += c as u64;
            curve.push_counts(tp, i as u64 + 1, total, 1.0 - i as f32 / 256.0);
        }
        curve
    })
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn check(curve: &PrCurve, levels: usize, rule: EerRule) -> Result<(), TestCaseError> {
    let fused = Metrics::of(curve, levels, rule);
    let literal = Metrics::of_separately(curve, levels, rule);
    // AP sums the same per-level maxima in another order: equal to rounding.
    for (what, a, b) in [
        ("ap", fused.ap, literal.ap),
        ("ap11", fused.ap11, literal.ap11),
    ] {
        prop_assert!(
            (a - b).abs() <= 1e-12 || (a.is_nan() && b.is_nan()),
            "{what}: fused {a} literal {b} on {curve:?}"
        );
    }
    for (what, a, b) in [
        ("auc", fused.auc, literal.auc),
        ("peak_f1", fused.peak_f1, literal.peak_f1),
        (
            "threshold",
            fused.peak_f1_threshold,
            literal.peak_f1_threshold,
        ),
        ("eer", fused.eer, literal.eer),
    ] {
        prop_assert!(same(a, b), "{what}: fused {a} literal {b} on {curve:?}");
    }
    prop_assert_eq!(fused.points, literal.points);
    Ok(())
}

#[test]
fn curves_of_unequal_lengths_are_rejected() {
    assert!(PrCurve::from_parts(vec![0.5], vec![1.0, 0.5], vec![0.9]).is_err());
    assert!(PrCurve::from_parts(vec![0.5], vec![1.0], vec![0.9]).is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn fused_metrics_equal_literal_on_any_curve(
        curve in arbitrary_curve(),
        levels in prop_oneof![Just(101usize), Just(11), 2usize..40],
        drow in any::<bool>(),
    ) {
        check(&curve, levels, if drow { EerRule::Drow } else { EerRule::Frog })?;
    }

    #[test]
    fn fused_metrics_equal_literal_on_built_curves(curve in built_curve(), drow in any::<bool>()) {
        check(&curve, 101, if drow { EerRule::Drow } else { EerRule::Frog })?;
    }
}
