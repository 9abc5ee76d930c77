//! Recall and precision per range bin (distance from the sensor), at one
//! association distance and one score threshold, with FROG matching.

use crate::options::MAX_RANGE_BINS;
use frog_core::matching;
use frog_core::{Detection, PerScan, Point};
use serde::Serialize;

/// Counts and rates of one range bin `[min_range, max_range)` metres (the
/// last bin `[min_range, max_range]`, as the detection filter keeps its limit).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RangeBin {
    pub min_range: f64,
    pub max_range: f64,
    /// Ground truths whose centre lies in the bin.
    pub ground_truth: u64,
    /// Of those, how many were claimed by an admitted detection.
    pub detected: u64,
    /// Admitted detections (score at or above the threshold) in the bin.
    pub detections: u64,
    /// Of those, how many were credited a true positive.
    pub true_positives: u64,
    /// `detected / ground_truth` (NaN when the bin has no ground truth).
    pub recall: f64,
    /// `true_positives / detections` (NaN when the bin has no detection).
    pub precision: f64,
}

use frog_core::geometry::point_range as range;

/// Bin counters of `width` metres covering `[0, max_range)`, at most
/// [`MAX_RANGE_BINS`] of them (a huge `max_range` covers that many widths);
/// things beyond the last bin are not counted.
#[derive(Debug, Clone)]
pub(crate) struct RangeBins {
    width: f64,
    /// The end of the last bin, which is closed: the filter keeps
    /// `range <= max_range`, so a detection exactly there is counted.
    max_range: f64,
    bins: Vec<RangeBin>,
}

impl RangeBins {
    /// `None` for a width or range that gives no bin.
    pub(crate) fn new(width: f64, max_range: f64) -> Option<Self> {
        if !(width > 0.0 && max_range > 0.0 && max_range.is_finite()) {
            return None;
        }
        let max_range = max_range.min(MAX_RANGE_BINS as f64 * width);
        let count = ((max_range / width).ceil() as usize).clamp(1, MAX_RANGE_BINS);
        let bins = (0..count)
            .map(|i| RangeBin {
                min_range: i as f64 * width,
                max_range: ((i + 1) as f64 * width).min(max_range),
                ground_truth: 0,
                detected: 0,
                detections: 0,
                true_positives: 0,
                recall: f64::NAN,
                precision: f64::NAN,
            })
            .collect();
        Some(Self {
            width,
            max_range,
            bins,
        })
    }

    fn bin_of(&self, p: Point) -> Option<usize> {
        let r = range(p);
        // `[0, max_range]`: beyond is not counted; the last bin includes its end.
        if !(r >= 0.0 && r <= self.max_range) {
            return None;
        }
        Some(((r / self.width).floor() as usize).min(self.bins.len() - 1))
    }

    pub(crate) fn count_ground_truth(&mut self, g: Point) {
        if let Some(b) = self.bin_of(g) {
            self.bins[b].ground_truth += 1;
        }
    }

    /// An admitted detection at `p` with its credit; `claimed` is the ground
    /// truth it took when credited.
    pub(crate) fn count_detection(&mut self, p: Point, credit: u8, claimed: Option<Point>) {
        if let Some(b) = self.bin_of(p) {
            self.bins[b].detections += 1;
            self.bins[b].true_positives += credit as u64;
        }
        if let Some(b) = claimed.and_then(|g| self.bin_of(g)) {
            self.bins[b].detected += 1;
        }
    }

    /// The counts of both (same width and bins).
    pub(crate) fn add(mut self, other: Self) -> Self {
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            a.ground_truth += b.ground_truth;
            a.detected += b.detected;
            a.detections += b.detections;
            a.true_positives += b.true_positives;
        }
        self
    }

    pub(crate) fn finish(mut self) -> Vec<RangeBin> {
        for b in &mut self.bins {
            b.recall = b.detected as f64 / b.ground_truth as f64;
            b.precision = b.true_positives as f64 / b.detections as f64;
        }
        self.bins
    }
}

/// Bins of `width` metres covering `[0, max_range]`, at most 10,000 of them.
/// Detections with `score >= threshold` are admitted per scan in FROG order
/// and matched at distance `d` (SPEC 4 rule 1), from scratch: the literal
/// twin of [`crate::evaluate::Evaluation::frog_range_bins`].
pub fn range_bins(
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
    d: f32,
    threshold: f32,
    width: f64,
    max_range: f64,
) -> Vec<RangeBin> {
    let Some(mut bins) = RangeBins::new(width, max_range) else {
        return Vec::new();
    };
    for s in 0..ground_truth.num_scans().min(detections.num_scans()) {
        let (gt, dets) = (ground_truth.scan(s), detections.scan(s));
        // Admitted: score at or above the threshold, by a stable sort on
        // descending score (SPEC 4), credited by literal recomputation.
        let mut admitted: Vec<usize> = (0..dets.len())
            .filter(|&i| dets[i].score >= threshold)
            .collect();
        admitted.sort_by(|&a, &b| {
            let (sa, sb) = (dets[a].score, dets[b].score);
            sb.partial_cmp(&sa).unwrap_or(std::cmp::Ordering::Equal)
        });
        let points: Vec<Point> = admitted.iter().map(|&i| dets[i].point()).collect();
        let credits = matching::oracle::frog_credits(gt, &points, d);
        for &g in gt {
            bins.count_ground_truth(g);
        }
        for (&p, &c) in points.iter().zip(&credits) {
            // A credited detection took its nearest ground truth (first on ties).
            let claimed = (c == 1).then(|| {
                let dist =
                    |g: &Point| ((p.x - g.x) * (p.x - g.x) + (p.y - g.y) * (p.y - g.y)).sqrt();
                let nearest =
                    (1..gt.len()).fold(0, |b, j| if dist(&gt[j]) < dist(&gt[b]) { j } else { b });
                gt[nearest]
            });
            bins.count_detection(p, c, claimed);
        }
    }
    bins.finish()
}
