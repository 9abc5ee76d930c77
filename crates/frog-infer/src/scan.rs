//! [`LaserScanDetector`]: a [`Detector`] for scans from any scanner, the
//! way the ROS node gets them (geometry per message).
//!
//! Scans are fitted to the model's beams by [`frog_core::resample`]
//! (nearest beam, overlapping windows for wide and 360-degree scans, merged
//! by NMS); plans are cached per layout, so a steady stream of one
//! scanner's scans costs one plan.

use crate::detector::{DetectError, Detector};
use frog_core::geometry::NO_RETURN_RANGE;
use frog_core::resample::{ResamplePlan, ScanLayout, ScanLayoutError};
use frog_core::support::Beams;
use frog_core::Detection;

/// Layouts remembered at once (one scanner needs one; a stream of ever
/// different layouts rebuilds plans, which is cheap, instead of growing).
const PLAN_CACHE: usize = 8;

/// Why one scan gave no detections.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// The scan cannot be used (its cause is [`ScanLayoutError::cause`]).
    #[error("unusable scan: {0}")]
    Layout(#[from] ScanLayoutError),
    /// The model failed on it.
    #[error(transparent)]
    Detect(#[from] DetectError),
}

/// The interval of ranges a `sensor_msgs/LaserScan` says it measures
/// (`range_min`, `range_max`). REP 117 and the message's own definition:
/// readings outside it are not measurements, so a reading below `min` is
/// read as invalid (`NaN`) and one above `max` as no return (`+inf`),
/// wherever such a bound is tighter than the model's own near or far
/// ([`RangeLimits::relevant_to`]: a bound that changes nothing the model
/// sees is not applied). Without this, a scanner that stops at 5 m but
/// reports 7.3 m for a stray echo would show the model a wall at 7.3 m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeLimits {
    min: Option<f32>,
    max: Option<f32>,
}

impl RangeLimits {
    /// The limits of a message, each bound on its own (drivers send
    /// `range_max = inf` for "no limit", which must not void a real
    /// `range_min`): a bound is used when finite (`min >= 0`, `max > 0`);
    /// `None` when neither is, or when both are and `max <= min` (an
    /// empty interval describes no scanner): the ranges are then used as
    /// given.
    pub fn from_laser_scan(range_min: f32, range_max: f32) -> Option<Self> {
        let min = (range_min.is_finite() && range_min >= 0.0).then_some(range_min);
        let max = (range_max.is_finite() && range_max > 0.0).then_some(range_max);
        if let (Some(lo), Some(hi)) = (min, max) {
            if hi <= lo {
                return None;
            }
        }
        (min.is_some() || max.is_some()).then_some(Self { min, max })
    }

    /// Smallest valid reading (m), if bounded.
    pub fn min(&self) -> Option<f32> {
        self.min
    }

    /// Largest valid reading (m), if bounded.
    pub fn max(&self) -> Option<f32> {
        self.max
    }

    /// The bounds of these limits that can change what a model of `near`
    /// .. `far` sees, each judged on its own; `None` when neither can (the
    /// scan is then used without a copy). SPEC 1 clips to `[near, far]`
    /// after reading `NaN` as 0 m and `+inf` as 100 m, so (for a far up to
    /// 100 m) a bound at or outside the model's interval changes nothing
    /// the model sees. It would still change support (SPEC: readings
    /// beyond `far` support a detection; read as no return they do not),
    /// so such a bound is dropped rather than applied beside one that
    /// matters: a scanner of `0.3`-`10` m on a `0.2`-`10` m model reads as
    /// the same ranges with only `0.3` applied, and its far readings
    /// support exactly as in `frog_py.Detector`.
    ///
    /// Compared at the limits' own precision (a LaserScan's `float32`): a
    /// scanner stating the model's 0.2 m states `0.2f32`, which is above
    /// `0.2f64`; compared in `f64` that bound "mattered". A model whose
    /// far lies beyond [`NO_RETURN_RANGE`] sees no return as that range,
    /// not as its far, so there a `max` always matters.
    pub fn relevant_to(&self, near: f64, far: f64) -> Option<Self> {
        let min = self.min.filter(|&m| m > near as f32);
        let max = self
            .max
            .filter(|&m| m < far as f32 || far > NO_RETURN_RANGE);
        (min.is_some() || max.is_some()).then_some(Self { min, max })
    }

    /// `ranges` as the model should see them, into `out` (cleared first;
    /// reused between scans so nothing is allocated per scan).
    pub fn apply_all(&self, ranges: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend(ranges.iter().map(|&r| self.apply(r)));
    }

    /// One reading as the model should see it.
    pub fn apply(&self, r: f32) -> f32 {
        if self.min.is_some_and(|m| r < m) {
            f32::NAN
        } else if self.max.is_some_and(|m| r > m) {
            f32::INFINITY
        } else {
            r
        }
    }
}

/// A [`Detector`] taking scans of any layout.
pub struct LaserScanDetector {
    detector: Detector,
    /// Most recently used first.
    plans: Vec<(LayoutKey, ResamplePlan)>,
    windows: Vec<f32>,
    /// The scan with its range limits applied (reused between scans).
    limited: Vec<f32>,
}

/// Exact identity of a layout: equal keys, equal plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct LayoutKey {
    count: usize,
    angle_min: u64,
    increment: u64,
}

impl LaserScanDetector {
    /// Wraps a loaded detector.
    pub fn new(detector: Detector) -> Self {
        Self {
            detector,
            plans: Vec::with_capacity(PLAN_CACHE),
            windows: Vec::new(),
            limited: Vec::new(),
        }
    }

    /// The wrapped detector (model, geometry, thresholds).
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Detections of one `sensor_msgs/LaserScan` (its `angle_min`,
    /// `angle_max`, `angle_increment`, `ranges` and, when given, its
    /// `range_min` / `range_max` as [`RangeLimits`]), in the scan's frame,
    /// by descending score.
    pub fn detect_laser_scan(
        &mut self,
        angle_min: f32,
        angle_max: f32,
        angle_increment: f32,
        limits: Option<RangeLimits>,
        ranges: &[f32],
    ) -> Result<Vec<Detection>, ScanError> {
        let layout =
            ScanLayout::from_laser_scan(angle_min, angle_max, angle_increment, ranges.len())?;
        let geometry = self.detector.geometry();
        match limits.and_then(|l| l.relevant_to(geometry.near(), geometry.far())) {
            Some(limits) => {
                let mut limited = std::mem::take(&mut self.limited);
                limits.apply_all(ranges, &mut limited);
                let result = self.detect_layout(layout, &limited);
                self.limited = limited;
                result
            }
            None => self.detect_layout(layout, ranges),
        }
    }

    /// Detections of one scan of `layout`.
    pub fn detect_layout(
        &mut self,
        layout: ScanLayout,
        ranges: &[f32],
    ) -> Result<Vec<Detection>, ScanError> {
        let key = LayoutKey {
            count: layout.count(),
            angle_min: layout.angle_min().to_bits(),
            increment: layout.increment().to_bits(),
        };
        let at = match self.plans.iter().position(|(k, _)| *k == key) {
            Some(at) => at,
            None => {
                if self.plans.len() == PLAN_CACHE {
                    self.plans.pop();
                }
                let plan = ResamplePlan::new(layout, self.detector.geometry());
                self.plans.insert(0, (key, plan));
                0
            }
        };
        if at != 0 {
            let entry = self.plans.remove(at);
            self.plans.insert(0, entry);
        }
        let plan = &self.plans[0].1;
        if plan.is_identity() {
            if ranges.len() != layout.count() {
                return Err(ScanLayoutError::ShorterThanClaimed {
                    claimed: layout.count() as u64,
                    found: ranges.len(),
                }
                .into());
            }
            return Ok(self.detector.detect(ranges)?);
        }
        plan.fill(ranges, &mut self.windows)?;
        // Support is counted in the scan itself, not in its resampled
        // windows: a coarse scanner's one return fills several model beams
        // there (nearest beam), which would support anything.
        let per_window = if plan.windows() == 1 {
            vec![self.detector.detect_unsupported(&self.windows)?]
        } else {
            let batch = self.detector.detect_batch_unsupported(&self.windows)?;
            batch.iter().map(<[Detection]>::to_vec).collect()
        };
        let mut merged = plan.merge(&per_window, self.detector.nms_distance());
        let g = self.detector.geometry();
        let scan = Beams {
            angle_min: layout.angle_min(),
            increment: layout.increment(),
            ranges,
            near: g.near(),
        };
        // The calibration counts support in the model's beams. A scan whose
        // increment is the model's up to float32 angles counts as it (so
        // the model's own scanner, described clockwise, gives `detect`'s
        // bits).
        let ratio = (layout.increment() / g.angle_increment()).abs();
        let support_scale = if (ratio - 1.0).abs() < 1e-4 {
            1.0
        } else {
            ratio
        };
        self.detector.finish(&scan, support_scale, &mut merged);
        Ok(merged)
    }
}

#[cfg(test)]
mod tests {
    use super::{RangeLimits, NO_RETURN_RANGE};

    #[test]
    fn limits_need_a_finite_non_negative_interval() {
        assert!(RangeLimits::from_laser_scan(0.02, 30.0).is_some());
        assert!(RangeLimits::from_laser_scan(0.0, 0.5).is_some());
        for (min, max) in [
            (f32::NAN, f32::NAN),
            (-1.0, f32::INFINITY),
            (f32::NEG_INFINITY, 0.0),
            (5.0, 5.0),
            (6.0, 5.0),
        ] {
            assert_eq!(RangeLimits::from_laser_scan(min, max), None, "{min} {max}");
        }
        // Each bound on its own: an unbounded `range_max` keeps `range_min`.
        let only_min = RangeLimits::from_laser_scan(0.5, f32::INFINITY).unwrap();
        assert_eq!((only_min.min(), only_min.max()), (Some(0.5), None));
        assert!(only_min.apply(0.4).is_nan());
        assert_eq!(only_min.apply(1e6), 1e6);
        for min in [f32::NAN, -0.1, f32::NEG_INFINITY] {
            let only_max = RangeLimits::from_laser_scan(min, 30.0).unwrap();
            assert_eq!((only_max.min(), only_max.max()), (None, Some(30.0)));
            assert_eq!(only_max.apply(0.0), 0.0);
            assert_eq!(only_max.apply(31.0), f32::INFINITY);
        }
    }

    #[test]
    fn readings_outside_the_limits_become_invalid_or_no_return() {
        let l = RangeLimits::from_laser_scan(0.5, 5.0).unwrap();
        assert!(l.apply(0.49).is_nan());
        assert!(l.apply(0.0).is_nan());
        assert!(l.apply(-1.0).is_nan());
        assert_eq!(l.apply(0.5), 0.5);
        assert_eq!(l.apply(3.0), 3.0);
        assert_eq!(l.apply(5.0), 5.0);
        assert_eq!(l.apply(5.01), f32::INFINITY);
        assert_eq!(l.apply(f32::INFINITY), f32::INFINITY);
        // -inf (too close, REP 117) is below any minimum: invalid, as SPEC 1 reads it anyway.
        assert!(l.apply(f32::NEG_INFINITY).is_nan());
        assert!(l.apply(f32::NAN).is_nan());
    }

    #[test]
    fn limits_wider_than_the_model_change_nothing() {
        let wide = RangeLimits::from_laser_scan(0.02, 30.0).unwrap();
        assert!(wide.relevant_to(0.2, 10.0).is_none());
        let exact = RangeLimits::from_laser_scan(0.0, 10.0).unwrap();
        assert!(exact.relevant_to(0.2, 10.0).is_none());
        assert!(RangeLimits::from_laser_scan(0.3, 30.0)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .is_some());
        assert!(RangeLimits::from_laser_scan(0.0, 8.0)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .is_some());
        assert!(RangeLimits::from_laser_scan(0.1, f32::INFINITY)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .is_none());
        assert!(RangeLimits::from_laser_scan(f32::NAN, 8.0)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .is_some());
        // The model's own interval, as a float32 message states it
        // (0.2f32 > 0.2f64): nothing to apply.
        assert!(RangeLimits::from_laser_scan(0.2, 10.0)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .is_none());
        assert!(RangeLimits::from_laser_scan(0.1, 5.6)
            .unwrap()
            .relevant_to(0.1, 5.6)
            .is_none());
        // One float32 step inside is a tighter bound (positive floats:
        // the next bit pattern is the next float).
        assert!(
            RangeLimits::from_laser_scan(f32::from_bits(0.2f32.to_bits() + 1), 10.0)
                .unwrap()
                .relevant_to(0.2, 10.0)
                .is_some()
        );
        assert!(
            RangeLimits::from_laser_scan(0.2, f32::from_bits(10.0f32.to_bits() - 1))
                .unwrap()
                .relevant_to(0.2, 10.0)
                .is_some()
        );
    }

    #[test]
    fn each_bound_is_applied_only_where_it_matters_on_its_own() {
        let near_only = RangeLimits::from_laser_scan(0.3, 10.0)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .unwrap();
        assert_eq!((near_only.min(), near_only.max()), (Some(0.3), None));
        assert!(near_only.apply(0.25).is_nan());
        // Beyond the model's far but kept: it still supports (SPEC).
        assert_eq!(near_only.apply(12.0), 12.0);
        let far_only = RangeLimits::from_laser_scan(0.2, 8.0)
            .unwrap()
            .relevant_to(0.2, 10.0)
            .unwrap();
        assert_eq!((far_only.min(), far_only.max()), (None, Some(8.0)));
        assert_eq!(far_only.apply(0.1), 0.1);
        assert_eq!(far_only.apply(9.0), f32::INFINITY);
        let both = RangeLimits::from_laser_scan(0.3, 8.0).unwrap();
        assert_eq!(both.relevant_to(0.2, 10.0), Some(both));
        assert_eq!(
            RangeLimits::from_laser_scan(0.1, 12.0)
                .unwrap()
                .relevant_to(0.2, 10.0),
            None
        );
        // A model reaching beyond 100 m reads no return as 100 m (SPEC 1),
        // so even a wider range_max changes what it sees: applied.
        let wide = RangeLimits::from_laser_scan(0.3, 200.0).unwrap();
        assert_eq!(wide.relevant_to(0.2, 150.0), Some(wide));
        let seen = |r| frog_core::geometry::normalize_range(r, 0.2, 150.0);
        assert_ne!(seen(wide.apply(250.0)), seen(250.0));
    }

    proptest::proptest! {
        /// Any model interval, stated back as float32 limits, or wider:
        /// nothing to apply; strictly inside at float32 precision: applied.
        #[test]
        fn limits_matter_exactly_when_tighter_at_float32(near in 0.0f64..5.0, span in 0.01f64..95.0, wider in 0.0f32..1.0) {
            let far = near + span;
            let stated = RangeLimits::from_laser_scan(near as f32, far as f32).unwrap();
            proptest::prop_assert!(stated.relevant_to(near, far).is_none());
            let wide = RangeLimits::from_laser_scan((near as f32 - wider).max(0.0), far as f32 + wider).unwrap();
            proptest::prop_assert!(wide.relevant_to(near, far).is_none());
            let inside = RangeLimits::from_laser_scan(f32::from_bits((near as f32).to_bits() + 1), far as f32).unwrap();
            proptest::prop_assert!(inside.relevant_to(near, far).is_some());
        }

        /// The relevant bounds show the model exactly what all the bounds
        /// do (SPEC 1 normalisation), and leave every reading the dropped
        /// bounds would have changed as it was.
        #[test]
        fn relevant_bounds_change_nothing_the_model_sees(
            near in 0.0f64..5.0, span in 0.01f64..200.0,
            lo in -1.0f32..250.0, hi in 0.0f32..250.0,
            r in proptest::prop_oneof![-1.0f32..300.0, proptest::strategy::Just(f32::INFINITY), proptest::strategy::Just(f32::NAN)],
        ) {
            let far = near + span;
            let Some(all) = RangeLimits::from_laser_scan(lo, hi) else { return Ok(()); };
            let seen = |x: f32| frog_core::geometry::normalize_range(x, near, far).to_bits();
            match all.relevant_to(near, far) {
                None => proptest::prop_assert_eq!(seen(all.apply(r)), seen(r)),
                Some(some) => {
                    proptest::prop_assert_eq!(seen(some.apply(r)), seen(all.apply(r)));
                    proptest::prop_assert!(some.min().is_none_or(|m| m > near as f32));
                    proptest::prop_assert!(some.max().is_none_or(|m| m < far as f32 || far > NO_RETURN_RANGE));
                    proptest::prop_assert!(some.min().is_none() || some.min() == all.min());
                    proptest::prop_assert!(some.max().is_none() || some.max() == all.max());
                    let dropped_max = all.max().is_some() && some.max().is_none();
                    if dropped_max && r.is_finite() && some.min().is_none_or(|m| r >= m) {
                        proptest::prop_assert_eq!(some.apply(r).to_bits(), r.to_bits());
                    }
                }
            }
        }
    }
}
