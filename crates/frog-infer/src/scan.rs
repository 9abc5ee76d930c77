//! [`LaserScanDetector`]: a [`Detector`] for scans from any scanner, the
//! way the ROS node gets them (geometry per message).
//!
//! Scans are fitted to the model's beams by [`frog_core::resample`]
//! (nearest beam, overlapping windows for wide and 360-degree scans, merged
//! by NMS); plans are cached per layout, so a steady stream of one
//! scanner's scans costs one plan.

use crate::detector::{DetectError, Detector};
use frog_core::resample::{ResamplePlan, ScanLayout, ScanLayoutError};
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

/// A [`Detector`] taking scans of any layout.
pub struct LaserScanDetector {
    detector: Detector,
    /// Most recently used first.
    plans: Vec<(LayoutKey, ResamplePlan)>,
    windows: Vec<f32>,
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
        }
    }

    /// The wrapped detector (model, geometry, thresholds).
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Detections of one `sensor_msgs/LaserScan` (its `angle_min`,
    /// `angle_max`, `angle_increment` and `ranges`), in the scan's frame,
    /// by descending score.
    pub fn detect_laser_scan(
        &mut self,
        angle_min: f32,
        angle_max: f32,
        angle_increment: f32,
        ranges: &[f32],
    ) -> Result<Vec<Detection>, ScanError> {
        let layout =
            ScanLayout::from_laser_scan(angle_min, angle_max, angle_increment, ranges.len())?;
        self.detect_layout(layout, ranges)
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
        let per_window = if plan.windows() == 1 {
            vec![self.detector.detect(&self.windows)?]
        } else {
            let batch = self.detector.detect_batch(&self.windows)?;
            batch.iter().map(<[Detection]>::to_vec).collect()
        };
        Ok(plan.merge(&per_window, self.detector.nms_distance()))
    }
}
