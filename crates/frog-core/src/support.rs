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

/// The beams of one scan as support counts them: beam `i` points at
/// `angle_min + i * increment` (the increment may be negative, a clockwise
/// scanner) and returns `ranges[i]`; only finite ranges of at least `near`
/// count (shorter ones are what the network reads as no return: a covered
/// sensor's 1 mm readings support nothing).
#[derive(Debug, Clone, Copy)]
pub struct Beams<'a> {
    pub angle_min: f64,
    pub increment: f64,
    pub ranges: &'a [f32],
    pub near: f64,
}

impl<'a> Beams<'a> {
    /// A scan of `geometry` (its beams, its `near`).
    pub fn of(geometry: &ScanGeometry, ranges: &'a [f32]) -> Self {
        Self {
            angle_min: geometry.angle_min(),
            increment: geometry.angle_increment(),
            ranges: &ranges[..geometry.num_beams().min(ranges.len())],
            near: geometry.near(),
        }
    }

    /// Whether beam `i` returned from within `radius` of `(x, y)`.
    fn within(&self, i: usize, x: f64, y: f64, radius: f64) -> bool {
        let r = self.ranges[i] as f64;
        if !(r.is_finite() && r >= self.near && r > 0.0) {
            return false;
        }
        let a = self.angle_min + i as f64 * self.increment;
        (r * a.cos() - x).hypot(r * a.sin() - y) <= radius
    }

    /// Returns within `radius` metres of `(x, y)`, each beam counted once.
    ///
    /// Visits only the beams whose direction can reach the disc (its
    /// angular half-width `asin(radius / distance)` plus a beam either
    /// side); equal to testing every beam (property test).
    pub fn support(&self, x: f64, y: f64, radius: f64) -> usize {
        let w = self.ranges.len();
        let distance = x.hypot(y);
        if !(radius >= 0.0) || w == 0 || !self.increment.is_finite() || self.increment == 0.0 {
            return 0;
        }
        let all = || (0..w).filter(|&i| self.within(i, x, y, radius)).count();
        // An infinite disc holds every return; a detection at infinity
        // (or NaN) none.
        if radius == f64::INFINITY {
            return all();
        }
        if !distance.is_finite() {
            return 0;
        }
        // The disc holds the sensor, the scan is tiny, or its beams are
        // not one scanner's turn (overlapping by more than half a beam, an
        // increment of a turn, an angle far outside any turn): every beam.
        let spread = w as f64 * self.increment.abs();
        if distance <= radius
            || w < 8
            || spread > TAU + 0.5 * self.increment.abs()
            || self.angle_min.abs() > 4.0 * TAU
        {
            return all();
        }
        // Beam `i` of a clockwise scan is beam `w - 1 - i` of the same
        // beams listed counter-clockwise from the last one: the set of
        // points, all that counts here, is the same.
        let (first_angle, inc) = if self.increment > 0.0 {
            (self.angle_min, self.increment)
        } else {
            (
                self.angle_min + (w - 1) as f64 * self.increment,
                -self.increment,
            )
        };
        let beam = |k: usize| if self.increment > 0.0 { k } else { w - 1 - k };
        let half = (radius / distance).asin();
        let full_turn = w as f64 * inc >= TAU - 0.5 * inc;
        // Beam position of the detection's direction, within one turn after
        // the first beam.
        let rel = wrap_angle(y.atan2(x) - first_angle).rem_euclid(TAU) / inc;
        // A window as wide as the scan (or beyond what integers hold, for
        // increments of no real scanner): every beam.
        let reach = half / inc;
        if !(rel.is_finite() && reach.is_finite()) || 2.0 * reach + 3.0 >= w as f64 || rel > 1e15 {
            return all();
        }
        let span = |centre: f64| {
            (
                (centre - half / inc).floor() as i64 - 1,
                (centre + half / inc).ceil() as i64 + 1,
            )
        };
        let (first, last) = span(rel);
        if last - first + 1 >= w as i64 {
            return all();
        }
        let n = w as i64;
        if full_turn {
            // Past the last beam is the first again (the window is shorter
            // than the turn, so no beam comes twice).
            return (first..=last)
                .filter(|&k| self.within(beam(k.rem_euclid(n) as usize), x, y, radius))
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
            count += (a..=b)
                .filter(|&k| self.within(beam(k as usize), x, y, radius))
                .count();
            next = b + 1;
        }
        count
    }

    /// Keeps the detections with at least `min_points` returns within
    /// `radius` of them (order kept; `min_points` 0 keeps all).
    pub fn retain_supported(
        &self,
        detections: &mut Vec<Detection>,
        radius: f64,
        min_points: usize,
    ) {
        if min_points == 0 {
            return;
        }
        detections.retain(|d| self.support(d.x as f64, d.y as f64, radius) >= min_points);
    }
}

/// [`Beams::support`] of a scan of `geometry`.
pub fn support(geometry: &ScanGeometry, ranges: &[f32], x: f64, y: f64, radius: f64) -> usize {
    Beams::of(geometry, ranges).support(x, y, radius)
}

/// [`Beams::retain_supported`] of a scan of `geometry`.
pub fn retain_supported(
    geometry: &ScanGeometry,
    ranges: &[f32],
    detections: &mut Vec<Detection>,
    radius: f64,
    min_points: usize,
) {
    Beams::of(geometry, ranges).retain_supported(detections, radius, min_points);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_supports_detections_on_it_and_not_off_it() {
        let g = ScanGeometry::frog();
        let ranges = vec![3.0f32; 720];
        // On the wall straight ahead: the beams within 0.4 m of (3, 0).
        // (Every beam within asin(0.4 / 3) of straight ahead ends within
        // 0.4 m of it on this wall: 2 * 0.1337 rad / 0.00436 rad ~ 61.)
        let on = support(&g, &ranges, 3.0, 0.0, 0.4);
        assert!((55..=62).contains(&on), "{on}");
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
    fn far_windows_and_infinite_discs_do_not_overflow() {
        let ranges = [2.0f32; 8];
        let tiny = Beams {
            angle_min: 0.0,
            increment: 1e-300,
            ranges: &ranges,
            near: 0.1,
        };
        assert_eq!(tiny.support(1.0, 1.0, 0.0), 0);
        let frog = ScanGeometry::frog();
        let wall = vec![3.0f32; 720];
        assert_eq!(support(&frog, &wall, 1.5e308, 1.5e308, f64::INFINITY), 720);
        assert_eq!(support(&frog, &wall, f64::INFINITY, 0.0, 1.0), 0);
    }

    #[test]
    fn beams_of_no_real_scanner_are_all_tested() {
        // A denormal increment (fuzzing found it): the window's width in
        // beams overflows; every beam is tested instead.
        let mut ranges = vec![-1e-12f32; 67];
        ranges[58] = 5.86e19;
        let beams = Beams {
            angle_min: 1.39e-308,
            increment: 2.12e-314,
            ranges: &ranges,
            near: 0.1,
        };
        assert_eq!(beams.support(7.665e20, 130960.0, 7.44e20), 1);
    }

    #[test]
    fn full_turns_count_across_the_seam() {
        let g = ScanGeometry::centred(360, TAU, 0.1, 12.0, 0.4).unwrap();
        let ranges = vec![2.0f32; 360];
        // A round room: the same count behind the sensor, across the seam
        // where the last beam meets the first, as straight ahead.
        let ahead = support(&g, &ranges, 2.0, 0.0, 0.4);
        assert!(ahead > 10, "{ahead}");
        for (x, y) in [(-2.0, 0.0), (0.0, 2.0), (0.0, -2.0)] {
            assert!(
                support(&g, &ranges, x, y, 0.4).abs_diff(ahead) <= 1,
                "({x}, {y})"
            );
        }
    }
}
