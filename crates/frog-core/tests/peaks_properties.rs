//! Property tests of LFE-Peaks: `find_peaks` invariants that follow from the
//! SciPy definitions, and the post-processing never panics on any scan.

use frog_core::geometry::ScanGeometry;
use frog_core::peaks::{
    find_peaks, lfe_peaks, merge_peaks, peak_centre, PeakCentre, PeakParams, PeakScore,
};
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
        let candidates: Vec<PeakCentre> = raw.iter().map(|&(score, x, y, points)| PeakCentre { score, centre: Point { x, y }, points, confidence_sum: score as f64 * points as f64 }).collect();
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

/// The paper's score written out from its rule: every peak's points (valid
/// beams under its width within one person radius of the nearest), peaks
/// grouped by the merge rule, a group's score the mean confidence over all
/// its members' points (NaN as 0).
fn mean_scores_oracle(
    g: &ScanGeometry,
    ranges: &[f32],
    confidence: &[f32],
) -> Vec<(f32, f32, f32)> {
    let signal: Vec<f64> = confidence.iter().map(|&c| c as f64).collect();
    let mut members: Vec<(f32, Point, Vec<usize>)> = Vec::new();
    for p in find_peaks(&signal, &PeakParams::default()).unwrap() {
        let lo = p.left_ip.ceil().max(0.0) as usize;
        let hi = (p.right_ip.floor().max(0.0) as usize).min(ranges.len() - 1);
        let valid: Vec<usize> = (lo..=hi)
            .filter(|&i| {
                ranges[i].is_finite() && ranges[i] as f64 >= g.near() && ranges[i] as f64 <= g.far()
            })
            .collect();
        let Some(&nearest) = valid
            .iter()
            .min_by(|&&a, &&b| ranges[a].total_cmp(&ranges[b]).then(a.cmp(&b)))
        else {
            continue;
        };
        let xy = |i: usize| {
            let a = g.beam_angle(i);
            (ranges[i] as f64 * a.cos(), ranges[i] as f64 * a.sin())
        };
        let (ax, ay) = xy(nearest);
        let points: Vec<usize> = valid
            .into_iter()
            .filter(|&i| {
                let (x, y) = xy(i);
                ((x - ax).powi(2) + (y - ay).powi(2)).sqrt() <= g.person_radius()
            })
            .collect();
        let centre = peak_centre(g, ranges, &p).unwrap().0;
        members.push((confidence[p.index], centre, points));
    }
    // Merge by descending score, ties in peak order.
    let mut order: Vec<usize> = (0..members.len()).collect();
    order.sort_by(|&a, &b| {
        members[b]
            .0
            .partial_cmp(&members[a].0)
            .unwrap()
            .then(a.cmp(&b))
    });
    let mut groups: Vec<(Point, Vec<usize>, f64, f64, usize)> = Vec::new(); // seed, points, sx, sy, n
    for &k in &order {
        let (_, c, ref pts) = members[k];
        let close = groups.iter_mut().find(|gr| {
            ((c.x as f64 - gr.0.x as f64).powi(2) + (c.y as f64 - gr.0.y as f64).powi(2)).sqrt()
                < frog_core::peaks::MERGE_RADII * g.person_radius()
        });
        let w = pts.len() as f64;
        match close {
            Some(gr) => {
                gr.1.extend(pts);
                gr.2 += w * c.x as f64;
                gr.3 += w * c.y as f64;
                gr.4 += pts.len();
            }
            None => groups.push((c, pts.clone(), w * c.x as f64, w * c.y as f64, pts.len())),
        }
    }
    let mut out: Vec<(f32, f32, f32)> = groups
        .iter()
        .map(|(_, pts, sx, sy, n)| {
            let sum: f64 = pts
                .iter()
                .map(|&i| {
                    if confidence[i].is_nan() {
                        0.0
                    } else {
                        confidence[i] as f64
                    }
                })
                .sum();
            (
                (sum / pts.len() as f64) as f32,
                (sx / *n as f64) as f32,
                (sy / *n as f64) as f32,
            )
        })
        .collect();
    out.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
    out
}

proptest! {
    #[test]
    fn mean_score_follows_the_papers_rule(
        ranges in prop::collection::vec(prop_oneof![1 => Just(f32::NAN), 1 => Just(f32::INFINITY), 12 => 0.1f32..12.0], 720),
        bumps in prop::collection::vec((0usize..720, 1usize..12, 0.05f32..1.0), 0..12),
    ) {
        let g = ScanGeometry::frog();
        // Smooth bumps of confidence, like a network's output.
        let mut confidence = vec![0.0f32; 720];
        for &(at, half, height) in &bumps {
            let (start, end) = (at.saturating_sub(half), (at + half).min(720));
            for (i, c) in confidence.iter_mut().enumerate().take(end).skip(start) {
                let t = 1.0 - (i as f32 - at as f32).abs() / half as f32;
                *c = c.max(height * t);
            }
        }
        let mean = PeakParams { score: PeakScore::Mean, ..PeakParams::default() };
        let got = lfe_peaks(&g, &ranges, &confidence, &mean).unwrap();
        let strongest = lfe_peaks(&g, &ranges, &confidence, &PeakParams::default()).unwrap();
        prop_assert_eq!(got.len(), strongest.len(), "the score rule never changes which people are found");
        let oracle = mean_scores_oracle(&g, &ranges, &confidence);
        prop_assert_eq!(got.len(), oracle.len());
        let mut got_sorted: Vec<(f32, f32, f32)> = got.iter().map(|d| (d.score, d.x, d.y)).collect();
        got_sorted.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
        for (a, b) in got_sorted.iter().zip(&oracle) {
            prop_assert!((a.0 - b.0).abs() <= 1e-6, "{:?} vs {:?}", a, b);
            prop_assert!((a.1 - b.1).abs() <= 1e-5 && (a.2 - b.2).abs() <= 1e-5, "{:?} vs {:?}", a, b);
        }
        for w in got.windows(2) {
            prop_assert!(w[0].score >= w[1].score);
        }
    }
}
