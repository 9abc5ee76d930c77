//! Property tests of LFE-Peaks: `find_peaks` invariants that follow from the
//! SciPy definitions, and the post-processing never panics on any scan.

use frog_core::geometry::ScanGeometry;
use frog_core::peaks::{find_peaks, lfe_peaks, merge_peaks, PeakCentre, PeakParams};
use frog_core::Point;
use proptest::prelude::*;

/// Signals with plateaus, NaN and infinities mixed in.
fn signal() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(
        prop_oneof![
            8 => (0u8..6).prop_map(|v| v as f64 / 5.0),
            8 => 0.0f64..1.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
        ],
        0..60,
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn peaks_satisfy_their_definition(x in signal()) {
        let params = PeakParams::default();
        let peaks = find_peaks(&x, &params).unwrap();
        for w in peaks.windows(2) {
            prop_assert!(w[0].index < w[1].index, "peaks in index order");
        }
        for p in &peaks {
            let i = p.index;
            prop_assert!(i > 0 && i + 1 < x.len(), "never at an edge");
            prop_assert!(x[i] >= params.height && p.prominence >= params.prominence && p.width >= params.width);
            prop_assert!(p.left_base <= i && i <= p.right_base);
            prop_assert!(p.left_ip <= i as f64 && i as f64 <= p.right_ip);
            // Nothing between the bases is higher than the peak.
            prop_assert!(x[p.left_base..=p.right_base].iter().all(|&v| v <= x[i]));
            // A plateau's midpoint: the run of equal samples is centred on it.
            let (mut lo, mut hi) = (i, i);
            while lo > 0 && x[lo - 1] == x[i] { lo -= 1; }
            while hi + 1 < x.len() && x[hi + 1] == x[i] { hi += 1; }
            prop_assert_eq!(i, (lo + hi) / 2);
            prop_assert!(x[lo - 1] < x[i] && x[hi + 1] < x[i]);
        }
    }

    #[test]
    fn infinite_confidence_is_an_error(index in 0usize..720) {
        let g = ScanGeometry::frog();
        let mut confidence = vec![0.0f32; 720];
        confidence[index] = f32::INFINITY;
        let got = lfe_peaks(&g, &vec![3.0; 720], &confidence, &PeakParams::default());
        prop_assert_eq!(got, Err(frog_core::peaks::PeaksError::InfiniteConfidence { index }));
    }

    #[test]
    fn lfe_peaks_never_panics(
        ranges in prop::collection::vec(prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), -1.0f32..20.0], 720),
        confidence in prop::collection::vec(prop_oneof![Just(f32::NAN), 0.0f32..1.0], 720),
    ) {
        let g = ScanGeometry::frog();
        let dets = lfe_peaks(&g, &ranges, &confidence, &PeakParams::default()).unwrap();
        for d in &dets {
            prop_assert!(d.x.is_finite() && d.y.is_finite() && d.score >= 0.01);
            prop_assert!((d.x as f64).hypot(d.y as f64) <= g.far() + 1e-3);
        }
        for w in dets.windows(2) {
            prop_assert!(w[0].score >= w[1].score);
        }
    }

    #[test]
    fn merged_groups_conserve_points(
        raw in prop::collection::vec((0.0f32..1.0, -3.0f32..3.0, -3.0f32..3.0, 1usize..10), 0..20),
        radius in 0.0f64..2.0,
    ) {
        let candidates: Vec<PeakCentre> = raw.iter().map(|&(score, x, y, points)| PeakCentre { score, centre: Point { x, y }, points }).collect();
        let merged = merge_peaks(&candidates, radius);
        prop_assert_eq!(merged.iter().map(|g| g.points).sum::<usize>(), candidates.iter().map(|c| c.points).sum::<usize>());
        let best = candidates.iter().map(|c| c.score).fold(f32::NEG_INFINITY, f32::max);
        if let Some(first) = merged.first() { prop_assert_eq!(first.score, best); }
        // The seeds, written out from the rule: by descending score (ties in
        // input order), a candidate seeds a group unless it lies strictly
        // closer than `radius` to an earlier seed.
        let mut order: Vec<usize> = (0..candidates.len()).collect();
        order.sort_by(|&a, &b| candidates[b].score.partial_cmp(&candidates[a].score).unwrap().then(a.cmp(&b)));
        let dist = |a: Point, b: Point| ((a.x as f64 - b.x as f64).powi(2) + (a.y as f64 - b.y as f64).powi(2)).sqrt();
        let mut seeds: Vec<PeakCentre> = Vec::new();
        for &k in &order {
            if seeds.iter().all(|s| dist(s.centre, candidates[k].centre) >= radius) {
                seeds.push(candidates[k]);
            }
        }
        prop_assert_eq!(merged.len(), seeds.len());
        for (g, s) in merged.iter().zip(&seeds) {
            prop_assert_eq!(g.score, s.score, "groups come out in seed order with the seed's score");
        }
        // Seeds pairwise at least `radius` apart; every candidate within
        // `radius` of a seed at least as strong.
        for (i, a) in seeds.iter().enumerate() {
            for b in &seeds[i + 1..] {
                prop_assert!(dist(a.centre, b.centre) >= radius);
            }
        }
        for c in &candidates {
            prop_assert!(seeds.iter().any(|s| s.score >= c.score && (dist(s.centre, c.centre) < radius || s == c)));
        }
    }
}
