//! The People Proposal Network's anchor grid (SPEC section 6): anchors,
//! training-target encoding, decoding of a network output, and distance NMS.

use crate::geometry::{point_to_polar, ScanGeometry};
use crate::scans::{Detection, PerScan, Point};
use rayon::prelude::*;
use thiserror::Error;

/// Beams per sector: the LFE feature extractor downsamples by 6.
pub const POINTS_PER_SECTOR: usize = 6;

/// Default overlap from which an anchor is a positive.
pub const DEFAULT_POSITIVE_OVERLAP: f64 = 0.25;

/// Channels per anchor: objectness, distance offset, lateral offset.
pub const CHANNELS: usize = 3;

/// Why a grid cannot be built or used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PpnError {
    #[error("a scan of {beams} beams gives no sector of {POINTS_PER_SECTOR} beams")]
    TooFewBeams { beams: usize },
    #[error("range {near}-{far} m gives no anchor for person radius {radius} m")]
    NoAnchors { near: f64, far: f64, radius: f64 },
    #[error(
        "grid has {found} values, expected {expected} ({sectors} sectors x {anchors} anchors x 3)"
    )]
    GridSize {
        found: usize,
        expected: usize,
        sectors: usize,
        anchors: usize,
    },
    #[error("ground truth {index} of the scan is ({x}, {y}); coordinates must be finite metres")]
    NonFiniteGroundTruth { index: usize, x: f32, y: f32 },
    #[error("positive overlap {0} must lie in (0, 1]")]
    PositiveOverlap(f64),
    #[error("NMS distance {0} must be a number >= 0 (metres)")]
    NmsDistance(f64),
    #[error("batch buffer has {found} values for {scans} scans; expected {expected} ({scans} x {grid_len})")]
    BatchSize {
        found: usize,
        expected: usize,
        scans: usize,
        grid_len: usize,
    },
}

/// The anchors of one scan geometry: `sectors x anchors`, flat index `s * A + a`.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorGrid {
    geometry: ScanGeometry,
    sectors: usize,
    anchors: usize,
    /// Anchor depth `Δ = (far - near) / A`.
    depth: f64,
    sector_angle: Vec<f64>,
    anchor_distance: Vec<f64>,
    /// Cartesian anchor centres, float64, flat index order.
    centres: Vec<(f64, f64)>,
}

impl AnchorGrid {
    /// The grid of `geometry`: `S = W / 6` sectors, `A = floor((far - near) / (0.8 r))` anchors.
    pub fn new(geometry: ScanGeometry) -> Result<Self, PpnError> {
        let sectors = geometry.num_beams / POINTS_PER_SECTOR;
        if sectors == 0 {
            return Err(PpnError::TooFewBeams {
                beams: geometry.num_beams,
            });
        }
        let span = geometry.far - geometry.near;
        let anchors = (span / (0.8 * geometry.person_radius)).floor();
        if !(anchors >= 1.0) || anchors > 1e6 {
            return Err(PpnError::NoAnchors {
                near: geometry.near,
                far: geometry.far,
                radius: geometry.person_radius,
            });
        }
        let anchors = anchors as usize;
        let depth = span / anchors as f64;
        let amplitude = geometry.fov() / sectors as f64;
        let sector_angle: Vec<f64> = (0..sectors)
            .map(|s| geometry.angle_min + (s as f64 + 0.5) * amplitude)
            .collect();
        let anchor_distance: Vec<f64> = (0..anchors)
            .map(|a| geometry.near + (a as f64 + 0.5) * depth)
            .collect();
        let mut centres = Vec::with_capacity(sectors * anchors);
        for &angle in &sector_angle {
            let (sin, cos) = angle.sin_cos();
            centres.extend(anchor_distance.iter().map(|&d| (d * cos, d * sin)));
        }
        Ok(Self {
            geometry,
            sectors,
            anchors,
            depth,
            sector_angle,
            anchor_distance,
            centres,
        })
    }

    pub fn geometry(&self) -> &ScanGeometry {
        &self.geometry
    }
    /// Number of sectors `S`.
    pub fn sectors(&self) -> usize {
        self.sectors
    }
    /// Anchors per sector `A`.
    pub fn anchors(&self) -> usize {
        self.anchors
    }
    /// Anchor depth `Δ` in metres (the regression scale is `1 / Δ`).
    pub fn depth(&self) -> f64 {
        self.depth
    }
    /// Sector amplitude in radians.
    pub fn sector_amplitude(&self) -> f64 {
        self.geometry.fov() / self.sectors as f64
    }
    /// Centre angle of sector `s`.
    pub fn sector_angle(&self, s: usize) -> f64 {
        self.sector_angle[s]
    }
    /// Distance of anchor `a` (any sector).
    pub fn anchor_distance(&self, a: usize) -> f64 {
        self.anchor_distance[a]
    }
    /// Cartesian centre of flat anchor `i`.
    pub fn centre(&self, i: usize) -> (f64, f64) {
        self.centres[i]
    }
    /// Values in one scan's grid: `S * A * 3`.
    pub fn grid_len(&self) -> usize {
        self.sectors * self.anchors * CHANNELS
    }

    fn overlap(&self, anchor: usize, gt: (f64, f64)) -> f64 {
        let (ax, ay) = self.centres[anchor];
        let (dx, dy) = (ax - gt.0, ay - gt.1);
        (1.0 - (dx * dx + dy * dy).sqrt() / (2.0 * self.geometry.person_radius)).max(0.0)
    }

    /// Flat anchors that can overlap a ground truth at `(dist, angle)`: a
    /// conservative polar window (anchors outside it are farther than `2r`).
    fn candidates(&self, dist: f64, angle: f64, out: &mut Vec<usize>) {
        out.clear();
        let reach = 2.0 * self.geometry.person_radius;
        let a_lo = ((dist - reach - self.geometry.near) / self.depth - 0.5)
            .floor()
            .max(0.0) as usize;
        let a_hi = (((dist + reach - self.geometry.near) / self.depth - 0.5)
            .ceil()
            .max(-1.0)
            + 1.0) as usize;
        let a_hi = a_hi.min(self.anchors);
        if a_lo >= a_hi {
            return;
        }
        let sectors = if dist <= reach * 1.000_001 {
            0..self.sectors
        } else {
            let half = (reach / dist).asin() + 1e-9;
            let amp = self.sector_amplitude();
            let lo = ((angle - half - self.geometry.angle_min) / amp - 0.5)
                .floor()
                .max(0.0) as usize;
            let hi = (((angle + half - self.geometry.angle_min) / amp - 0.5).ceil() + 1.0).max(0.0)
                as usize;
            lo.min(self.sectors)..hi.min(self.sectors)
        };
        for s in sectors {
            out.extend((a_lo..a_hi).map(|a| s * self.anchors + a));
        }
    }

    /// Training targets of one scan into `out` (`S * A * 3`, objectness, Δd,
    /// Δl per anchor). Positives: best overlap `>= positive_overlap`, plus for
    /// each ground truth every anchor reaching its (non-zero) highest overlap.
    pub fn encode_into(
        &self,
        ground_truth: &[Point],
        positive_overlap: f64,
        out: &mut [f32],
    ) -> Result<(), PpnError> {
        self.check_len(out.len())?;
        check_overlap(positive_overlap)?;
        check_finite(ground_truth)?;
        out.fill(0.0);
        if ground_truth.is_empty() {
            return Ok(());
        }
        // Sparse bookkeeping: only anchors within 2r of some ground truth matter.
        let mut touched: Vec<(usize, f64, usize)> = Vec::new(); // (anchor, best overlap, best gt)
        let mut slot = std::collections::HashMap::<usize, usize>::new();
        let mut forced: Vec<usize> = Vec::new();
        let mut cand = Vec::new();
        let polar: Vec<(f64, f64)> = ground_truth.iter().map(|&p| point_to_polar(p)).collect();
        for (g, (&p, &(dist, angle))) in ground_truth.iter().zip(&polar).enumerate() {
            let xy = (p.x as f64, p.y as f64);
            self.candidates(dist, angle, &mut cand);
            let mut gt_best = 0.0f64;
            let mut gt_best_anchors: Vec<usize> = Vec::new();
            for &i in &cand {
                let o = self.overlap(i, xy);
                if o <= 0.0 {
                    continue;
                }
                let k = *slot.entry(i).or_insert_with(|| {
                    touched.push((i, 0.0, usize::MAX));
                    touched.len() - 1
                });
                // Strictly greater: ties keep the lower ground-truth index.
                if o > touched[k].1 {
                    touched[k].1 = o;
                    touched[k].2 = g;
                }
                if o > gt_best {
                    gt_best = o;
                    gt_best_anchors.clear();
                }
                if o == gt_best {
                    gt_best_anchors.push(i);
                }
            }
            forced.extend(gt_best_anchors);
        }
        let mut positive = std::collections::HashSet::<usize>::new();
        positive.extend(
            touched
                .iter()
                .filter(|t| t.1 >= positive_overlap)
                .map(|t| t.0),
        );
        positive.extend(forced);
        for &(i, _, g) in &touched {
            if !positive.contains(&i) {
                continue;
            }
            let (s, a) = (i / self.anchors, i % self.anchors);
            let (gt_dist, gt_angle) = polar[g];
            let anchor_dist = self.anchor_distance[a];
            out[i * CHANNELS] = 1.0;
            out[i * CHANNELS + 1] = ((gt_dist - anchor_dist) / self.depth) as f32;
            out[i * CHANNELS + 2] =
                ((gt_angle - self.sector_angle[s]) * anchor_dist / self.depth) as f32;
        }
        Ok(())
    }

    /// Training targets of one scan as a new `S * A * 3` vector.
    pub fn encode(
        &self,
        ground_truth: &[Point],
        positive_overlap: f64,
    ) -> Result<Vec<f32>, PpnError> {
        let mut out = vec![0.0; self.grid_len()];
        self.encode_into(ground_truth, positive_overlap, &mut out)?;
        Ok(out)
    }

    /// Training targets of a batch into `out` (`B * S * A * 3`, scan-major,
    /// so it reshapes to `(B, S, A, 3)`). Scans are encoded in parallel; the
    /// result is the same as encoding each scan alone.
    pub fn encode_batch_into(
        &self,
        ground_truth: &PerScan<Point>,
        positive_overlap: f64,
        out: &mut [f32],
    ) -> Result<(), PpnError> {
        let scans = ground_truth.num_scans();
        self.check_batch_len(out.len(), scans)?;
        check_overlap(positive_overlap)?;
        if scans == 0 {
            return Ok(());
        }
        out.par_chunks_mut(self.grid_len())
            .enumerate()
            .try_for_each(|(b, grid)| {
                self.encode_into(ground_truth.scan(b), positive_overlap, grid)
            })
    }

    /// Training targets of a batch as a new `B * S * A * 3` vector.
    pub fn encode_batch(
        &self,
        ground_truth: &PerScan<Point>,
        positive_overlap: f64,
    ) -> Result<Vec<f32>, PpnError> {
        let mut out = vec![0.0; ground_truth.num_scans() * self.grid_len()];
        self.encode_batch_into(ground_truth, positive_overlap, &mut out)?;
        Ok(out)
    }

    fn check_batch_len(&self, found: usize, scans: usize) -> Result<(), PpnError> {
        let expected = scans * self.grid_len();
        if found == expected {
            Ok(())
        } else {
            Err(PpnError::BatchSize {
                found,
                expected,
                scans,
                grid_len: self.grid_len(),
            })
        }
    }

    /// The literal encoding over every anchor and ground truth (test oracle
    /// for [`AnchorGrid::encode`], which only visits anchors near people).
    pub fn encode_literal(&self, ground_truth: &[Point], positive_overlap: f64) -> Vec<f32> {
        let n = self.sectors * self.anchors;
        let mut out = vec![0.0; self.grid_len()];
        if ground_truth.is_empty() {
            return out;
        }
        let xy: Vec<(f64, f64)> = ground_truth
            .iter()
            .map(|p| (p.x as f64, p.y as f64))
            .collect();
        let overlaps: Vec<Vec<f64>> = (0..n)
            .map(|i| xy.iter().map(|&g| self.overlap(i, g)).collect())
            .collect();
        let mut positive: Vec<bool> = overlaps
            .iter()
            .map(|o| o.iter().cloned().fold(0.0, f64::max) >= positive_overlap)
            .collect();
        for g in 0..xy.len() {
            let best = (0..n).map(|i| overlaps[i][g]).fold(0.0, f64::max);
            if best > 0.0 {
                (0..n)
                    .filter(|&i| overlaps[i][g] == best)
                    .for_each(|i| positive[i] = true);
            }
        }
        for i in (0..n).filter(|&i| positive[i]) {
            // The anchor's best ground truth: first maximum.
            let g = (0..xy.len()).fold(0, |b, g| {
                if overlaps[i][g] > overlaps[i][b] {
                    g
                } else {
                    b
                }
            });
            let (gt_dist, gt_angle) = point_to_polar(ground_truth[g]);
            let (s, a) = (i / self.anchors, i % self.anchors);
            out[i * CHANNELS] = 1.0;
            out[i * CHANNELS + 1] = ((gt_dist - self.anchor_distance[a]) / self.depth) as f32;
            out[i * CHANNELS + 2] =
                ((gt_angle - self.sector_angle[s]) * self.anchor_distance[a] / self.depth) as f32;
        }
        out
    }

    fn check_len(&self, found: usize) -> Result<(), PpnError> {
        if found == self.grid_len() {
            Ok(())
        } else {
            Err(PpnError::GridSize {
                found,
                expected: self.grid_len(),
                sectors: self.sectors,
                anchors: self.anchors,
            })
        }
    }

    /// Decodes one scan's network output (`S * A * 3`, channel 0 already a
    /// probability): candidates with score `>= threshold` in descending score
    /// (ties: lower flat index first), then greedy NMS at `2 * person_radius`.
    pub fn decode(&self, grid: &[f32], threshold: f32) -> Result<Vec<Detection>, PpnError> {
        self.decode_with(grid, threshold, 2.0 * self.geometry.person_radius)
    }

    /// [`AnchorGrid::decode`] with an explicit NMS distance (metres; 0 keeps
    /// every candidate).
    pub fn decode_with(
        &self,
        grid: &[f32],
        threshold: f32,
        nms_distance: f64,
    ) -> Result<Vec<Detection>, PpnError> {
        self.check_len(grid.len())?;
        if !(nms_distance >= 0.0) {
            return Err(PpnError::NmsDistance(nms_distance));
        }
        let mut candidates: Vec<(usize, Detection)> = Vec::new();
        for (i, cell) in grid.chunks_exact(CHANNELS).enumerate() {
            let score = cell[0];
            // `!(score >= threshold)` also drops NaN scores.
            if !(score >= threshold) {
                continue;
            }
            let (s, a) = (i / self.anchors, i % self.anchors);
            let anchor_dist = self.anchor_distance[a];
            let dist = anchor_dist + cell[1] as f64 * self.depth;
            let angle = self.sector_angle[s] + cell[2] as f64 * self.depth / anchor_dist;
            let (x, y) = ((dist * angle.cos()) as f32, (dist * angle.sin()) as f32);
            if x.is_finite() && y.is_finite() {
                candidates.push((i, Detection { score, x, y }));
            }
        }
        candidates.sort_by(|a, b| b.1.score.total_cmp(&a.1.score).then(a.0.cmp(&b.0)));
        let sorted: Vec<Detection> = candidates.into_iter().map(|(_, d)| d).collect();
        Ok(nms(&sorted, nms_distance))
    }

    /// Decodes a batch (`B * S * A * 3`, scan-major) in parallel: detections
    /// per scan, each scan's in descending score order.
    pub fn decode_batch(
        &self,
        grids: &[f32],
        threshold: f32,
        nms_distance: f64,
    ) -> Result<PerScan<Detection>, PpnError> {
        let scans = grids.len() / self.grid_len();
        self.check_batch_len(grids.len(), scans)?;
        let per_scan: Vec<Vec<Detection>> = grids
            .par_chunks_exact(self.grid_len())
            .map(|grid| self.decode_with(grid, threshold, nms_distance))
            .collect::<Result<_, _>>()?;
        Ok(PerScan::from_scans(per_scan))
    }
}

fn check_overlap(positive_overlap: f64) -> Result<(), PpnError> {
    // Zero would make every anchor positive, which no sparse encoding (and no
    // sane training) wants.
    if positive_overlap > 0.0 && positive_overlap <= 1.0 {
        Ok(())
    } else {
        Err(PpnError::PositiveOverlap(positive_overlap))
    }
}

fn check_finite(ground_truth: &[Point]) -> Result<(), PpnError> {
    match ground_truth
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite()))
    {
        None => Ok(()),
        Some(index) => Err(PpnError::NonFiniteGroundTruth {
            index,
            x: ground_truth[index].x,
            y: ground_truth[index].y,
        }),
    }
}

/// Greedy distance NMS over detections already in priority order: keeps a
/// detection unless it lies strictly closer than `min_distance` to one kept.
pub fn nms(sorted: &[Detection], min_distance: f64) -> Vec<Detection> {
    let mut kept: Vec<Detection> = Vec::new();
    for &d in sorted {
        let close = kept.iter().any(|k| {
            let (dx, dy) = (d.x as f64 - k.x as f64, d.y as f64 - k.y as f64);
            (dx * dx + dy * dy).sqrt() < min_distance
        });
        if !close {
            kept.push(d);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_sizes_of_known_sensors() {
        let frog = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        assert_eq!((frog.sectors(), frog.anchors()), (120, 30));
        let drow = AnchorGrid::new(ScanGeometry::drow()).unwrap();
        assert_eq!((drow.sectors(), drow.anchors()), (75, 52));
    }

    #[test]
    fn hand_computed_anchor_positions() {
        let g = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        // Δ = 9.8 / 30; anchor 0 at 0.2 + Δ/2; sector 0 at -π/2 + 0.5 π/120.
        let depth = 9.8 / 30.0;
        assert!((g.depth() - depth).abs() < 1e-15);
        assert!((g.anchor_distance(0) - (0.2 + 0.5 * depth)).abs() < 1e-15);
        assert!((g.anchor_distance(29) - (0.2 + 29.5 * depth)).abs() < 1e-12);
        let pi = std::f64::consts::PI;
        assert!((g.sector_angle(0) - (-pi / 2.0 + 0.5 * pi / 120.0)).abs() < 1e-15);
        assert!((g.sector_amplitude() - pi / 120.0).abs() < 1e-15);
        let (x, y) = g.centre(5 * 30 + 7);
        let (d, a) = (0.2 + 7.5 * depth, -pi / 2.0 + 5.5 * pi / 120.0);
        assert!((x - d * a.cos()).abs() < 1e-12 && (y - d * a.sin()).abs() < 1e-12);
    }

    #[test]
    fn hand_computed_target() {
        let g = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        // A person exactly on anchor (s = 60, a = 10): overlap 1 there.
        let (x, y) = g.centre(60 * 30 + 10);
        let t = g
            .encode(
                &[Point {
                    x: x as f32,
                    y: y as f32,
                }],
                0.25,
            )
            .unwrap();
        let i = (60 * 30 + 10) * 3;
        assert_eq!(t[i], 1.0);
        assert!(t[i + 1].abs() < 1e-5 && t[i + 2].abs() < 1e-5);
        // The neighbour one anchor deeper: overlap 1 - Δ / 0.8 = 0.59 >= 0.25, Δd = -1.
        let j = (60 * 30 + 11) * 3;
        assert_eq!(t[j], 1.0);
        assert!((t[j + 1] + 1.0).abs() < 1e-5);
        // Two anchors deeper: 1 - 2Δ/0.8 = 0.183 < 0.25: negative, regression zeroed.
        let k = (60 * 30 + 12) * 3;
        assert_eq!(&t[k..k + 3], &[0.0, 0.0, 0.0]);
        assert!(g.encode(&[], 0.25).unwrap().iter().all(|&v| v == 0.0));
    }

    #[test]
    fn best_anchor_is_positive_even_below_threshold() {
        let g = AnchorGrid::new(ScanGeometry::frog()).unwrap();
        let t = g.encode(&[Point { x: 5.0, y: 0.3 }], 0.99).unwrap();
        assert_eq!(t.chunks_exact(3).filter(|c| c[0] == 1.0).count(), 1);
    }

    #[test]
    fn nms_keeps_strictly_far() {
        let d = |score, x| Detection { score, x, y: 0.0 };
        let kept = nms(&[d(0.9, 0.0), d(0.8, 0.79), d(0.7, 0.8), d(0.6, 1.7)], 0.8);
        assert_eq!(kept, vec![d(0.9, 0.0), d(0.7, 0.8), d(0.6, 1.7)]);
    }
}
