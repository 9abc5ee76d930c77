//! Criterion benchmarks of `frog-core` and `frog-eval` live in this package's
//! `[[bench]]` targets; this library only holds their shared fixtures.

use frog_core::{Detection, PerScan, Point};
use frog_eval::synth::{generate, SynthConfig};

/// Ground truth and detections shaped like the FROG test split, `scans` long.
pub fn frog_like(scans: usize) -> (PerScan<Point>, PerScan<Detection>) {
    let set = generate(&SynthConfig {
        scans,
        ..SynthConfig::frog_test_split()
    });
    let gt = set.ground_truth();
    (gt, set.detections)
}

/// Deterministic network outputs for decode benchmarks: the targets of
/// `frog_like` scans with the objectness blurred into probabilities, over a
/// background whose scores are log-uniform in `[1e-6, 10^max_log_background]`
/// (so about `(max + 2) / (max + 6)` of the anchors pass a 0.01 threshold when
/// `max > -2`, none when below).
pub fn network_outputs(scans: usize, max_log_background: f64) -> Vec<f32> {
    use frog_core::{ppn::AnchorGrid, ScanGeometry};
    let grid = AnchorGrid::new(ScanGeometry::frog()).expect("FROG grid");
    let (gt, _) = frog_like(scans);
    let mut out = grid.encode_batch(&gt, 0.25).expect("valid ground truth");
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        // SplitMix64: reproducible without a dependency.
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    for cell in out.chunks_exact_mut(3) {
        let background = 10f64.powf(-6.0 + uniform() * (max_log_background + 6.0));
        cell[0] = (cell[0] as f64 * (0.5 + 0.5 * uniform())).max(background) as f32;
    }
    out
}
