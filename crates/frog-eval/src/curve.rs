//! Precision-recall curves and the metrics derived from them (SPEC 4 and 5).
//!
//! Element-wise formulas (F1, |P - R|) are evaluated in float32 like the
//! reference NumPy code, so that arg-max/arg-min pick the same point; sums
//! (AP mean, trapezoid area) accumulate in float64.

use serde::Serialize;

/// One precision-recall curve: parallel arrays, one entry per emitted point.
///
/// The three arrays always have the same length: outside this crate a curve
/// is built by [`PrCurve::from_parts`] (which checks it) or
/// [`PrCurve::push_counts`], and read through its accessors.
/// Equality is bitwise, so that two curves with `NaN` recall (no ground
/// truth at all) compare equal when they are the same bits.
#[derive(Debug, Clone, Default)]
pub struct PrCurve {
    pub(crate) recall: Vec<f32>,
    pub(crate) precision: Vec<f32>,
    /// The score of the detection at which the point was emitted.
    pub(crate) threshold: Vec<f32>,
}

/// Arrays of different lengths given as one curve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("a curve needs as many recall ({recall}), precision ({precision}) and threshold ({threshold}) values")]
pub struct CurveLengthError {
    pub recall: usize,
    pub precision: usize,
    pub threshold: usize,
}

impl PartialEq for PrCurve {
    fn eq(&self, other: &Self) -> bool {
        let same = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        same(&self.recall, &other.recall)
            && same(&self.precision, &other.precision)
            && same(&self.threshold, &other.threshold)
    }
}

impl PrCurve {
    /// A curve from its three arrays, which must have the same length.
    pub fn from_parts(
        recall: Vec<f32>,
        precision: Vec<f32>,
        threshold: Vec<f32>,
    ) -> Result<Self, CurveLengthError> {
        if recall.len() == precision.len() && recall.len() == threshold.len() {
            Ok(Self {
                recall,
                precision,
                threshold,
            })
        } else {
            Err(CurveLengthError {
                recall: recall.len(),
                precision: precision.len(),
                threshold: threshold.len(),
            })
        }
    }

    /// Recall of every point.
    pub fn recall(&self) -> &[f32] {
        &self.recall
    }

    /// Precision of every point.
    pub fn precision(&self) -> &[f32] {
        &self.precision
    }

    /// The score of the detection at which each point was emitted.
    pub fn threshold(&self) -> &[f32] {
        &self.threshold
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.recall.len()
    }

    /// Whether the curve has no point (no detections).
    pub fn is_empty(&self) -> bool {
        self.recall.is_empty()
    }

    /// Appends a point from running counts, computed in float64 and stored as
    /// float32 (SPEC 4).
    pub fn push_counts(
        &mut self,
        true_positives: u64,
        admitted: u64,
        total_ground_truth: u64,
        score: f32,
    ) {
        let (recall, precision) = point_of(true_positives, admitted, total_ground_truth);
        self.precision.push(precision);
        self.recall.push(recall);
        self.threshold.push(score);
    }
}

/// `(recall, precision)` of a point from running counts, computed in float64
/// and stored as float32 (SPEC 4); recall is NaN without ground truth.
#[inline]
pub fn point_of(true_positives: u64, admitted: u64, total_ground_truth: u64) -> (f32, f32) {
    (
        (true_positives as f64 / total_ground_truth as f64) as f32,
        (true_positives as f64 / admitted as f64) as f32,
    )
}

/// The summary metrics of one curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Interpolated AP at the requested number of recall levels (101 by default).
    pub ap: f64,
    /// Interpolated AP at 11 recall levels (the released `benchmark.py` default).
    pub ap11: f64,
    /// Trapezoidal area under the curve (scikit-learn `auc`, DROW's AP).
    pub auc: f64,
    pub peak_f1: f64,
    /// The score at the Peak-F1 point: the natural deployment `score_threshold`.
    pub peak_f1_threshold: f64,
    pub eer: f64,
    pub points: usize,
}

/// How the equal-error rate is located; the two protocols differ (SPEC 4, 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EerRule {
    Frog,
    Drow,
}

impl Metrics {
    /// Computes every metric of `curve`, with `ap_points` recall levels for
    /// `ap`, in one forward pass over the points ([`MetricsAccumulator`]).
    /// [`Metrics::of_separately`] is its slow, literal twin.
    pub fn of(curve: &PrCurve, ap_points: usize, eer_rule: EerRule) -> Self {
        let mut acc = MetricsAccumulator::new(ap_points, eer_rule);
        let n = curve
            .len()
            .min(curve.precision.len())
            .min(curve.threshold.len());
        for i in 0..n {
            acc.push(curve.recall[i], curve.precision[i], curve.threshold[i]);
        }
        acc.finish().unwrap_or_else(|partial| Metrics {
            eer: eer_drow(curve),
            ..partial.0
        })
    }

    /// The same metrics, each computed by its own function from its
    /// definition: the test oracle of [`Metrics::of`].
    pub fn of_separately(curve: &PrCurve, ap_points: usize, eer_rule: EerRule) -> Self {
        let (peak_f1, peak_f1_threshold) = peak_f1(curve);
        Metrics {
            ap: interpolated_ap(curve, ap_points),
            ap11: interpolated_ap(curve, 11),
            auc: trapezoid_auc(curve),
            peak_f1,
            peak_f1_threshold,
            eer: match eer_rule {
                EerRule::Frog => eer_frog(curve),
                EerRule::Drow => eer_drow(curve),
            },
            points: curve.len(),
        }
    }
}

/// Running first minimum of `|P - R|` (NaN skipped), with the P and R there.
#[derive(Debug, Clone, Copy, Default)]
struct ArgminDiff {
    best: Option<(f32, f32, f32)>,
}

impl ArgminDiff {
    #[inline(always)]
    fn push(&mut self, p: f32, r: f32) {
        let diff = (p - r).abs();
        if !diff.is_nan() && self.best.is_none_or(|(d, _, _)| diff < d) {
            self.best = Some((diff, p, r));
        }
    }

    /// `(P + R) / 2` at the minimum.
    fn eer(self) -> f64 {
        self.best
            .map_or(f64::NAN, |(_, p, r)| (p as f64 + r as f64) / 2.0)
    }
}

/// The DROW EER pairs precision and recall at different indices on this
/// curve (first non-zero precision != first non-zero recall), which one
/// forward pass cannot do; the metrics carry everything else. Curves built
/// from counts never have it: with ground truth, P and R become non-zero at
/// the first true positive; without, R is NaN from the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MisalignedEer(pub Metrics);

/// Every metric of a curve fed one point at a time, in curve order: AP at
/// two level counts, trapezoidal AUC, Peak-F1 and its threshold, and the EER
/// of either rule. The evaluator feeds it while walking a curve, so metrics
/// need no second pass and curves need not be stored to be summarised.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    eer_rule: EerRule,
    ap: LevelMaxima,
    ap11: LevelMaxima,
    points: usize,
    best_f1: Option<(f32, f32)>,
    area: f64,
    never_up: bool,
    some_down: bool,
    previous: Option<(f32, f32)>,
    first_p: Option<usize>,
    first_r: Option<usize>,
    /// `|P - R|` argmins from index 0, from the first non-zero P, from the
    /// first non-zero R and from the later of those two: whichever the EER
    /// rule picks at the end.
    from_zero: ArgminDiff,
    from_p: ArgminDiff,
    from_r: ArgminDiff,
    from_both: ArgminDiff,
    /// Whether some point had a recall that is not NaN.
    recall_defined: bool,
}

impl MetricsAccumulator {
    pub fn new(ap_points: usize, eer_rule: EerRule) -> Self {
        Self {
            eer_rule,
            ap: LevelMaxima::new(ap_points),
            ap11: LevelMaxima::new(11),
            points: 0,
            best_f1: None,
            area: 0.0,
            never_up: true,
            some_down: false,
            previous: None,
            first_p: None,
            first_r: None,
            from_zero: ArgminDiff::default(),
            from_p: ArgminDiff::default(),
            from_r: ArgminDiff::default(),
            from_both: ArgminDiff::default(),
            recall_defined: false,
        }
    }

    /// Adds the next point of the curve.
    #[inline(always)]
    pub fn push(&mut self, recall: f32, precision: f32, threshold: f32) {
        let (p, r) = (precision, recall);
        self.recall_defined |= !r.is_nan();
        self.ap.add(r, p);
        self.ap11.add(r, p);
        let (lo, hi) = (1e-16f64 as f32, (2.0 + 1e-16f64) as f32);
        let f1 = 2.0 * p * r / (p + r).clamp(lo, hi);
        if !f1.is_nan() && self.best_f1.is_none_or(|(b, _)| f1 > b) {
            self.best_f1 = Some((f1, threshold));
        }
        if let Some((r0, p0)) = self.previous {
            self.area += (r as f64 - r0 as f64) * (p0 as f64 + p as f64) / 2.0;
            self.never_up &= r <= r0;
            self.some_down |= r < r0;
        }
        self.previous = Some((r, p));
        if self.first_p.is_some() && self.first_r.is_some() {
            // Both seen: only the argmin from the later of the two can be
            // the EER now, whichever the rule.
            self.from_both.push(p, r);
        } else {
            self.push_before_both(p, r);
        }
        self.points += 1;
    }

    /// The EER bookkeeping until both a non-zero P and a non-zero R were seen.
    #[cold]
    fn push_before_both(&mut self, p: f32, r: f32) {
        let i = self.points;
        if self.first_p.is_none() && p != 0.0 {
            self.first_p = Some(i);
        }
        if self.first_r.is_none() && r != 0.0 {
            self.first_r = Some(i);
        }
        self.from_zero.push(p, r);
        if self.first_p.is_some() {
            self.from_p.push(p, r);
        }
        if self.first_r.is_some() {
            self.from_r.push(p, r);
        }
        if self.first_p.is_some() && self.first_r.is_some() {
            self.from_both.push(p, r);
        }
    }

    /// The metrics of every point pushed; `Err` only for a DROW curve whose
    /// first non-zero precision and recall differ ([`MisalignedEer`], whose
    /// EER is NaN and must be computed from the stored curve).
    pub fn finish(self) -> Result<Metrics, MisalignedEer> {
        let eer_of = ArgminDiff::eer;
        let (eer, misaligned) = match (self.eer_rule, self.first_p, self.first_r) {
            // FROG: from max(first P != 0, first R != 0), a missing one counting as 0.
            (EerRule::Frog, Some(_), Some(_)) => (eer_of(self.from_both), false),
            (EerRule::Frog, Some(_), None) => (eer_of(self.from_p), false),
            (EerRule::Frog, None, Some(_)) => (eer_of(self.from_r), false),
            (EerRule::Frog, None, None) => (eer_of(self.from_zero), false),
            (EerRule::Drow, Some(a), Some(b)) if a == b => (eer_of(self.from_both), false),
            (EerRule::Drow, Some(_), Some(_)) => (f64::NAN, true),
            (EerRule::Drow, _, _) => (f64::NAN, false),
        };
        let (peak_f1, peak_f1_threshold) = self
            .best_f1
            .map_or((f64::NAN, f64::NAN), |(f, t)| (f as f64, t as f64));
        // Recall NaN everywhere (no ground truth at all): AP is undefined,
        // like Peak-F1 and EER, not 0.
        let undefined = self.points > 0 && !self.recall_defined;
        let metrics = Metrics {
            ap: if undefined { f64::NAN } else { self.ap.mean() },
            ap11: if undefined {
                f64::NAN
            } else {
                self.ap11.mean()
            },
            // scikit-learn flips the sign when recall decreases monotonically.
            auc: if self.never_up && self.some_down {
                -self.area
            } else {
                self.area
            },
            peak_f1,
            peak_f1_threshold,
            eer,
            points: self.points,
        };
        if misaligned {
            Err(MisalignedEer(metrics))
        } else {
            Ok(metrics)
        }
    }
}

/// The best precision per recall level, fed one point at a time: a point of
/// recall `r` reaches the levels `t <= r`, and the level index follows `r`
/// up and down (amortised O(1) per point when recall is monotone, as on every
/// curve this crate builds, and correct for any order).
#[derive(Debug, Clone)]
struct LevelMaxima {
    levels: Vec<f64>,
    /// `best[j]`: the highest precision of a point whose highest reached level is `j`.
    best: Vec<f32>,
    /// Number of levels `<= ` the last finite, non-negative recall seen.
    reached: usize,
    /// `levels[reached]` (or +inf) and `levels[reached - 1]` (or -inf): a
    /// recall in `[down, up)` stays at the same level, the common case.
    up: f64,
    down: f64,
}

impl LevelMaxima {
    fn new(levels: usize) -> Self {
        let levels = recall_levels(levels);
        Self {
            best: vec![f32::NEG_INFINITY; levels.len()],
            up: levels.first().copied().unwrap_or(f64::INFINITY),
            down: f64::NEG_INFINITY,
            levels,
            reached: 0,
        }
    }

    #[inline(always)]
    fn add(&mut self, recall: f32, precision: f32) {
        let r = recall as f64;
        if !(r >= 0.0) {
            return; // NaN or negative recall reaches no level.
        }
        if !(r < self.up && r >= self.down) {
            self.move_to(r);
        }
        if self.reached > 0 {
            let best = &mut self.best[self.reached - 1];
            if precision > *best {
                *best = precision;
            }
        }
    }

    #[cold]
    fn move_to(&mut self, r: f64) {
        let t = &self.levels;
        while self.reached < t.len() && t[self.reached] <= r {
            self.reached += 1;
        }
        while self.reached > 0 && t[self.reached - 1] > r {
            self.reached -= 1;
        }
        self.up = t.get(self.reached).copied().unwrap_or(f64::INFINITY);
        self.down = if self.reached > 0 {
            t[self.reached - 1]
        } else {
            f64::NEG_INFINITY
        };
    }

    /// The interpolated AP: a suffix maximum spreads each best precision to
    /// the lower levels, averaged over all levels (0 where none reaches).
    fn mean(&self) -> f64 {
        if self.levels.is_empty() {
            return f64::NAN;
        }
        let mut running = f32::NEG_INFINITY;
        let mut sum = 0.0;
        for &b in self.best.iter().rev() {
            running = running.max(b);
            if running > f32::NEG_INFINITY {
                sum += running as f64;
            }
        }
        sum / self.levels.len() as f64
    }
}

/// Recall levels `t_i = i * (1 / (n - 1))`, last exactly 1, as `numpy.linspace(0, 1, n)`.
pub fn recall_levels(n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![0.0],
        _ => {
            let step = 1.0 / (n - 1) as f64;
            let mut t: Vec<f64> = (0..n).map(|i| i as f64 * step).collect();
            t[n - 1] = 1.0;
            t
        }
    }
}

/// Interpolated average precision: the mean over `levels` recall levels `t`
/// of the maximum precision among points with recall `>= t` (0 when none).
///
/// Linear in the number of points (one backward pass when recall never
/// decreases, as on every curve this crate builds).
pub fn interpolated_ap(curve: &PrCurve, levels: usize) -> f64 {
    if !curve.is_empty() && curve.recall.iter().all(|r| r.is_nan()) {
        return f64::NAN; // no ground truth: undefined, not 0
    }
    interpolated_ap_with(curve, levels, recall_is_monotone(curve))
}

/// Whether recall never decreases and starts non-negative (the fast AP path).
fn recall_is_monotone(curve: &PrCurve) -> bool {
    curve.recall.windows(2).all(|w| w[0] <= w[1]) && curve.recall.first().is_none_or(|&r| r >= 0.0)
}

fn interpolated_ap_with(curve: &PrCurve, levels: usize, monotone: bool) -> f64 {
    let t = recall_levels(levels);
    if t.is_empty() {
        return f64::NAN;
    }
    if monotone {
        interpolated_ap_monotone(curve, &t)
    } else {
        interpolated_ap_general(curve, &t)
    }
}

/// For recall that never decreases (every curve this crate builds): walk the
/// points backwards with a running maximum of precision; a level is final as
/// soon as recall drops below it.
fn interpolated_ap_monotone(curve: &PrCurve, t: &[f64]) -> f64 {
    let mut sum = 0.0;
    let mut level = t.len(); // levels >= `level` are final
    let mut running = f32::NEG_INFINITY;
    for (&r, &p) in curve.recall.iter().zip(&curve.precision).rev() {
        let r = r as f64;
        while level > 0 && t[level - 1] > r {
            level -= 1;
            if running > f32::NEG_INFINITY {
                sum += running as f64;
            }
        }
        if level == 0 {
            break;
        }
        running = running.max(p);
    }
    if running > f32::NEG_INFINITY {
        sum += running as f64 * level as f64;
    }
    sum / t.len() as f64
}

/// Any curve: each point raises the best precision of the highest level it
/// reaches, then a suffix maximum spreads it downwards.
fn interpolated_ap_general(curve: &PrCurve, t: &[f64]) -> f64 {
    let mut best = vec![f32::NEG_INFINITY; t.len()];
    for (&r, &p) in curve.recall.iter().zip(&curve.precision) {
        let r = r as f64;
        if !(r >= 0.0) {
            continue; // NaN or negative recall reaches no level.
        }
        let reached = t.partition_point(|&level| level <= r);
        if reached > 0 && p > best[reached - 1] {
            best[reached - 1] = p;
        }
    }
    let mut running = f32::NEG_INFINITY;
    let mut sum = 0.0;
    for b in best.iter().rev() {
        running = running.max(*b);
        if running > f32::NEG_INFINITY {
            sum += running as f64;
        }
    }
    sum / t.len() as f64
}

/// Trapezoidal area under precision over recall (scikit-learn `auc`: the
/// sign is flipped when recall decreases monotonically).
pub fn trapezoid_auc(curve: &PrCurve) -> f64 {
    let (r, p) = (&curve.recall, &curve.precision);
    // A fold from +0.0: the empty float `sum()` is -0.0.
    let area: f64 = r
        .windows(2)
        .zip(p.windows(2))
        .map(|(rw, pw)| (rw[1] as f64 - rw[0] as f64) * (pw[0] as f64 + pw[1] as f64) / 2.0)
        .fold(0.0, |acc, x| acc + x);
    let decreasing = r.windows(2).all(|w| w[1] <= w[0]) && r.windows(2).any(|w| w[1] < w[0]);
    if decreasing {
        -area
    } else {
        area
    }
}

/// Peak F1 `max 2PR / clip(P + R, 1e-16, 2 + 1e-16)` and the threshold at the
/// first maximum; `(NaN, NaN)` for a curve without a defined F1.
pub fn peak_f1(curve: &PrCurve) -> (f64, f64) {
    let lo = 1e-16f64 as f32;
    let hi = (2.0 + 1e-16f64) as f32;
    let mut best: Option<(f32, usize)> = None;
    for (i, (&p, &r)) in curve.precision.iter().zip(&curve.recall).enumerate() {
        let f1 = 2.0 * p * r / (p + r).clamp(lo, hi);
        if f1.is_nan() {
            continue;
        }
        if best.is_none_or(|(b, _)| f1 > b) {
            best = Some((f1, i));
        }
    }
    match best {
        Some((f1, i)) => (f1 as f64, curve.threshold[i] as f64),
        None => (f64::NAN, f64::NAN),
    }
}

fn first_nonzero(v: &[f32]) -> Option<usize> {
    v.iter().position(|&x| x != 0.0)
}

fn argmin_abs_diff(pairs: impl Iterator<Item = (f32, f32)>) -> Option<usize> {
    let mut best: Option<(f32, usize)> = None;
    for (i, (a, b)) in pairs.enumerate() {
        let diff = (a - b).abs();
        if !diff.is_nan() && best.is_none_or(|(d, _)| diff < d) {
            best = Some((diff, i));
        }
    }
    best.map(|(_, i)| i)
}

/// FROG equal-error rate: from `q = max(first P != 0, first R != 0)` (0 where
/// all are zero, as NumPy's `argmax` of an all-false mask), the first point
/// minimising `|P - R|`, averaged.
pub fn eer_frog(curve: &PrCurve) -> f64 {
    let (p, r) = (&curve.precision, &curve.recall);
    let q = first_nonzero(p)
        .unwrap_or(0)
        .max(first_nonzero(r).unwrap_or(0));
    match argmin_abs_diff(
        p[q.min(p.len())..]
            .iter()
            .copied()
            .zip(r[q.min(r.len())..].iter().copied()),
    ) {
        Some(k) => (p[q + k] as f64 + r[q + k] as f64) / 2.0,
        None => f64::NAN,
    }
}

/// DROW equal-error rate: precision from its first non-zero point and recall
/// from its first non-zero point are compared index by index.
pub fn eer_drow(curve: &PrCurve) -> f64 {
    let (p, r) = (&curve.precision, &curve.recall);
    let (Some(p1), Some(r1)) = (first_nonzero(p), first_nonzero(r)) else {
        return f64::NAN;
    };
    match argmin_abs_diff(p[p1..].iter().copied().zip(r[r1..].iter().copied())) {
        Some(k) => (p[p1 + k] as f64 + r[r1 + k] as f64) / 2.0,
        None => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(r: &[f32], p: &[f32]) -> PrCurve {
        PrCurve {
            recall: r.to_vec(),
            precision: p.to_vec(),
            threshold: (0..r.len()).map(|i| 1.0 - i as f32 * 0.1).collect(),
        }
    }

    #[test]
    fn ap_of_perfect_curve_is_one() {
        let c = curve(&[0.5, 1.0], &[1.0, 1.0]);
        assert_eq!(interpolated_ap(&c, 101), 1.0);
        assert_eq!(interpolated_ap(&c, 11), 1.0);
    }

    #[test]
    fn ap_matches_literal_definition() {
        let monotone = curve(
            &[0.1, 0.25, 0.25, 0.6, 0.7, 0.7],
            &[1.0, 0.8, 0.9, 0.5, 0.55, 0.2],
        );
        let unordered = curve(
            &[0.7, 0.1, 0.6, 0.25, f32::NAN, 0.3],
            &[0.55, 1.0, 0.5, 0.8, 0.9, 0.2],
        );
        for (c, n) in [
            (&monotone, 11),
            (&monotone, 101),
            (&unordered, 11),
            (&unordered, 101),
            (&monotone, 2),
        ] {
            let literal: f64 = recall_levels(n)
                .iter()
                .map(|&t| {
                    c.recall
                        .iter()
                        .zip(&c.precision)
                        .filter(|(&r, _)| r as f64 >= t)
                        .map(|(_, &p)| p)
                        .fold(0.0f32, f32::max) as f64
                })
                .sum::<f64>()
                / n as f64;
            assert!(
                (interpolated_ap(c, n) - literal).abs() < 1e-12,
                "{n} levels: {c:?}"
            );
        }
    }

    #[test]
    fn levels_match_linspace() {
        let t = recall_levels(101);
        assert_eq!(t[0], 0.0);
        assert_eq!(t[29], 29.0 * 0.01);
        assert_eq!(t[100], 1.0);
    }

    #[test]
    fn peak_f1_and_eer() {
        let c = curve(&[0.0, 0.5, 1.0], &[1.0, 0.5, 0.25]);
        let (f1, thr) = peak_f1(&c);
        assert!((f1 - 0.5).abs() < 1e-7);
        assert_eq!(thr, c.threshold[1] as f64);
        assert_eq!(eer_frog(&c), 0.5);
        // DROW pairs P from index 0 with R from index 1: (1, 0.5), (0.5, 1).
        assert_eq!(eer_drow(&c), 0.75);
        assert!((trapezoid_auc(&c) - (0.5 * 0.75 + 0.5 * 0.375)).abs() < 1e-12);
    }

    #[test]
    fn empty_curve_metrics() {
        let m = Metrics::of(&PrCurve::default(), 101, EerRule::Frog);
        assert_eq!(m.ap, 0.0);
        assert_eq!(m.auc, 0.0);
        assert!(m.peak_f1.is_nan() && m.eer.is_nan());
    }
}
