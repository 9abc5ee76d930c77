//! Whole-dataset evaluation: filtering, the global score order, per-scan
//! credits from `frog-core` (in parallel) and the PR curves of SPEC 4 and 5.

use crate::curve::{point_of, EerRule, Metrics, MetricsAccumulator, MisalignedEer, PrCurve};
use crate::range_bins::{RangeBin, RangeBins};
use frog_core::geometry::point_range;
use frog_core::matching::{self, descending_score_key, DrowMatcher};
use frog_core::{Detection, PerScan, Point, Protocol};
use rayon::prelude::*;
use thiserror::Error;

/// Why an evaluation cannot run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EvalError {
    #[error("the detections cover {detections} scans but the dataset has {ground_truth}: they must have one entry per dataset scan, in dataset order")]
    ScanCountMismatch {
        ground_truth: usize,
        detections: usize,
    },
    #[error("association distance {0} is not a positive finite number of metres")]
    InvalidDistance(f64),
    #[error("{0} detections exceed the supported 4294967295")]
    TooManyDetections(usize),
    #[error("scan {scan} has {detections} detections and {ground_truth} ground truths: DROW matching holds all {pairs} pairs in memory, at most {MAX_DROW_PAIRS} per scan are supported")]
    ScanTooLarge {
        scan: usize,
        detections: usize,
        ground_truth: usize,
        pairs: u64,
    },
    #[error(transparent)]
    Options(#[from] crate::options::OptionsError),
}

/// Most detection/ground-truth pairs of one scan under the DROW protocol
/// (2^24, 128 MiB of distances): real scans have thousands at most, and a
/// crafted file must not make the matcher allocate without bound.
pub const MAX_DROW_PAIRS: u64 = 1 << 24;

/// Every scan within [`MAX_DROW_PAIRS`].
fn check_drow_sizes(
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
) -> Result<(), EvalError> {
    for (scan, (g, d)) in ground_truth.iter().zip(detections.iter()).enumerate() {
        let pairs = g.len() as u64 * d.len() as u64;
        if pairs > MAX_DROW_PAIRS {
            return Err(EvalError::ScanTooLarge {
                scan,
                detections: d.len(),
                ground_truth: g.len(),
                pairs,
            });
        }
    }
    Ok(())
}

/// The benchmark's pre-matching filter (SPEC 3): detections with
/// `score < min_score` or farther than `max_range` from the sensor are dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectionFilter {
    pub min_score: f32,
    /// Metres; `f32::INFINITY` keeps every range.
    pub max_range: f32,
}

impl Default for DetectionFilter {
    fn default() -> Self {
        Self {
            min_score: 0.01,
            max_range: 10.0,
        }
    }
}

impl DetectionFilter {
    /// Whether `d` survives the filter: `score >= min_score` and
    /// `hypot(x, y) <= max_range` ([`point_range`], float64; SPEC 3).
    pub fn keeps(&self, d: &Detection) -> bool {
        d.score >= self.min_score && point_range(d.point()) <= self.max_range as f64
    }

    /// The detections that survive, per scan, in their original order
    /// (blocks of scans filtered in parallel, then joined in order).
    pub fn apply(&self, detections: &PerScan<Detection>) -> PerScan<Detection> {
        let scans: Vec<usize> = (0..detections.num_scans()).collect();
        let blocks: Vec<(Vec<Detection>, Vec<usize>)> = scans
            .par_chunks(4096)
            .map(|block| {
                let mut items = Vec::new();
                let mut counts = Vec::with_capacity(block.len());
                for &s in block {
                    let before = items.len();
                    items.extend(detections.scan(s).iter().filter(|d| self.keeps(d)));
                    counts.push(items.len() - before);
                }
                (items, counts)
            })
            .collect();
        let mut out = PerScan::default();
        for (items, counts) in blocks {
            out.extend_contiguous(items, &counts)
                .expect("counts were taken from these items");
        }
        out
    }
}

/// Which curves to compute: association distances (metres) per protocol.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EvalRequest {
    pub frog: Vec<f64>,
    pub drow: Vec<f64>,
}

impl EvalRequest {
    fn validate(&self) -> Result<(), EvalError> {
        match self
            .frog
            .iter()
            .chain(&self.drow)
            .find(|d| !(d.is_finite() && **d > 0.0))
        {
            Some(&d) => Err(EvalError::InvalidDistance(d)),
            None => Ok(()),
        }
    }
}

/// One computed curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveResult {
    pub protocol: Protocol,
    pub distance: f64,
    pub curve: PrCurve,
}

/// Ground truth and detections must describe the same scans.
fn check_scan_counts(
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
) -> Result<(), EvalError> {
    if ground_truth.num_scans() == detections.num_scans() {
        Ok(())
    } else {
        Err(EvalError::ScanCountMismatch {
            ground_truth: ground_truth.num_scans(),
            detections: detections.num_scans(),
        })
    }
}

/// All detections flattened in scan order, with each scan's range.
struct Flat<'a> {
    detections: &'a PerScan<Detection>,
    /// `scan_start[s]..scan_start[s + 1]` are scan `s`'s flat positions.
    scan_start: Vec<usize>,
    scores: Vec<f32>,
}

impl<'a> Flat<'a> {
    fn new(
        ground_truth: &'a PerScan<Point>,
        detections: &'a PerScan<Detection>,
    ) -> Result<Self, EvalError> {
        check_scan_counts(ground_truth, detections)?;
        let mut scan_start = Vec::with_capacity(detections.num_scans() + 1);
        let mut scores = Vec::with_capacity(detections.num_items());
        for scan in detections.iter() {
            scan_start.push(scores.len());
            scores.extend(scan.iter().map(|d| d.score));
        }
        scan_start.push(scores.len());
        if scores.len() > u32::MAX as usize {
            return Err(EvalError::TooManyDetections(scores.len()));
        }
        Ok(Self {
            detections,
            scan_start,
            scores,
        })
    }

    /// Groups of consecutive scans with about `target` detections each, the
    /// unit of parallel work.
    fn scan_blocks(&self, target: usize) -> Vec<std::ops::Range<usize>> {
        let n = self.detections.num_scans();
        let mut blocks = Vec::new();
        let mut first = 0;
        for s in 0..n {
            if self.scan_start[s + 1] - self.scan_start[first] >= target || s + 1 == n {
                blocks.push(first..s + 1);
                first = s + 1;
            }
        }
        blocks
    }

    /// Credits at every distance as bits ([`CreditBits`]), computed block by
    /// block in parallel straight into one buffer. `per_block` gets a block
    /// of scans and its rows (`bytes_per` bytes per detection, zeroed).
    fn credits<F>(&self, distances: usize, per_block: F) -> CreditBits
    where
        F: Fn(std::ops::Range<usize>, &mut [u8]) + Sync,
    {
        let bytes_per = distances.div_ceil(8);
        let blocks = self.scan_blocks(16_384);
        let mut data = vec![0u8; self.scores.len() * bytes_per];
        let mut parts = Vec::with_capacity(blocks.len());
        let mut rest = data.as_mut_slice();
        for block in blocks {
            let len = (self.scan_start[block.end] - self.scan_start[block.start]) * bytes_per;
            let (part, tail) = rest.split_at_mut(len);
            parts.push((block, part));
            rest = tail;
        }
        parts
            .into_par_iter()
            .for_each(|(block, part)| per_block(block, part));
        CreditBits { bytes_per, data }
    }
}

/// 0/1 credits of every detection at every distance, one bit each: bit
/// `k % 8` of byte `k / 8` of a detection's row of `bytes_per` bytes.
#[derive(Debug, Clone)]
struct CreditBits {
    bytes_per: usize,
    data: Vec<u8>,
}

impl CreditBits {
    #[inline]
    fn get(&self, position: usize, k: usize) -> u8 {
        (self.data[position * self.bytes_per + k / 8] >> (k % 8)) & 1
    }
}

/// Sets credit bit `k` in a detection's row.
#[inline]
fn set_credit(row: &mut [u8], k: usize, credit: u8) {
    row[k / 8] |= (credit & 1) << (k % 8);
}

/// The global FROG order of `scores`: descending score, ties by position (a
/// stable sort). Keys `(descending score key << 32 | position)` are unique,
/// so a parallel unstable sort gives the one stable order. (An LSD radix
/// sort was slower here: its scatter passes are bound by memory.) The
/// comparison sort of [`evaluate_oracle`] checks it.
fn stable_descending_order(scores: &[f32]) -> Vec<u32> {
    let mut keys: Vec<u64> = scores
        .par_iter()
        .enumerate()
        .map(|(i, &s)| (descending_score_key(s) as u64) << 32 | i as u64)
        .collect();
    keys.par_sort_unstable();
    keys.into_par_iter().map(|k| k as u32).collect()
}

/// Computes the requested curves on ground truth and (already filtered)
/// detections with the fast matchers.
pub fn evaluate(
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
    request: &EvalRequest,
) -> Result<Vec<CurveResult>, EvalError> {
    let evaluation = evaluate_with_metrics(ground_truth, detections, request, 101, true)?;
    Ok(evaluation
        .curves
        .into_iter()
        .map(|c| CurveResult {
            protocol: c.protocol,
            distance: c.distance,
            curve: c.curve,
        })
        .collect())
}

/// One evaluated curve: the curve itself (empty unless it was asked to be
/// kept) and its metrics, computed while the curve was walked.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluatedCurve {
    pub protocol: Protocol,
    pub distance: f64,
    pub curve: PrCurve,
    pub metrics: Metrics,
}

/// Everything one evaluation computes: the curves with their metrics, and
/// per detection the FROG credits and nearest ground truth that range
/// statistics are made from ([`Evaluation::frog_range_bins`]).
#[derive(Debug, Clone)]
pub struct Evaluation<'a> {
    pub curves: Vec<EvaluatedCurve>,
    frog: Option<FrogCredits>,
    /// The inputs the credits belong to (so range bins cannot be asked of others).
    ground_truth: &'a PerScan<Point>,
    detections: &'a PerScan<Detection>,
}

/// FROG credits of every detection (flat scan order) at every FROG distance,
/// and each detection's nearest ground truth (index within its scan).
#[derive(Debug, Clone)]
struct FrogCredits {
    distances: Vec<f64>,
    credits: CreditBits,
    nearest: Vec<u32>,
}

const NO_GROUND_TRUTH: u32 = u32::MAX;

/// Evaluates every requested curve and its metrics in one go: one global
/// score order shared by every distance and both protocols, credits of all
/// distances computed per scan in parallel, and each curve walked once,
/// feeding its metrics as it goes. Curves are stored only when
/// `keep_curves` (the table and JSON need only the metrics).
pub fn evaluate_with_metrics<'a>(
    ground_truth: &'a PerScan<Point>,
    detections: &'a PerScan<Detection>,
    request: &EvalRequest,
    ap_points: usize,
    keep_curves: bool,
) -> Result<Evaluation<'a>, EvalError> {
    request.validate()?;
    let flat = Flat::new(ground_truth, detections)?;
    if !request.drow.is_empty() {
        check_drow_sizes(ground_truth, detections)?;
    }
    let total_gt = ground_truth.num_items() as u64;
    let order = stable_descending_order(&flat.scores);
    let sorted_scores: Vec<f32> = order.iter().map(|&p| flat.scores[p as usize]).collect();
    let frog_part = || -> (Vec<EvaluatedCurve>, Option<FrogCredits>) {
        if request.frog.is_empty() {
            return (Vec::new(), None);
        }
        let thresholds: Vec<f32> = request.frog.iter().map(|&d| d as f32).collect();
        let nd = thresholds.len();
        // Each detection's nearest ground truth, kept for the range bins.
        let mut nearest_flat = vec![NO_GROUND_TRUTH; flat.scores.len()];
        let credits = {
            let nearest_out = SyncSlice::new(&mut nearest_flat);
            flat.credits(nd, |block, out| {
                let base = flat.scan_start[block.start];
                let bytes_per = nd.div_ceil(8);
                let mut matcher = matching::FrogMatcher::new();
                for s in block {
                    let (gt, dets) = (ground_truth.scan(s), detections.scan(s));
                    let offset = flat.scan_start[s] - base;
                    // All distances at once, 64 per pass (one bit each).
                    for (c, chunk) in thresholds.chunks(matching::MASK_DISTANCES).enumerate() {
                        let scan = matcher.run(gt, dets, chunk);
                        if c == 0 {
                            for (&i, near) in scan.admitted.iter().zip(scan.nearest) {
                                let g = near.map_or(NO_GROUND_TRUTH, |(g, _)| g as u32);
                                nearest_out.set(flat.scan_start[s] + i, g);
                            }
                        }
                        for (&i, &mask) in scan.admitted.iter().zip(scan.credits) {
                            let row =
                                &mut out[(offset + i) * bytes_per..(offset + i + 1) * bytes_per];
                            if bytes_per == 1 {
                                row[0] |= mask as u8; // up to 8 distances: the mask is the row
                            } else {
                                let first = c * matching::MASK_DISTANCES;
                                for k in 0..chunk.len() {
                                    set_credit(row, first + k, ((mask >> k) & 1) as u8);
                                }
                            }
                        }
                    }
                }
            })
        };
        let walked = walk_curves(
            &order,
            &sorted_scores,
            &credits,
            nd,
            total_gt,
            true,
            ap_points,
            EerRule::Frog,
            keep_curves,
        );
        let curves: Vec<EvaluatedCurve> = request
            .frog
            .iter()
            .zip(walked)
            .map(|(&distance, (curve, metrics))| EvaluatedCurve {
                protocol: Protocol::Frog,
                distance,
                curve,
                metrics,
            })
            .collect();
        let frog = FrogCredits {
            distances: request.frog.clone(),
            credits,
            nearest: nearest_flat,
        };
        (curves, Some(frog))
    };

    let drow_part = || -> Vec<EvaluatedCurve> {
        if request.drow.is_empty() {
            return Vec::new();
        }
        let nd = request.drow.len();
        let credits = flat.credits(nd, |block, out| {
            let base = flat.scan_start[block.start];
            let bytes_per = nd.div_ceil(8);
            let (mut admit, mut points, mut scan_credits) = (Vec::new(), Vec::new(), Vec::new());
            let mut matcher = DrowMatcher::new();
            for s in block {
                let (gt, dets) = (ground_truth.scan(s), detections.scan(s));
                matching::admission_order(Protocol::Drow, dets, &mut admit);
                points.clear();
                points.extend(admit.iter().map(|&i| dets[i].point()));
                matcher.load(gt, &points);
                scan_credits.resize(dets.len(), 0);
                let offset = flat.scan_start[s] - base;
                for (k, &d) in request.drow.iter().enumerate() {
                    matcher.credits(d, &mut scan_credits);
                    for (&i, &c) in admit.iter().zip(&scan_credits) {
                        set_credit(&mut out[(offset + i) * bytes_per..], k, c);
                    }
                }
            }
        });
        // Reversing runs of equal scores leaves the sorted scores as they are.
        let drow_order = reverse_equal_score_runs(&sorted_scores, order.clone());
        let walked = walk_curves(
            &drow_order,
            &sorted_scores,
            &credits,
            nd,
            total_gt,
            false,
            ap_points,
            EerRule::Drow,
            keep_curves,
        );
        request
            .drow
            .iter()
            .zip(walked)
            .map(|(&distance, (curve, metrics))| EvaluatedCurve {
                protocol: Protocol::Drow,
                distance,
                curve,
                metrics,
            })
            .collect()
    };
    // Both protocols at once: their per-scan work and curve walks share the cores.
    let ((mut curves, frog), drow) = rayon::join(frog_part, drow_part);
    curves.extend(drow);
    Ok(Evaluation {
        curves,
        frog,
        ground_truth,
        detections,
    })
}

/// A slice that parallel workers write at disjoint indices.
struct SyncSlice<'a, T> {
    cells: &'a [std::cell::UnsafeCell<T>],
}

// Workers only write indices no other worker touches (one scan's flat
// positions belong to one block), so sharing the slice is race-free.
unsafe impl<T: Send> Sync for SyncSlice<'_, T> {}

impl<'a, T: Copy> SyncSlice<'a, T> {
    fn new(slice: &'a mut [T]) -> Self {
        // SAFETY: `UnsafeCell<T>` has the same layout as `T`, and the
        // exclusive borrow is held for the lifetime of the wrapper.
        let cells = unsafe { &*(slice as *mut [T] as *const [std::cell::UnsafeCell<T>]) };
        Self { cells }
    }

    fn set(&self, i: usize, value: T) {
        // SAFETY: see the `Sync` impl: no two workers write the same index,
        // and nobody reads until the workers are done.
        unsafe { *self.cells[i].get() = value }
    }
}

impl Evaluation<'_> {
    /// Recall and precision per range bin at FROG distance `distance` (one
    /// of the evaluated ones; `None` otherwise) and score threshold
    /// `threshold`, from the credits already computed for the evaluated
    /// ground truth and detections: a scan's detections at or above the
    /// threshold are a prefix of its admission order, and a credit depends
    /// only on the admissions before it, so they are the credits of
    /// matching that prefix alone, which is what
    /// [`crate::range_bins::range_bins`] (the oracle) recomputes.
    pub fn frog_range_bins(
        &self,
        distance: f64,
        threshold: f32,
        width: f64,
        max_range: f64,
    ) -> Option<Vec<RangeBin>> {
        let (ground_truth, detections) = (self.ground_truth, self.detections);
        let frog = self.frog.as_ref()?;
        let k = frog.distances.iter().position(|&d| d == distance)?;
        let empty = RangeBins::new(width, max_range)?;
        let mut scan_start = Vec::with_capacity(detections.num_scans() + 1);
        let mut next = 0usize;
        for scan in detections.iter() {
            scan_start.push(next);
            next += scan.len();
        }
        scan_start.push(next);
        // Blocks of scans in parallel, each into its own counters, summed.
        let scans: Vec<usize> = (0..detections.num_scans()).collect();
        let bins = scans
            .par_chunks(4096)
            .map(|block| {
                let mut bins = empty.clone();
                for &s in block {
                    let (gt, dets) = (ground_truth.scan(s), detections.scan(s));
                    for &g in gt {
                        bins.count_ground_truth(g);
                    }
                    for (j, d) in dets.iter().enumerate() {
                        if d.score >= threshold {
                            let flat = scan_start[s] + j;
                            let credit = frog.credits.get(flat, k);
                            let nearest = frog.nearest[flat];
                            let claimed = (credit == 1 && nearest != NO_GROUND_TRUTH)
                                .then(|| gt[nearest as usize]);
                            bins.count_detection(d.point(), credit, claimed);
                        }
                    }
                }
                bins
            })
            .reduce(|| empty.clone(), RangeBins::add);
        Some(bins.finish())
    }
}

/// Builds one curve per distance from a global order: credits are gathered
/// into order once (`credits[pos * nd + k]`), then each distance is walked
/// sequentially, in parallel, feeding its metrics. Points are emitted after
/// every detection, or (`group_ties`, FROG) only at the last detection of
/// each run of equal scores. `sorted_scores[i]` is the score at `order[i]`.
#[allow(clippy::too_many_arguments)]
fn walk_curves(
    order: &[u32],
    sorted_scores: &[f32],
    credits: &CreditBits,
    nd: usize,
    total_gt: u64,
    group_ties: bool,
    ap_points: usize,
    eer_rule: EerRule,
    keep_curves: bool,
) -> Vec<(PrCurve, Metrics)> {
    // Gathered into the global order once for all distances.
    let bytes_per = credits.bytes_per;
    let mut sorted_credits = vec![0u8; order.len() * bytes_per];
    sorted_credits
        .par_chunks_mut(bytes_per.max(1) * 4096)
        .enumerate()
        .for_each(|(chunk, out)| {
            let first = chunk * 4096;
            for (j, row) in out.chunks_exact_mut(bytes_per).enumerate() {
                let pos = order[first + j] as usize;
                row.copy_from_slice(&credits.data[pos * bytes_per..(pos + 1) * bytes_per]);
            }
        });
    let points = if !keep_curves {
        0
    } else if group_ties {
        (0..order.len())
            .filter(|&i| last_of_run(sorted_scores, i))
            .count()
    } else {
        order.len()
    };
    (0..nd)
        .into_par_iter()
        .map(|k| {
            let mut curve = PrCurve {
                recall: Vec::with_capacity(points),
                precision: Vec::with_capacity(points),
                threshold: Vec::with_capacity(points),
            };
            let mut metrics = MetricsAccumulator::new(ap_points, eer_rule);
            let (byte, bit) = (k / 8, k % 8);
            let mut cumulative = 0u64;
            for i in 0..order.len() {
                cumulative += ((sorted_credits[i * bytes_per + byte] >> bit) & 1) as u64;
                if !group_ties || last_of_run(sorted_scores, i) {
                    let (recall, precision) = point_of(cumulative, i as u64 + 1, total_gt);
                    metrics.push(recall, precision, sorted_scores[i]);
                    if keep_curves {
                        curve.recall.push(recall);
                        curve.precision.push(precision);
                        curve.threshold.push(sorted_scores[i]);
                    }
                }
            }
            // Curves built from counts have aligned first non-zero P and R
            // (see `MisalignedEer`), so this never falls back; if it did,
            // the stored curve (when kept) gives the exact EER.
            let mut metrics = match metrics.finish() {
                Ok(m) => m,
                Err(_) if keep_curves => Metrics::of(&curve, ap_points, eer_rule),
                Err(MisalignedEer(m)) => {
                    debug_assert!(false, "a curve built from counts has aligned P and R");
                    m
                }
            };
            if total_gt == 0 {
                // Without ground truth recall is undefined, so is every metric
                // (also with no detection at all, where the curve is empty).
                metrics.ap = f64::NAN;
                metrics.ap11 = f64::NAN;
                metrics.auc = f64::NAN;
            }
            (curve, metrics)
        })
        .collect()
}

/// Whether position `i` ends its run of equal scores (FROG emits a point there).
#[inline(always)]
fn last_of_run(sorted_scores: &[f32], i: usize) -> bool {
    sorted_scores
        .get(i + 1)
        .is_none_or(|&next| next != sorted_scores[i])
}

/// DR-SPAAM's order (a stable ascending sort, reversed) is the FROG order
/// with every run of equal scores reversed.
fn reverse_equal_score_runs(sorted_scores: &[f32], mut order: Vec<u32>) -> Vec<u32> {
    let mut start = 0;
    while start < order.len() {
        let score = sorted_scores[start];
        let end = start
            + sorted_scores[start..]
                .iter()
                .take_while(|&&s| s == score)
                .count();
        order[start..end].reverse();
        start = end;
    }
    order
}

/// The slow, literal evaluator: sorts with the standard library's stable sort
/// and recomputes `TP(k)` from scratch with the oracles of
/// [`frog_core::matching::oracle`]. For tests.
pub fn evaluate_oracle(
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
    request: &EvalRequest,
) -> Result<Vec<CurveResult>, EvalError> {
    request.validate()?;
    check_scan_counts(ground_truth, detections)?;
    if !request.drow.is_empty() {
        check_drow_sizes(ground_truth, detections)?;
    }
    let total_gt = ground_truth.num_items() as u64;
    let desc = |a: &f32, b: &f32| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal);
    let mut results = Vec::new();
    for (protocol, distances) in [
        (Protocol::Frog, &request.frog),
        (Protocol::Drow, &request.drow),
    ] {
        for &distance in distances {
            // (score, credit) of every detection, scans in order, file order within.
            let mut all: Vec<(f32, u8)> = Vec::new();
            for s in 0..detections.num_scans() {
                let (gt, dets) = (ground_truth.scan(s), detections.scan(s));
                let mut admission: Vec<usize> = (0..dets.len()).collect();
                match protocol {
                    // A stable sort by descending score.
                    Protocol::Frog => {
                        admission.sort_by(|&a, &b| desc(&dets[a].score, &dets[b].score))
                    }
                    // A stable ascending sort, reversed.
                    Protocol::Drow => {
                        admission.sort_by(|&a, &b| desc(&dets[b].score, &dets[a].score));
                        admission.reverse();
                    }
                }
                let points: Vec<Point> = admission.iter().map(|&i| dets[i].point()).collect();
                let credits = match protocol {
                    Protocol::Frog => matching::oracle::frog_credits(gt, &points, distance as f32),
                    Protocol::Drow => matching::oracle::drow_credits(gt, &points, distance),
                };
                let mut by_file_index = vec![0u8; dets.len()];
                for (&i, c) in admission.iter().zip(credits) {
                    by_file_index[i] = c;
                }
                all.extend(dets.iter().map(|d| d.score).zip(by_file_index));
            }
            // The points written out from SPEC 4 (float64, stored as float32),
            // not through `PrCurve::push_counts`.
            let (mut recall, mut precision, mut threshold) = (Vec::new(), Vec::new(), Vec::new());
            let mut emit = |tp: u64, admitted: usize, score: f32| {
                precision.push((tp as f64 / admitted as f64) as f32);
                recall.push((tp as f64 / total_gt as f64) as f32);
                threshold.push(score);
            };
            let mut tp = 0;
            match protocol {
                Protocol::Frog => {
                    all.sort_by(|a, b| desc(&a.0, &b.0));
                    for i in 0..all.len() {
                        tp += all[i].1 as u64;
                        if i + 1 == all.len() || all[i + 1].0 != all[i].0 {
                            emit(tp, i + 1, all[i].0);
                        }
                    }
                }
                Protocol::Drow => {
                    all.sort_by(|a, b| desc(&b.0, &a.0));
                    all.reverse();
                    for (i, &(score, credit)) in all.iter().enumerate() {
                        tp += credit as u64;
                        emit(tp, i + 1, score);
                    }
                }
            }
            let curve = PrCurve {
                recall,
                precision,
                threshold,
            };
            results.push(CurveResult {
                protocol,
                distance,
                curve,
            });
        }
    }
    Ok(results)
}
