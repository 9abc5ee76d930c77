//! Per-scan matching of detections to ground truth under the two evaluation
//! protocols (SPEC sections 4 and 5), each as a fast implementation and as a
//! slow literal oracle ([`oracle`]) kept for tests.
//!
//! Both protocols admit a scan's detections one at a time and credit the
//! `k`-th admitted detection with `TP(k) - TP(k-1)`, where `TP(k)` is
//! recomputed over the first `k` admissions. The credit is 0 or 1.
//!
//! Why the fast FROG version is exact: the greedy pass of SPEC 4.1 visits every
//! admitted detection whose nearest ground truth lies within `d` (the visit is
//! in ascending distance and stops at the first one beyond `d`), and each such
//! detection claims its nearest ground truth unless taken. So `TP(k)` is the
//! number of *distinct* nearest ground truths among admitted detections within
//! `d`, whatever the visiting order, and detection `k` is credited exactly when
//! it is within `d` of its nearest ground truth and no earlier admitted
//! detection within `d` had the same one. Nearest ground truths do not depend
//! on `d`, so one pass of nearest-neighbour search serves every distance.
//!
//! Why the fast DROW version is exact: `TP(k)` is a maximum bipartite matching
//! size. Given a maximum matching of the first `k - 1` detections, any
//! augmenting path after admitting detection `k` must start at `k` (otherwise it
//! would have augmented the earlier matching), so one augmenting-path search
//! from `k` decides its credit (Berge's theorem).

use crate::scans::{Detection, Point};

/// Which evaluation protocol to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Protocol {
    /// The FROG benchmark: greedy nearest-ground-truth matching, distances in float32.
    Frog,
    /// DROW / DR-SPAAM: optimal assignment, distances in float64.
    Drow,
}

impl Protocol {
    /// Lower-case name used in file names and reports.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Frog => "frog",
            Protocol::Drow => "drow",
        }
    }

    /// The protocol called `name` (`"frog"` or `"drow"`, any case).
    pub fn from_name(name: &str) -> Option<Protocol> {
        match name.to_ascii_lowercase().as_str() {
            "frog" => Some(Protocol::Frog),
            "drow" => Some(Protocol::Drow),
            _ => None,
        }
    }
}

/// Total order on scores for sorting in descending order; NaN sorts last.
///
/// Inputs are validated to be finite before evaluation, but sorting must stay
/// a total order so that bad data can never make a sort panic.
#[inline]
pub fn descending_score_key(score: f32) -> u32 {
    // -0.0 == 0.0, so both must share a key (equal scores form one run).
    let score = if score == 0.0 { 0.0 } else { score };
    // Map f32 to u32 so that larger floats give smaller keys.
    let bits = score.to_bits();
    let ascending = if bits & 0x8000_0000 != 0 {
        !bits
    } else {
        bits | 0x8000_0000
    };
    if score.is_nan() {
        u32::MAX
    } else {
        !ascending
    }
}

/// Fills `order` with the indices of `dets` in the protocol's admission order.
///
/// FROG: descending score, ties in file order (a stable sort).
/// DROW: descending score, ties in reverse file order (DR-SPAAM reverses a
/// stable ascending sort).
pub fn admission_order(protocol: Protocol, dets: &[Detection], order: &mut Vec<usize>) {
    order.clear();
    order.extend(0..dets.len());
    // Keys are unique (the index breaks every tie), so an unstable sort
    // gives the one stable order, without a stable sort's buffer.
    let score = |i: usize| (descending_score_key(dets[i].score) as u64) << 32;
    match protocol {
        Protocol::Frog => order.sort_unstable_by_key(|&i| score(i) | i as u64),
        Protocol::Drow => order.sort_unstable_by_key(|&i| score(i) | (u32::MAX as u64 - i as u64)),
    }
}

/// Euclidean distance computed in float32 as the FROG benchmark does
/// (`sqrt(dx*dx + dy*dy)`, no fused multiply-add).
#[inline]
pub fn distance_f32(a: Point, b: Point) -> f32 {
    let dx = a.x - b.x;
    let dy = a.y - b.y;
    (dx * dx + dy * dy).sqrt()
}

/// Euclidean distance computed in float64 as DR-SPAAM's `cdist` does.
#[inline]
pub fn distance_f64(a: Point, b: Point) -> f64 {
    let dx = a.x as f64 - b.x as f64;
    let dy = a.y as f64 - b.y as f64;
    (dx * dx + dy * dy).sqrt()
}

/// The ground truth nearest to `p` (float32 distance; ties go to the lower
/// index) and that distance, or `None` when there is no ground truth.
#[inline]
pub fn nearest_ground_truth(gt: &[Point], p: Point) -> Option<(usize, f32)> {
    let mut best: Option<(usize, f32)> = None;
    for (j, &g) in gt.iter().enumerate() {
        let dist = distance_f32(p, g);
        match best {
            // `!(dist >= b)` rather than `dist < b` so that a NaN best is replaced.
            Some((_, b)) if !(dist < b) && !b.is_nan() => {}
            _ => best = Some((j, dist)),
        }
    }
    best
}

/// FROG credits from precomputed nearest ground truths.
///
/// `nearest[k]` is the nearest ground truth of the `k`-th admitted detection
/// (from [`nearest_ground_truth`]); `taken` is scratch space of at least
/// `num_gt` entries. Writes one credit (0 or 1) per admitted detection.
pub fn frog_credits_from_nearest(
    nearest: &[Option<(usize, f32)>],
    num_gt: usize,
    d: f32,
    taken: &mut Vec<bool>,
    credits: &mut [u8],
) {
    taken.clear();
    taken.resize(num_gt, false);
    for (credit, near) in credits.iter_mut().zip(nearest) {
        *credit = match *near {
            Some((g, dist)) if dist <= d && !taken[g] => {
                taken[g] = true;
                1
            }
            _ => 0,
        };
    }
}

/// FROG matching of one scan at up to [`MASK_DISTANCES`] distances, with
/// reusable scratch space: the one per-scan FROG pipeline (admission order,
/// nearest ground truths, credits) that every fast path uses.
#[derive(Debug, Default, Clone)]
pub struct FrogMatcher {
    admit: Vec<usize>,
    nearest: Vec<Option<(usize, f32)>>,
    taken: Vec<u64>,
    masks: Vec<u64>,
}

/// What [`FrogMatcher::run`] found, per admitted detection in admission order.
pub struct FrogScan<'a> {
    /// Index into the scan's detections.
    pub admitted: &'a [usize],
    /// Nearest ground truth (index into the scan's ground truth) and its
    /// float32 distance, `None` without ground truth.
    pub nearest: &'a [Option<(usize, f32)>],
    /// Bit `k`: the credit at `thresholds[k]`.
    pub credits: &'a [u64],
}

impl FrogMatcher {
    /// Creates a matcher with empty scratch space.
    pub fn new() -> Self {
        Self::default()
    }

    /// Matches `dets` against `gt` at `thresholds` (the first 64).
    pub fn run(&mut self, gt: &[Point], dets: &[Detection], thresholds: &[f32]) -> FrogScan<'_> {
        admission_order(Protocol::Frog, dets, &mut self.admit);
        self.nearest.clear();
        self.nearest.extend(
            self.admit
                .iter()
                .map(|&i| nearest_ground_truth(gt, dets[i].point())),
        );
        self.masks.clear();
        self.masks.resize(dets.len(), 0);
        frog_credit_masks(
            &self.nearest,
            gt.len(),
            thresholds,
            &mut self.taken,
            &mut self.masks,
        );
        FrogScan {
            admitted: &self.admit,
            nearest: &self.nearest,
            credits: &self.masks,
        }
    }
}

/// Most distances [`frog_credit_masks`] handles in one call.
pub const MASK_DISTANCES: usize = 64;

/// FROG credits at up to [`MASK_DISTANCES`] distances in one pass: bit `k`
/// of `masks[j]` is the credit of the `j`-th admitted detection at
/// `thresholds[k]`, exactly what [`frog_credits_from_nearest`] gives at
/// that distance alone (each distance has its own set of taken ground
/// truths, here one bit per distance in `taken[g]`). Thresholds beyond the
/// first 64 are ignored: call again with the next ones.
pub fn frog_credit_masks(
    nearest: &[Option<(usize, f32)>],
    num_gt: usize,
    thresholds: &[f32],
    taken: &mut Vec<u64>,
    masks: &mut [u64],
) {
    let thresholds = &thresholds[..thresholds.len().min(MASK_DISTANCES)];
    taken.clear();
    taken.resize(num_gt, 0);
    for (mask, near) in masks.iter_mut().zip(nearest) {
        *mask = match *near {
            Some((g, dist)) => {
                let within = thresholds
                    .iter()
                    .enumerate()
                    .fold(0u64, |m, (k, &d)| m | (u64::from(dist <= d) << k));
                let credited = within & !taken[g];
                taken[g] |= credited;
                credited
            }
            None => 0,
        };
    }
}

/// FROG credits of one scan; `admitted` holds the detections' positions in
/// admission order. Convenience wrapper over [`frog_credits_from_nearest`].
pub fn frog_credits(gt: &[Point], admitted: &[Point], d: f32) -> Vec<u8> {
    let nearest: Vec<_> = admitted
        .iter()
        .map(|&p| nearest_ground_truth(gt, p))
        .collect();
    let mut credits = vec![0; admitted.len()];
    frog_credits_from_nearest(&nearest, gt.len(), d, &mut Vec::new(), &mut credits);
    credits
}

/// Incremental maximum bipartite matching for the DROW protocol, with
/// reusable scratch buffers (one per thread).
#[derive(Debug, Default, Clone)]
pub struct DrowMatcher {
    /// Flattened `(detection, ground truth)` float64 distances, row-major.
    distances: Vec<f64>,
    /// Per admitted detection, the ground truths within `d` (CSR layout).
    adjacency: Vec<u32>,
    adjacency_start: Vec<usize>,
    /// `owner[g]`: the admitted detection currently matched to ground truth `g`.
    owner: Vec<u32>,
    /// `visit_stamp[g] == stamp` marks `g` as visited in the current search.
    visit_stamp: Vec<u32>,
    stamp: u32,
    stack: Vec<(u32, u32)>,
    /// Detections of the loaded scan.
    loaded: usize,
}

const NO_OWNER: u32 = u32::MAX;

impl DrowMatcher {
    /// Creates a matcher with empty scratch space.
    pub fn new() -> Self {
        Self::default()
    }

    /// Loads one scan: computes all detection/ground-truth distances once, so
    /// that [`DrowMatcher::credits`] can then run for several distances.
    pub fn load(&mut self, gt: &[Point], admitted: &[Point]) {
        self.distances.clear();
        for &p in admitted {
            self.distances
                .extend(gt.iter().map(|&g| distance_f64(p, g)));
        }
        self.owner.clear();
        self.owner.resize(gt.len(), NO_OWNER);
        self.visit_stamp.clear();
        self.visit_stamp.resize(gt.len(), 0);
        self.stamp = 0;
        self.loaded = admitted.len();
    }

    /// DROW credits of the loaded scan at association distance `d` (a pair
    /// counts when its float64 distance is `<= d`), one per loaded detection;
    /// entries of `credits` beyond the loaded detections are set to 0.
    pub fn credits(&mut self, d: f64, credits: &mut [u8]) {
        let num_gt = self.owner.len();
        let num_det = credits.len().min(self.loaded);
        credits[num_det..].fill(0);
        let credits = &mut credits[..num_det];
        self.adjacency.clear();
        self.adjacency_start.clear();
        for k in 0..num_det {
            self.adjacency_start.push(self.adjacency.len());
            let row = &self.distances[k * num_gt..(k + 1) * num_gt];
            self.adjacency.extend(
                row.iter()
                    .enumerate()
                    .filter(|(_, &x)| x <= d)
                    .map(|(g, _)| g as u32),
            );
        }
        self.adjacency_start.push(self.adjacency.len());
        self.owner.fill(NO_OWNER);
        for (k, credit) in credits.iter_mut().enumerate() {
            *credit = u8::from(self.augment(k as u32));
        }
    }

    fn neighbours(&self, det: u32) -> &[u32] {
        let det = det as usize;
        &self.adjacency[self.adjacency_start[det]..self.adjacency_start[det + 1]]
    }

    /// Searches an augmenting path from the unmatched detection `root`
    /// (iteratively, so adversarial scans cannot overflow the stack) and
    /// applies it. Returns whether the matching grew.
    fn augment(&mut self, root: u32) -> bool {
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.visit_stamp.fill(0);
            self.stamp = 1;
        }
        self.stack.clear();
        self.stack.push((root, 0));
        while let Some(&(det, pos)) = self.stack.last() {
            let Some(&g) = self.neighbours(det).get(pos as usize) else {
                self.stack.pop();
                continue;
            };
            self.stack.last_mut().expect("stack is non-empty").1 += 1;
            let g = g as usize;
            if self.visit_stamp[g] == self.stamp {
                continue;
            }
            self.visit_stamp[g] = self.stamp;
            let owner = self.owner[g];
            if owner == NO_OWNER {
                // Flip the path: every detection on the stack takes the ground
                // truth it is currently exploring.
                for i in 0..self.stack.len() {
                    let (d_i, p_i) = self.stack[i];
                    let g_i = self.neighbours(d_i)[p_i as usize - 1] as usize;
                    self.owner[g_i] = d_i;
                }
                return true;
            }
            self.stack.push((owner, 0));
        }
        false
    }
}

/// DROW credits of one scan; `admitted` holds the detections' positions in
/// admission order. Convenience wrapper over [`DrowMatcher`].
pub fn drow_credits(gt: &[Point], admitted: &[Point], d: f64) -> Vec<u8> {
    let mut matcher = DrowMatcher::new();
    matcher.load(gt, admitted);
    let mut credits = vec![0; admitted.len()];
    matcher.credits(d, &mut credits);
    credits
}

/// Slow, literal transcriptions of both protocols: `TP(k)` recomputed from
/// scratch after every admission, exactly as the SPEC words it. Test oracles
/// only; quadratic to cubic per scan.
pub mod oracle {
    use crate::scans::Point;

    // The oracles' own distances, written from SPEC 4 and 5 (not the fast
    // path's functions), so that a mistake there cannot hide in both.
    fn distance_f32(a: Point, b: Point) -> f32 {
        let (dx, dy) = (a.x - b.x, a.y - b.y);
        let squared: f32 = dx * dx + dy * dy;
        squared.sqrt()
    }

    fn distance_f64(a: Point, b: Point) -> f64 {
        let (dx, dy) = (a.x as f64 - b.x as f64, a.y as f64 - b.y as f64);
        (dx * dx + dy * dy).sqrt()
    }

    /// `TP(k)` of SPEC 4.1, computed literally.
    pub fn frog_true_positives(gt: &[Point], admitted: &[Point], d: f32) -> usize {
        if gt.is_empty() {
            return 0;
        }
        // Pair every admitted detection with its nearest ground truth.
        let mut pairs: Vec<(f32, usize, usize)> = admitted
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                let mut best = 0;
                for j in 1..gt.len() {
                    if distance_f32(p, gt[j]) < distance_f32(p, gt[best]) {
                        best = j;
                    }
                }
                (distance_f32(p, gt[best]), i, best)
            })
            .collect();
        // Visit in ascending distance, earlier admitted first on ties.
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut taken = vec![false; gt.len()];
        let mut tp = 0;
        for (dist, _, g) in pairs {
            if dist > d {
                break;
            }
            if taken[g] {
                continue;
            }
            taken[g] = true;
            tp += 1;
        }
        tp
    }

    /// Credits `TP(k) - TP(k-1)` for `k = 1..=n`, from a `TP` computed from scratch.
    fn credits_from_totals(n: usize, true_positives: impl Fn(usize) -> usize) -> Vec<u8> {
        let mut previous = 0;
        (1..=n)
            .map(|k| {
                let tp = true_positives(k);
                let credit = (tp - previous) as u8;
                previous = tp;
                credit
            })
            .collect()
    }

    /// FROG credits by literal recomputation after every admission.
    pub fn frog_credits(gt: &[Point], admitted: &[Point], d: f32) -> Vec<u8> {
        credits_from_totals(admitted.len(), |k| {
            frog_true_positives(gt, &admitted[..k], d)
        })
    }

    /// Maximum matching size between `admitted` and `gt` where a pair counts
    /// when its float64 distance is `<= d`: textbook recursive Kuhn, from scratch.
    pub fn drow_true_positives(gt: &[Point], admitted: &[Point], d: f64) -> usize {
        fn try_kuhn(
            det: usize,
            close: &[Vec<bool>],
            seen: &mut [bool],
            owner: &mut [Option<usize>],
        ) -> bool {
            for g in 0..owner.len() {
                if close[det][g] && !seen[g] {
                    seen[g] = true;
                    if owner[g].is_none_or(|other| try_kuhn(other, close, seen, owner)) {
                        owner[g] = Some(det);
                        return true;
                    }
                }
            }
            false
        }
        let close: Vec<Vec<bool>> = admitted
            .iter()
            .map(|&p| gt.iter().map(|&g| distance_f64(p, g) <= d).collect())
            .collect();
        let mut owner = vec![None; gt.len()];
        (0..admitted.len())
            .filter(|&det| try_kuhn(det, &close, &mut vec![false; gt.len()], &mut owner))
            .count()
    }

    /// DROW credits by literal recomputation after every admission.
    pub fn drow_credits(gt: &[Point], admitted: &[Point], d: f64) -> Vec<u8> {
        credits_from_totals(admitted.len(), |k| {
            drow_true_positives(gt, &admitted[..k], d)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f32, y: f32) -> Point {
        Point { x, y }
    }

    #[test]
    fn reassociation_moves_credit_without_changing_total() {
        // One ground truth; the first detection is far but within d, the second closer.
        let gt = [p(0.0, 0.0)];
        let admitted = [p(0.4, 0.0), p(0.1, 0.0)];
        assert_eq!(frog_credits(&gt, &admitted, 0.5), vec![1, 0]);
        assert_eq!(oracle::frog_credits(&gt, &admitted, 0.5), vec![1, 0]);
    }

    #[test]
    fn frog_never_offers_second_nearest() {
        // Both detections are nearest to gt 0; gt 1 is within d of the second
        // but FROG does not offer it. DROW's optimal assignment does.
        let gt = [p(0.0, 0.0), p(0.6, 0.0)];
        let admitted = [p(0.05, 0.0), p(0.25, 0.0)];
        assert_eq!(frog_credits(&gt, &admitted, 0.4), vec![1, 0]);
        assert_eq!(oracle::frog_credits(&gt, &admitted, 0.4), vec![1, 0]);
        assert_eq!(drow_credits(&gt, &admitted, 0.4), vec![1, 1]);
        assert_eq!(oracle::drow_credits(&gt, &admitted, 0.4), vec![1, 1]);
    }

    #[test]
    fn drow_augmenting_path_rematches() {
        // det0 can take g0 or g1; det1 only g0: optimal assignment rematches det0.
        let gt = [p(0.0, 0.0), p(0.5, 0.0)];
        let admitted = [p(0.25, 0.0), p(-0.2, 0.0)];
        assert_eq!(drow_credits(&gt, &admitted, 0.3), vec![1, 1]);
    }

    #[test]
    fn nearest_ties_go_to_lower_index() {
        let gt = [p(1.0, 0.0), p(-1.0, 0.0)];
        assert_eq!(nearest_ground_truth(&gt, p(0.0, 0.0)), Some((0, 1.0)));
        assert_eq!(nearest_ground_truth(&[], p(0.0, 0.0)), None);
    }

    #[test]
    fn boundary_distance_counts() {
        let gt = [p(0.0, 0.0)];
        assert_eq!(frog_credits(&gt, &[p(0.5, 0.0)], 0.5), vec![1]);
        assert_eq!(drow_credits(&gt, &[p(0.5, 0.0)], 0.5), vec![1]);
        assert_eq!(frog_credits(&gt, &[p(0.5001, 0.0)], 0.5), vec![0]);
    }

    #[test]
    fn drow_credits_ignore_slots_beyond_the_loaded_scan() {
        let gt = [Point { x: 0.0, y: 0.0 }];
        let dets = [Point { x: 0.1, y: 0.0 }];
        let mut matcher = DrowMatcher::new();
        matcher.load(&gt, &dets);
        let mut credits = [7u8; 4];
        matcher.credits(0.5, &mut credits);
        assert_eq!(credits, [1, 0, 0, 0]);
        let mut short: [u8; 0] = [];
        matcher.credits(0.5, &mut short);
    }

    #[test]
    fn admission_orders() {
        let dets = [
            Detection {
                score: 0.5,
                x: 0.0,
                y: 0.0,
            },
            Detection {
                score: 0.9,
                x: 0.0,
                y: 0.0,
            },
            Detection {
                score: 0.5,
                x: 0.0,
                y: 0.0,
            },
        ];
        let mut order = Vec::new();
        admission_order(Protocol::Frog, &dets, &mut order);
        assert_eq!(order, vec![1, 0, 2]);
        admission_order(Protocol::Drow, &dets, &mut order);
        assert_eq!(order, vec![1, 2, 0]);
    }

    #[test]
    fn descending_key_orders_all_floats() {
        let xs = [
            f32::INFINITY,
            f32::MAX,
            1.0,
            0.5,
            f32::MIN_POSITIVE,
            1e-45,
            0.0,
            -0.0,
            -1e-45,
            -1.0,
            f32::MIN,
            f32::NEG_INFINITY,
        ];
        for w in xs.windows(2) {
            let (a, b) = (descending_score_key(w[0]), descending_score_key(w[1]));
            // Larger scores sort strictly first; only 0 and -0 share a key.
            if w[0] == w[1] {
                assert_eq!(a, b, "{w:?}");
            } else {
                assert!(a < b, "{w:?}");
            }
        }
        // Every pair of a spread of floats orders as the floats do.
        let spread: Vec<f32> = (0..2000u32)
            .map(|i| f32::from_bits(i.wrapping_mul(2_654_435_761)))
            .filter(|f| !f.is_nan())
            .collect();
        for &a in &spread {
            for &b in spread.iter().take(50) {
                let (ka, kb) = (descending_score_key(a), descending_score_key(b));
                assert_eq!(ka.cmp(&kb), b.partial_cmp(&a).unwrap(), "{a} vs {b}");
            }
        }
        assert_eq!(descending_score_key(f32::NAN), u32::MAX);
        assert_eq!(descending_score_key(0.0), descending_score_key(-0.0));
    }
}
