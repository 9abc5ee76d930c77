//! Whole-dataset evaluation: filtering, the global score order, per-scan
//! credits from `frog-core` (in parallel) and the PR curves of SPEC 4 and 5.

use crate::curve::PrCurve;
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
    #[error(transparent)]
    Options(#[from] crate::options::OptionsError),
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
    /// Whether `d` survives the filter. The range is computed in float32.
    pub fn keeps(&self, d: &Detection) -> bool {
        d.score >= self.min_score && (d.x * d.x + d.y * d.y).sqrt() <= self.max_range
    }

    /// The detections that survive, per scan, in their original order.
    pub fn apply(&self, detections: &PerScan<Detection>) -> PerScan<Detection> {
        detections.filter_items(|d| self.keeps(d))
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

    /// Flat positions in FROG global order: descending score, then scan order,
    /// then file order within the scan (one stable sort).
    fn frog_order(&self) -> Vec<u32> {
        let mut keys: Vec<u64> = self
            .scores
            .iter()
            .enumerate()
            .map(|(i, &s)| (descending_score_key(s) as u64) << 32 | i as u64)
            .collect();
        keys.par_sort_unstable();
        keys.into_iter().map(|k| k as u32).collect()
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

    /// Credits at every distance, laid out `[flat position * distances.len() + k]`.
    fn credits<F>(&self, distances: usize, per_block: F) -> Vec<u8>
    where
        F: Fn(std::ops::Range<usize>, &mut [u8]) + Sync,
    {
        let blocks = self.scan_blocks(16_384);
        let parts: Vec<Vec<u8>> = blocks
            .into_par_iter()
            .map(|block| {
                let len = (self.scan_start[block.end] - self.scan_start[block.start]) * distances;
                let mut out = vec![0u8; len];
                per_block(block, &mut out);
                out
            })
            .collect();
        parts.concat()
    }
}

/// Computes the requested curves on ground truth and (already filtered)
/// detections with the fast matchers.
pub fn evaluate(
    ground_truth: &PerScan<Point>,
    detections: &PerScan<Detection>,
    request: &EvalRequest,
) -> Result<Vec<CurveResult>, EvalError> {
    request.validate()?;
    let flat = Flat::new(ground_truth, detections)?;
    let total_gt = ground_truth.num_items() as u64;
    let order = flat.frog_order();
    let sorted_scores: Vec<f32> = order.iter().map(|&p| flat.scores[p as usize]).collect();
    let mut results = Vec::new();

    if !request.frog.is_empty() {
        let thresholds: Vec<f32> = request.frog.iter().map(|&d| d as f32).collect();
        let nd = thresholds.len();
        let credits = flat.credits(nd, |block, out| {
            let base = flat.scan_start[block.start];
            let (mut admit, mut nearest, mut taken, mut scan_credits) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for s in block {
                let (gt, dets) = (ground_truth.scan(s), detections.scan(s));
                matching::admission_order(Protocol::Frog, dets, &mut admit);
                nearest.clear();
                nearest.extend(
                    admit
                        .iter()
                        .map(|&i| matching::nearest_ground_truth(gt, dets[i].point())),
                );
                scan_credits.resize(dets.len(), 0);
                let offset = flat.scan_start[s] - base;
                for (k, &d) in thresholds.iter().enumerate() {
                    matching::frog_credits_from_nearest(
                        &nearest,
                        gt.len(),
                        d,
                        &mut taken,
                        &mut scan_credits,
                    );
                    for (&i, &c) in admit.iter().zip(&scan_credits) {
                        out[(offset + i) * nd + k] = c;
                    }
                }
            }
        });
        let curves = walk_curves(&order, &sorted_scores, &credits, nd, total_gt, true);
        results.extend(
            request
                .frog
                .iter()
                .zip(curves)
                .map(|(&distance, curve)| CurveResult {
                    protocol: Protocol::Frog,
                    distance,
                    curve,
                }),
        );
    }

    if !request.drow.is_empty() {
        let nd = request.drow.len();
        let credits = flat.credits(nd, |block, out| {
            let base = flat.scan_start[block.start];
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
                        out[(offset + i) * nd + k] = c;
                    }
                }
            }
        });
        // Reversing runs of equal scores leaves the sorted scores as they are.
        let drow_order = reverse_equal_score_runs(&sorted_scores, order.clone());
        let curves = walk_curves(&drow_order, &sorted_scores, &credits, nd, total_gt, false);
        results.extend(
            request
                .drow
                .iter()
                .zip(curves)
                .map(|(&distance, curve)| CurveResult {
                    protocol: Protocol::Drow,
                    distance,
                    curve,
                }),
        );
    }
    Ok(results)
}

/// Builds one curve per distance from a global order: credits are gathered
/// into order once (`credits[pos * nd + k]`), then each distance is walked
/// sequentially, in parallel. Points are emitted after every detection, or
/// (`group_ties`, FROG) only at the last detection of each run of equal
/// scores. `sorted_scores[i]` is the score at `order[i]`.
fn walk_curves(
    order: &[u32],
    sorted_scores: &[f32],
    credits: &[u8],
    nd: usize,
    total_gt: u64,
    group_ties: bool,
) -> Vec<PrCurve> {
    let mut sorted_credits = vec![0u8; order.len() * nd];
    sorted_credits
        .par_chunks_mut(nd.max(1) * 4096)
        .enumerate()
        .for_each(|(chunk, out)| {
            let first = chunk * 4096;
            for (j, row) in out.chunks_exact_mut(nd).enumerate() {
                let pos = order[first + j] as usize;
                row.copy_from_slice(&credits[pos * nd..pos * nd + nd]);
            }
        });
    let emits = |i: usize| {
        !group_ties
            || sorted_scores
                .get(i + 1)
                .is_none_or(|&next| next != sorted_scores[i])
    };
    let points = if group_ties {
        (0..order.len()).filter(|&i| emits(i)).count()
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
            let mut cumulative = 0u64;
            for i in 0..order.len() {
                cumulative += sorted_credits[i * nd + k] as u64;
                if emits(i) {
                    curve.push_counts(cumulative, i as u64 + 1, total_gt, sorted_scores[i]);
                }
            }
            curve
        })
        .collect()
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
            let mut curve = PrCurve::default();
            let mut tp = 0;
            match protocol {
                Protocol::Frog => {
                    all.sort_by(|a, b| desc(&a.0, &b.0));
                    for i in 0..all.len() {
                        tp += all[i].1 as u64;
                        if i + 1 == all.len() || all[i + 1].0 != all[i].0 {
                            curve.push_counts(tp, i as u64 + 1, total_gt, all[i].0);
                        }
                    }
                }
                Protocol::Drow => {
                    all.sort_by(|a, b| desc(&b.0, &a.0));
                    all.reverse();
                    for (i, &(score, credit)) in all.iter().enumerate() {
                        tp += credit as u64;
                        curve.push_counts(tp, i as u64 + 1, total_gt, score);
                    }
                }
            }
            results.push(CurveResult {
                protocol,
                distance,
                curve,
            });
        }
    }
    Ok(results)
}
