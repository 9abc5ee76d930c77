//! The detector pipeline end to end on rendered scans: an ideal per-beam
//! segmentation through LFE-Peaks, and ideal PPN outputs (the targets)
//! through decoding, both scored with the FROG protocol.

use frog_core::geometry::ScanGeometry;
use frog_core::peaks::{lfe_peaks_batch, PeakParams};
use frog_core::ppn::AnchorGrid;
use frog_core::{Detection, PerScan, Point};
use frog_eval::curve::{EerRule, Metrics};
use frog_eval::synth::{generate, SynthConfig};
use frog_eval::{evaluate, DetectionFilter, EvalRequest};

fn rendered(scans: usize) -> (PerScan<Point>, Vec<f32>) {
    let set = generate(&SynthConfig {
        scans,
        with_ranges: true,
        ..SynthConfig::frog_test_split()
    });
    let gt = set.ground_truth();
    (gt, set.ranges.expect("rendered ranges"))
}

fn frog_ap(gt: &PerScan<Point>, dets: &PerScan<Detection>, d: f64) -> f64 {
    let kept = DetectionFilter::default().apply(dets);
    let request = EvalRequest {
        frog: vec![d],
        drow: vec![],
    };
    let curve = &evaluate(gt, &kept, &request).unwrap()[0].curve;
    Metrics::of(curve, 101, EerRule::Frog).ap
}

#[test]
fn ideal_segmentation_through_lfe_peaks_finds_the_people() {
    let g = ScanGeometry::frog();
    let (gt, ranges) = rendered(300);
    // Ideal segmentation: beams whose point lies within 0.3 m of a person.
    let mut confidence = vec![0.0f32; ranges.len()];
    for (s, people) in gt.iter().enumerate() {
        for (i, p) in g
            .to_points(&ranges[s * 720..(s + 1) * 720])
            .iter()
            .enumerate()
        {
            let near = people
                .iter()
                .any(|q| ((p.x - q.x).powi(2) + (p.y - q.y).powi(2)).sqrt() < 0.3);
            if near {
                confidence[s * 720 + i] = 0.9;
            }
        }
    }
    let dets = lfe_peaks_batch(&g, &ranges, &confidence, &PeakParams::default()).unwrap();
    let found = dets.num_items() as f64 / gt.num_items() as f64;
    assert!(
        (0.85..=1.1).contains(&found),
        "{} detections for {} people",
        dets.num_items(),
        gt.num_items()
    );
    // Centres are the mean of the legs' front surfaces: within 0.3 m of the
    // annotated centre for nearly everyone seen.
    let ap = frog_ap(&gt, &dets, 0.3);
    eprintln!("LFE-Peaks on ideal segmentation: {found:.3} detections per person, AP@0.3 = {ap:.4}, AP@0.5 = {:.4}", frog_ap(&gt, &dets, 0.5));
    assert!(ap > 0.8, "AP at 0.3 m = {ap}");
}

#[test]
fn ideal_network_output_through_decoding_is_perfect() {
    let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
    let (gt, _) = rendered(200);
    let targets = grid.encode_batch(&gt, 0.25).unwrap();
    let dets = grid.decode_batch(&targets, 0.5, 0.8, 0.0).unwrap();
    // People closer than the NMS diameter merge, so allow a few misses.
    assert!(dets.num_items() as f64 >= 0.97 * gt.num_items() as f64);
    let ap = frog_ap(&gt, &dets, 0.3);
    eprintln!(
        "decoded ideal PPN output: {} of {} people, AP@0.3 = {ap:.4}",
        dets.num_items(),
        gt.num_items()
    );
    assert!(ap > 0.95);
}
