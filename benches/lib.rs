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
    let mut gt = PerScan::default();
    let mut next = 0usize;
    for &n in &set.circle_num {
        gt.push_scan(
            set.circles[next..next + n as usize]
                .iter()
                .map(|c| Point { x: c[0], y: c[1] }),
        );
        next += n as usize;
    }
    (gt, set.detections)
}
