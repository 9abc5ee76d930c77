//! Arbitrary scans and confidences (any float bits): LFE-Peaks never panics,
//! peaks obey their definition, and detections are finite and in range.
#![no_main]
use frog_core::peaks::{find_peaks, lfe_peaks, PeakParams};
use frog_core::ScanGeometry;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let floats: Vec<f32> = data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let signal: Vec<f64> = floats.iter().map(|&v| v as f64).collect();
    let params = PeakParams::default();
    for p in find_peaks(&signal, &params).unwrap() {
        assert!(p.index > 0 && p.index + 1 < signal.len());
        assert!(p.left_base <= p.index && p.index <= p.right_base);
        assert!(p.prominence >= params.prominence && p.width >= params.width);
    }
    let g = ScanGeometry::frog();
    let mut ranges = vec![f32::INFINITY; 720];
    let mut confidence = vec![0.0f32; 720];
    for (i, v) in floats.iter().enumerate() {
        if i % 2 == 0 { ranges[(i / 2) % 720] = *v } else { confidence[(i / 2) % 720] = *v }
    }
    let result = lfe_peaks(&g, &ranges, &confidence, &params);
    // +inf confidence is the one input error: it would become a score.
    if let Some(index) = confidence.iter().position(|&c| c == f32::INFINITY) {
        assert_eq!(result, Err(frog_core::peaks::PeaksError::InfiniteConfidence { index }));
        return;
    }
    for d in result.unwrap() {
        assert!(d.x.is_finite() && d.y.is_finite() && d.score.is_finite());
        assert!((d.x as f64).hypot(d.y as f64) <= g.far() + 1e-3);
    }
});
