//! Support of a detection in its own scan: how many of the scan's returns
//! lie within a person's radius of it.
//!
//! A person is annotated only where at least 3 beams end on their legs
//! (FROG's labelling, [`crate::sim::SimConfig::min_beams`]), so a detection
//! with fewer returns around it cannot be a person the benchmark counts,
//! whatever the network scored: a blinded sensor (every beam `NaN` or
//! `+inf`) or a patch of empty space gives none. [`retain_supported`] drops
//! such detections after decoding (LFE-PPN) or peak finding (LFE-Peaks);
//! decoding itself stays SPEC section 6's.

use crate::geometry::wrap_angle;
use crate::scans::Detection;
use crate::ScanGeometry;
use std::f64::consts::TAU;

/// Returns of the scan `ranges` (finite, positive ranges of `geometry`'s
/// beams) within `radius` metres of `(x, y)`, counting each beam once.
///
/// Visits only the beams whose direction can reach the disc (its angular
/// half-width `asin(radius / distance)` plus a beam either side); equal to
/// testing every beam (property test).
pub fn support(geometry: &ScanGeometry, ranges: &[f32], x: f64, y: f64, radius: f64) -> usize {
    let w = geometry.num_beams().min(ranges.len());
    let within = |i: usize| {
        let r = ranges[i] as f64;
        if !(r.is_finite() && r > 0.0) {
            return false;
        }
        let a = geometry.beam_angle(i);
        (r * a.cos() - x).hypot(r * a.sin() - y) <= radius
    };
    let distance = x.hypot(y);
    if !(radius >= 0.0) || !distance.is_finite() {
        return 0;
    }
    let inc = geometry.angle_increment();
    // The disc holds the sensor, or spans half a turn or more, or the
    // window would cover every beam: test them all.
    if distance <= radius || w < 8 {
        return (0..w).filter(|&i| within(i)).count();
    }
    let half = (radius / distance).asin();
    let full_turn = geometry.fov() >= TAU - 0.5 * inc;
    // Beam position of the detection's direction, within one turn after
    // the first beam.
    let rel = wrap_angle(y.atan2(x) - geometry.angle_min()).rem_euclid(TAU) / inc;
    let span = |centre: f64| {
        (
            (centre - half / inc).floor() as i64 - 1,
            (centre + half / inc).ceil() as i64 + 1,
        )
    };
    let (first, last) = span(rel);
    if last - first + 1 >= w as i64 {
        return (0..w).filter(|&i| within(i)).count();
    }
    let n = w as i64;
    if full_turn {
        // Past the last beam is the first again (the window is shorter
        // than the turn, so no beam comes twice).
        return (first..=last)
            .filter(|&k| within(k.rem_euclid(n) as usize))
            .count();
    }
    // A partial scan: the window, and the same window a turn either way
    // (the disc can reach beams on both sides of the gap in the turn);
    // each beam counted once.
    let turn = TAU / inc;
    let mut windows =
        [span(rel - turn), span(rel), span(rel + turn)].map(|(a, b)| (a.max(0), b.min(n - 1)));
    windows.sort_unstable();
    let mut next = 0;
    let mut count = 0;
    for (a, b) in windows {
        let a = a.max(next);
        if a > b {
            continue;
        }
        count += (a..=b).filter(|&k| within(k as usize)).count();
        next = b + 1;
    }
    count
}

/// Keeps the detections with at least `min_points` returns of `ranges`
/// within `radius` of them (order kept; `min_points` 0 keeps all).
pub fn retain_supported(
    geometry: &ScanGeometry,
    ranges: &[f32],
    detections: &mut Vec<Detection>,
    radius: f64,
    min_points: usize,
) {
    if min_points == 0 {
        return;
    }
    detections.retain(|d| support(geometry, ranges, d.x as f64, d.y as f64, radius) >= min_points);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(g: &ScanGeometry, ranges: &[f32], x: f64, y: f64, radius: f64) -> usize {
        (0..g.num_beams())
            .filter(|&i| {
                let r = ranges[i] as f64;
                let a = g.beam_angle(i);
                r.is_finite() && r > 0.0 && (r * a.cos() - x).hypot(r * a.sin() - y) <= radius
            })
            .count()
    }

    #[test]
    fn a_wall_supports_detections_on_it_and_not_off_it() {
        let g = ScanGeometry::frog();
        let ranges = vec![3.0f32; 720];
        // On the wall straight ahead: the beams within 0.4 m of (3, 0).
        let on = support(&g, &ranges, 3.0, 0.0, 0.4);
        assert_eq!(on, brute(&g, &ranges, 3.0, 0.0, 0.4));
        assert!(on > 40, "{on}");
        // 1 m in front of the wall, and beyond the sensor's reach: none.
        assert_eq!(support(&g, &ranges, 2.0, 0.0, 0.4), 0);
        assert_eq!(support(&g, &ranges, 17.8, 1.0, 0.4), 0);
        // A blinded sensor supports nothing.
        let blind = vec![f32::NAN; 720];
        assert_eq!(support(&g, &blind, 3.0, 0.0, 0.4), 0);
        let mut dets = vec![
            Detection {
                score: 0.9,
                x: 3.0,
                y: 0.0,
            },
            Detection {
                score: 0.8,
                x: 2.0,
                y: 0.0,
            },
        ];
        retain_supported(&g, &ranges, &mut dets, 0.4, 3);
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].x, 3.0);
        retain_supported(&g, &blind, &mut dets, 0.4, 0);
        assert_eq!(dets.len(), 1, "0 keeps everything");
    }

    #[test]
    fn full_turns_count_across_the_seam() {
        let g = ScanGeometry::centred(360, TAU, 0.1, 12.0, 0.4).unwrap();
        let ranges = vec![2.0f32; 360];
        // Behind the sensor, where the first and last beams meet.
        for (x, y) in [(-2.0, 0.0), (-2.0, 0.05), (-2.0, -0.05), (2.0, 0.0)] {
            assert_eq!(
                support(&g, &ranges, x, y, 0.4),
                brute(&g, &ranges, x, y, 0.4)
            );
        }
        assert!(support(&g, &ranges, -2.0, 0.0, 0.4) > 10);
    }
}
