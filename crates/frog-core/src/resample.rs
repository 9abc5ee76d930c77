//! Fitting scans from any scanner to a model's beams.
//!
//! A model is trained for one sensor (its [`ScanGeometry`]: beam count,
//! first angle, increment). A live scan may come from another: finer or
//! coarser beams, a wider or narrower field of view, a full turn, beams
//! running clockwise. A [`ResamplePlan`] maps such a scan onto one or more
//! *windows* of the model's geometry:
//!
//! - Each model beam takes the range of the **nearest** scan beam in
//!   direction (never an interpolation, so no phantom point appears between
//!   the two sides of a depth edge). Model beams no scan beam covers read
//!   `+inf` (no return), which normalises to "nothing there".
//! - A scan no wider than the model gets one window, centred on the scan.
//! - A wider scan gets overlapping windows, their centres at most half the
//!   model's field of view apart, so every direction at least a quarter of
//!   the model's field of view from the scan's edges (every direction, for
//!   a full turn, which wraps) lies within a quarter of the model's field
//!   of view of some window's centre; the scan's own edges sit at a
//!   window's edge, as on the model's own sensor. Detections from each window are
//!   rotated into the scan's frame and merged by the same greedy NMS the
//!   detector uses ([`crate::ppn::nms`]).
//! - A scan with the model's own geometry (up to float rounding of the
//!   message's `f32` angles) maps by the identity: no copy, no rotation, no
//!   second NMS, so its detections are bit for bit those of offline
//!   detection on the same ranges.

use crate::ppn::nms;
use crate::scans::Detection;
use crate::ScanGeometry;
use std::f64::consts::TAU;

/// Most beams a scan may claim (a 10^7-beam message is 40 MB of ranges).
pub const MAX_SCAN_BEAMS: usize = 10_000_000;

/// Index meaning "no scan beam here".
const NO_BEAM: u32 = u32::MAX;

/// Why a scan cannot be used. Each variant is one cause, so a caller can
/// report each cause once per interval instead of once per scan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScanLayoutError {
    #[error("the scan has no ranges")]
    Empty,
    #[error("angle_increment is {0}: it must be finite and non-zero")]
    BadIncrement(f64),
    #[error("{field} is {value}: it must be finite and within ±4π")]
    BadAngle { field: &'static str, value: f64 },
    #[error(
        "the scan claims {claimed} beams from angle_min to angle_max but carries {found} ranges"
    )]
    ShorterThanClaimed { claimed: u64, found: usize },
    #[error("{0} beams is more than the {MAX_SCAN_BEAMS} a scan may have")]
    TooManyBeams(usize),
    #[error("{count} beams {increment} rad apart span more than one turn")]
    MoreThanOneTurn { count: usize, increment: f64 },
}

/// Cause names for rate-limited reporting: one per [`ScanLayoutError`] variant.
impl ScanLayoutError {
    /// A short fixed name of the cause (not of the values).
    pub fn cause(&self) -> &'static str {
        match self {
            Self::Empty => "empty scan",
            Self::BadIncrement(_) => "bad angle_increment",
            Self::BadAngle { .. } => "bad angle",
            Self::ShorterThanClaimed { .. } => "ranges shorter than claimed",
            Self::TooManyBeams(_) => "too many beams",
            Self::MoreThanOneTurn { .. } => "more than one turn",
        }
    }
}

/// Where the beams of one incoming scan point: beam `i` at
/// `angle_min + i * increment` (the increment may be negative), covering
/// `count * |increment|` radians (not `angle_max - angle_min`, which is one
/// increment short).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanLayout {
    count: usize,
    angle_min: f64,
    increment: f64,
}

impl ScanLayout {
    /// A layout of `count` beams, validated.
    pub fn new(count: usize, angle_min: f64, increment: f64) -> Result<Self, ScanLayoutError> {
        if count == 0 {
            return Err(ScanLayoutError::Empty);
        }
        if count > MAX_SCAN_BEAMS {
            return Err(ScanLayoutError::TooManyBeams(count));
        }
        if !angle_min.is_finite() || angle_min.abs() > 2.0 * TAU {
            return Err(ScanLayoutError::BadAngle {
                field: "angle_min",
                value: angle_min,
            });
        }
        if !increment.is_finite() || increment == 0.0 || increment.abs() < 1e-12 {
            return Err(ScanLayoutError::BadIncrement(increment));
        }
        // A last beam repeating the first's direction is allowed (some
        // 360-degree drivers publish `increment = 2π / (count - 1)`).
        // An increment of more than a turn is no scanner (one beam whose
        // sector would wrap round itself).
        if (count - 1) as f64 * increment.abs() > TAU * (1.0 + 1e-6)
            || increment.abs() > TAU * (1.0 + 1e-6)
        {
            return Err(ScanLayoutError::MoreThanOneTurn { count, increment });
        }
        Ok(Self {
            count,
            angle_min,
            increment,
        })
    }

    /// The layout of a `sensor_msgs/LaserScan` carrying `ranges_len`
    /// ranges. The message claims `round((angle_max - angle_min) /
    /// angle_increment) + 1` beams; fewer ranges than that is an error (the
    /// geometry would be wrong), more are used (the field of view is
    /// `ranges_len * angle_increment`).
    pub fn from_laser_scan(
        angle_min: f32,
        angle_max: f32,
        angle_increment: f32,
        ranges_len: usize,
    ) -> Result<Self, ScanLayoutError> {
        let (lo, hi, inc) = (angle_min as f64, angle_max as f64, angle_increment as f64);
        if ranges_len == 0 {
            return Err(ScanLayoutError::Empty);
        }
        if !lo.is_finite() {
            return Err(ScanLayoutError::BadAngle {
                field: "angle_min",
                value: lo,
            });
        }
        if !hi.is_finite() {
            return Err(ScanLayoutError::BadAngle {
                field: "angle_max",
                value: hi,
            });
        }
        if !inc.is_finite() || inc == 0.0 {
            return Err(ScanLayoutError::BadIncrement(inc));
        }
        let steps = ((hi - lo) / inc).round();
        // A negative step count (angle_max on the wrong side) claims one beam.
        let claimed = if steps > 0.0 {
            (steps.min(1e18) as u64).saturating_add(1)
        } else {
            1
        };
        if (ranges_len as u64) < claimed {
            return Err(ScanLayoutError::ShorterThanClaimed {
                claimed,
                found: ranges_len,
            });
        }
        Self::new(ranges_len, lo, inc)
    }

    /// Beams.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Direction of beam 0 (radians).
    pub fn angle_min(&self) -> f64 {
        self.angle_min
    }

    /// Signed angle between consecutive beams (radians).
    pub fn increment(&self) -> f64 {
        self.increment
    }

    /// Field of view, `count * |increment|`.
    pub fn fov(&self) -> f64 {
        self.count as f64 * self.increment.abs()
    }

    /// Whether the beams go all the way round (the last beam's sector
    /// touches the first's).
    pub fn is_full_turn(&self) -> bool {
        self.fov() >= TAU - 0.5 * self.increment.abs()
    }

    /// The beam nearest `direction` (radians, any turn), or `None` when
    /// no beam lies within half an increment of it (outside a partial
    /// scan). A full turn always gives its nearest beam, up to three
    /// quarters of an increment away where its last sector is short.
    pub fn nearest_beam(&self, direction: f64) -> Option<usize> {
        // Position in beams from the first, one turn being `beams_per_turn`
        // (directions a turn apart are the same direction).
        let beams_per_turn = TAU / self.increment.abs();
        let offset = ((direction - self.angle_min) / self.increment).rem_euclid(beams_per_turn);
        let count = self.count as f64;
        if !self.is_full_turn() {
            // Beams within half an increment, or the first a turn on.
            let i = offset.round();
            return if i < count {
                Some(i as usize)
            } else if beams_per_turn - offset < 0.5 {
                Some(0)
            } else {
                None
            };
        }
        // A full turn's last beam and the first a turn on are a little
        // more or a little less than an increment apart (`count *
        // |increment|` within an increment of 2π either way; overlapping
        // drivers publish 2π / (count - 1)), so "round and wrap" hands
        // directions by the seam to the farther of the two. The nearest of
        // the beams around `offset` (this turn's and the next's), by
        // distance around the circle; ties to the first listed.
        let around = |k: f64| {
            let d = (offset - k).rem_euclid(beams_per_turn);
            d.min(beams_per_turn - d)
        };
        let mut best = (f64::INFINITY, 0usize);
        for k in [
            offset.round(),
            0.0,
            count - 1.0,
            (offset + beams_per_turn).round(),
        ] {
            if (0.0..count).contains(&k) && around(k) < best.0 {
                best = (around(k), k as usize);
            }
        }
        Some(best.1)
    }

    /// The scanner's axis: halfway between the first and last beams.
    fn centre(&self) -> f64 {
        self.angle_min + (self.count - 1) as f64 * self.increment / 2.0
    }
}

/// How one scan layout maps onto a model's beams: the windows, and for
/// each the scan beam every model beam reads.
#[derive(Debug, Clone)]
pub struct ResamplePlan {
    layout: ScanLayout,
    model_beams: usize,
    /// Rotation from each window's model frame into the scan's frame.
    rotations: Vec<f64>,
    /// `rotations.len() * model_beams` scan beam indices, or [`NO_BEAM`];
    /// empty for the identity.
    source: Vec<u32>,
}

impl ResamplePlan {
    /// The plan for scans of `layout` fed to a model of geometry `model`.
    pub fn new(layout: ScanLayout, model: &ScanGeometry) -> Self {
        let w = model.num_beams();
        let model_inc = model.angle_increment();
        // Identity: same count, and first beam and last beam agree with the
        // model's to a thousandth of a beam (the message's angles are f32).
        let tolerance = 1e-3 * model_inc;
        if layout.count == w
            && (layout.angle_min - model.angle_min()).abs() <= tolerance
            && ((layout.increment - model_inc) * w as f64).abs() <= tolerance
        {
            return Self {
                layout,
                model_beams: w,
                rotations: vec![0.0],
                source: Vec::new(),
            };
        }
        let model_fov = model.fov();
        // Axes (halfway between first and last beams) are aligned, so a
        // scan described clockwise maps onto the model's beams exactly.
        let model_centre = model.angle_min() + (w - 1) as f64 * model_inc / 2.0;
        let scan_fov = layout.fov();
        let full_turn = layout.is_full_turn();
        let centres: Vec<f64> = if scan_fov <= model_fov + 0.5 * layout.increment.abs() {
            vec![layout.centre()]
        } else if full_turn {
            let n = (TAU / (model_fov / 2.0) - 1e-9).ceil().max(1.0) as usize;
            (0..n)
                .map(|k| layout.centre() + k as f64 * TAU / n as f64)
                .collect()
        } else {
            let spread = scan_fov - model_fov;
            let n = (spread / (model_fov / 2.0) - 1e-9).ceil().max(1.0) as usize + 1;
            let first = layout.centre() - layout.increment.signum() * spread / 2.0;
            let step = layout.increment.signum() * spread / (n - 1) as f64;
            (0..n).map(|k| first + k as f64 * step).collect()
        };
        // Each window is turned by less than half a scan beam so that its
        // first beam points exactly along a scan beam: at equal (or integer
        // multiple) resolutions every model beam then reads a beam in its
        // own direction, none read twice or skipped.
        let rotations: Vec<f64> = centres
            .iter()
            .map(|c| {
                let rotation = c - model_centre;
                let offset = (model.angle_min() + rotation - layout.angle_min) / layout.increment;
                let rotation = rotation + (offset.round() - offset) * layout.increment;
                // Below a thousandth of a beam (f32 angles of a message) a
                // turn is rounding, not geometry: none, so no rotation
                // touches the detections' bits.
                if rotation.abs() <= tolerance {
                    0.0
                } else {
                    rotation
                }
            })
            .collect();
        let mut source = Vec::with_capacity(rotations.len() * w);
        for &rotation in &rotations {
            for j in 0..w {
                let direction = model.beam_angle(j) + rotation;
                source.push(layout.nearest_beam(direction).map_or(NO_BEAM, |i| i as u32));
            }
        }
        Self {
            layout,
            model_beams: w,
            rotations,
            source,
        }
    }

    /// The scan layout this plan is for.
    pub fn layout(&self) -> &ScanLayout {
        &self.layout
    }

    /// Whether scans pass through unchanged (the model's own geometry).
    pub fn is_identity(&self) -> bool {
        self.source.is_empty()
    }

    /// Model-sized windows per scan.
    pub fn windows(&self) -> usize {
        self.rotations.len()
    }

    /// Rotation (radians) from window `k`'s model frame into the scan's frame.
    pub fn rotation(&self, k: usize) -> f64 {
        self.rotations[k]
    }

    /// The scan beam model beam `j` of window `k` reads (`None`: no beam,
    /// `+inf`).
    pub fn source_beam(&self, k: usize, j: usize) -> Option<usize> {
        if self.is_identity() {
            return Some(j);
        }
        match self.source[k * self.model_beams + j] {
            NO_BEAM => None,
            i => Some(i as usize),
        }
    }

    /// Writes the `windows() * model_beams` model ranges of `ranges` (one
    /// scan of this plan's layout) into `out`, resizing it.
    pub fn fill(&self, ranges: &[f32], out: &mut Vec<f32>) -> Result<(), ScanLayoutError> {
        if ranges.len() != self.layout.count {
            return Err(ScanLayoutError::ShorterThanClaimed {
                claimed: self.layout.count as u64,
                found: ranges.len(),
            });
        }
        out.clear();
        if self.is_identity() {
            out.extend_from_slice(ranges);
        } else {
            out.extend(self.source.iter().map(|&i| match i {
                NO_BEAM => f32::INFINITY,
                i => ranges[i as usize],
            }));
        }
        Ok(())
    }

    /// Detections of the whole scan, in its frame, from each window's
    /// detections (in the model's frame, by descending score): rotated,
    /// then merged by greedy NMS at `nms_distance` in descending score
    /// order (ties: earlier window first). The identity passes its one
    /// window through untouched.
    pub fn merge(&self, per_window: &[Vec<Detection>], nms_distance: f64) -> Vec<Detection> {
        if self.is_identity() || per_window.len() == 1 && self.rotations[0] == 0.0 {
            return per_window.first().cloned().unwrap_or_default();
        }
        let mut all: Vec<Detection> = Vec::new();
        for (dets, &rotation) in per_window.iter().zip(&self.rotations) {
            let (sin, cos) = rotation.sin_cos();
            all.extend(dets.iter().map(|d| {
                let (x, y) = (d.x as f64, d.y as f64);
                Detection {
                    score: d.score,
                    x: (x * cos - y * sin) as f32,
                    y: (x * sin + y * cos) as f32,
                }
            }));
        }
        if per_window.len() == 1 {
            return all;
        }
        // Stable: equal scores keep window order.
        all.sort_by(|a, b| b.score.total_cmp(&a.score));
        nms(&all, nms_distance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn frog() -> ScanGeometry {
        ScanGeometry::frog()
    }

    #[test]
    fn own_geometry_from_f32_message_is_identity() {
        let g = frog();
        let layout = ScanLayout::from_laser_scan(
            g.angle_min() as f32,
            (g.angle_min() + 719.0 * g.angle_increment()) as f32,
            g.angle_increment() as f32,
            720,
        )
        .unwrap();
        let plan = ResamplePlan::new(layout, &g);
        assert!(plan.is_identity());
        let ranges: Vec<f32> = (0..720).map(|i| i as f32).collect();
        let mut out = Vec::new();
        plan.fill(&ranges, &mut out).unwrap();
        assert_eq!(out, ranges);
    }

    #[test]
    fn shorter_than_claimed_and_bad_values_are_refused() {
        assert_eq!(
            ScanLayout::from_laser_scan(-1.0, 1.0, 0.01, 100).unwrap_err(),
            ScanLayoutError::ShorterThanClaimed {
                claimed: 201,
                found: 100
            }
        );
        assert!(matches!(
            ScanLayout::from_laser_scan(-1.0, 1.0, 0.0, 100),
            Err(ScanLayoutError::BadIncrement(_))
        ));
        assert!(matches!(
            ScanLayout::from_laser_scan(f32::NAN, 1.0, 0.01, 300),
            Err(ScanLayoutError::BadAngle { .. })
        ));
        assert!(matches!(
            ScanLayout::from_laser_scan(-1.0, f32::INFINITY, 0.01, 300),
            Err(ScanLayoutError::BadAngle { .. })
        ));
        assert!(matches!(
            ScanLayout::from_laser_scan(0.0, 1.0, f32::NAN, 300),
            Err(ScanLayoutError::BadIncrement(_))
        ));
        assert_eq!(
            ScanLayout::from_laser_scan(0.0, 1.0, 0.01, 0).unwrap_err(),
            ScanLayoutError::Empty
        );
        assert!(matches!(
            ScanLayout::new(1000, 0.0, 0.1),
            Err(ScanLayoutError::MoreThanOneTurn { .. })
        ));
        // One beam "100 rad wide" is no scanner either.
        assert!(matches!(
            ScanLayout::new(1, 0.0, 100.0),
            Err(ScanLayoutError::MoreThanOneTurn { .. })
        ));
        assert!(ScanLayout::new(1, 0.0, TAU).is_ok());
        assert!(matches!(
            ScanLayout::new(MAX_SCAN_BEAMS + 1, 0.0, 1e-9),
            Err(ScanLayoutError::TooManyBeams(_))
        ));
    }

    #[test]
    fn twice_the_beams_reads_every_other_beam() {
        let g = frog();
        let layout = ScanLayout::new(1440, g.angle_min(), g.angle_increment() / 2.0).unwrap();
        let plan = ResamplePlan::new(layout, &g);
        assert_eq!(plan.windows(), 1);
        // The axes differ by a quarter of a model beam; the window turns by
        // half a scan beam at most and then reads every other beam.
        assert!(plan.rotation(0).abs() <= g.angle_increment() / 2.0 + 1e-12);
        let first = plan.source_beam(0, 0).unwrap();
        assert!(first <= 1);
        for j in 0..719 {
            assert_eq!(plan.source_beam(0, j), Some(first + 2 * j));
        }
    }

    #[test]
    fn clockwise_scan_is_read_backwards() {
        let g = frog();
        // Beam 0 points left, beams run clockwise: the same directions reversed.
        let inc = g.angle_increment();
        let layout = ScanLayout::new(720, g.angle_min() + 719.0 * inc, -inc).unwrap();
        let plan = ResamplePlan::new(layout, &g);
        assert_eq!(plan.windows(), 1);
        assert_eq!(plan.rotation(0), 0.0);
        for j in 0..720 {
            assert_eq!(plan.source_beam(0, j), Some(719 - j));
        }
    }

    #[test]
    fn full_turn_gets_four_overlapping_windows_and_wraps() {
        let g = frog();
        let layout = ScanLayout::new(360, -PI, TAU / 360.0).unwrap();
        assert!(layout.is_full_turn());
        let plan = ResamplePlan::new(layout, &g);
        assert_eq!(plan.windows(), 4);
        for k in 0..4 {
            for j in 0..720 {
                // Every model beam reads a beam within half a scan beam of it.
                let i = plan.source_beam(k, j).expect("full turn covers all");
                let want = g.beam_angle(j) + plan.rotation(k);
                let got = -PI + i as f64 * TAU / 360.0;
                let diff = crate::geometry::wrap_angle(want - got).abs();
                assert!(diff <= 0.5 * TAU / 360.0 + 1e-9, "{k} {j}: {diff}");
            }
        }
    }

    #[test]
    fn short_last_sector_of_a_full_turn_reads_the_nearer_beam() {
        // 100 beams covering 2π less 0.4 of a beam: still a full turn, but
        // the gap between the last beam and the first (a turn on) is 1.4
        // increments, so "round and wrap" would give the first beam
        // directions 0.5-0.7 beams past the last.
        let inc = TAU / 100.4;
        let layout = ScanLayout::new(100, 0.0, inc).unwrap();
        assert!(layout.is_full_turn());
        assert_eq!(layout.nearest_beam(99.6 * inc), Some(99));
        assert_eq!(layout.nearest_beam(99.75 * inc), Some(0));
        assert_eq!(layout.nearest_beam(-0.3 * inc), Some(0));
        assert_eq!(layout.nearest_beam(-0.75 * inc), Some(99));
        assert_eq!(layout.nearest_beam(TAU + 3.2 * inc), Some(3));
        // Overlapping: 100 beams over 2π and half a beam (the last beam's
        // successor, a turn on, is beam 0 half an increment later).
        let inc = TAU / 99.5;
        let layout = ScanLayout::new(100, 0.0, inc).unwrap();
        assert_eq!(layout.nearest_beam(99.2 * inc), Some(99));
        assert_eq!(layout.nearest_beam(99.4 * inc), Some(0));
        assert_eq!(layout.nearest_beam(-0.2 * inc), Some(0));
        // Two beams 4 rad apart (8 rad: more than a turn, less than a
        // turn and an increment): 5.6 rad is 1.6 from beam 1, 0.68 from 0.
        let layout = ScanLayout::new(2, 0.0, 4.0).unwrap();
        assert!(layout.is_full_turn());
        assert_eq!(layout.nearest_beam(5.6), Some(0));
        assert_eq!(layout.nearest_beam(4.5), Some(1));
        // A partial scan: past either end by less than half a beam reads the
        // end beam; further, nothing; a turn away counts as the same place.
        let layout = ScanLayout::new(10, 0.0, 0.1).unwrap();
        assert_eq!(layout.nearest_beam(0.94), Some(9));
        assert_eq!(layout.nearest_beam(0.96), None);
        assert_eq!(layout.nearest_beam(-0.04), Some(0));
        assert_eq!(layout.nearest_beam(-0.06), None);
        assert_eq!(layout.nearest_beam(0.51 - TAU), Some(5));
        // Clockwise: beam i at -0.1 i.
        let layout = ScanLayout::new(10, 0.0, -0.1).unwrap();
        assert_eq!(layout.nearest_beam(-0.31), Some(3));
        assert_eq!(layout.nearest_beam(0.04), Some(0));
        assert_eq!(layout.nearest_beam(0.06), None);
    }

    #[test]
    fn wide_partial_scan_windows_stay_inside() {
        let g = frog();
        let inc = (270f64).to_radians() / 1080.0;
        let layout = ScanLayout::new(1080, -(135f64).to_radians(), inc).unwrap();
        let plan = ResamplePlan::new(layout, &g);
        assert_eq!(plan.windows(), 2);
        assert!((plan.rotation(0) + PI / 4.0).abs() < 1e-9);
        assert!((plan.rotation(1) - PI / 4.0).abs() < 1e-9);
        // Windows lie inside the scan: every model beam has a source.
        for k in 0..2 {
            for j in 0..720 {
                assert!(plan.source_beam(k, j).is_some());
            }
        }
    }

    #[test]
    fn narrow_scan_pads_with_no_return() {
        let g = frog();
        let inc = g.angle_increment();
        let layout = ScanLayout::new(360, -PI / 4.0, inc).unwrap();
        let plan = ResamplePlan::new(layout, &g);
        let ranges = vec![2.0f32; 360];
        let mut out = Vec::new();
        plan.fill(&ranges, &mut out).unwrap();
        assert_eq!(out.len(), 720);
        assert!(out[..170].iter().all(|r| r.is_infinite()));
        assert!(out[190..530].iter().all(|&r| r == 2.0));
        assert!(out[550..].iter().all(|r| r.is_infinite()));
    }

    #[test]
    fn merge_rotates_and_suppresses_duplicates() {
        let g = frog();
        let layout = ScanLayout::new(360, -PI, TAU / 360.0).unwrap();
        let plan = ResamplePlan::new(layout, &g);
        let r0 = plan.rotation(0);
        // One person seen by two windows: straight ahead of window 0 and
        // 90 degrees left in window 3 (rotation r0 - 90 degrees... i.e. the
        // same world point), plus a lone detection.
        let world = (3.0 * r0.cos(), 3.0 * r0.sin());
        let in_window = |k: usize, score: f32| {
            let r = -plan.rotation(k);
            Detection {
                score,
                x: (world.0 * r.cos() - world.1 * r.sin()) as f32,
                y: (world.0 * r.sin() + world.1 * r.cos()) as f32,
            }
        };
        let per_window = vec![
            vec![in_window(0, 0.9)],
            vec![in_window(1, 0.6)],
            vec![],
            vec![Detection {
                score: 0.7,
                x: 1.0,
                y: 0.0,
            }],
        ];
        let merged = plan.merge(&per_window, 0.8);
        assert_eq!(merged.len(), 2);
        assert_eq!(merged[0].score, 0.9);
        assert!((merged[0].x as f64 - world.0).abs() < 1e-5);
        assert!((merged[0].y as f64 - world.1).abs() < 1e-5);
        assert_eq!(merged[1].score, 0.7);
        let r3 = plan.rotation(3);
        assert!((merged[1].x as f64 - r3.cos()).abs() < 1e-6);
    }
}
