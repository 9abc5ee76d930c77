//! Detector-core throughput per scan: target encoding (sparse vs the literal
//! oracle), decoding + NMS of network outputs (grid NMS vs the literal NMS),
//! and LFE-Peaks.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use frog_benches::{frog_like, network_outputs};
use frog_core::peaks::{lfe_peaks, PeakParams};
use frog_core::ppn::{nms_literal, AnchorGrid};
use frog_core::{Detection, ScanGeometry};
use std::hint::black_box;

const SCANS: usize = 64;

fn encode(c: &mut Criterion) {
    let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
    let (gt, _) = frog_like(SCANS);
    let mut out = vec![0.0f32; grid.grid_len()];
    let mut group = c.benchmark_group("encode_per_scan");
    group.throughput(Throughput::Elements(SCANS as u64));
    group.bench_function("sparse", |b| {
        b.iter(|| {
            for scan in gt.iter() {
                grid.encode_into(black_box(scan), 0.25, &mut out).unwrap();
            }
        })
    });
    group.bench_function("batch_of_64", |b| {
        b.iter(|| grid.encode_batch(black_box(&gt), 0.25).unwrap())
    });
    group.sample_size(10);
    group.bench_function("literal_oracle", |b| {
        b.iter(|| {
            for scan in gt.iter().take(8) {
                black_box(grid.encode_literal(black_box(scan), 0.25));
            }
        })
    });
    group.finish();
}

fn decode(c: &mut Criterion) {
    let grid = AnchorGrid::new(ScanGeometry::frog()).unwrap();
    let mut group = c.benchmark_group("decode_nms_per_scan");
    group.throughput(Throughput::Elements(SCANS as u64));
    // Trained-network-like: background below 10^-2.5, so only people pass 0.01.
    // Dense: a background up to 0.1 puts ~20% of all anchors above 0.01.
    for (name, max_log) in [("sparse_scores", -2.5), ("dense_scores", -1.0)] {
        let outputs = network_outputs(SCANS, max_log);
        group.bench_function(name, |b| {
            b.iter(|| {
                for o in outputs.chunks_exact(grid.grid_len()) {
                    black_box(grid.decode(black_box(o), 0.01).unwrap());
                }
            })
        });
        group.bench_function(format!("{name}_literal_nms"), |b| {
            b.iter(|| {
                for o in outputs.chunks_exact(grid.grid_len()) {
                    // Decode without suppression, then the literal NMS.
                    let all: Vec<Detection> = grid.decode_with(black_box(o), 0.01, 0.0).unwrap();
                    black_box(nms_literal(&all, 0.8));
                }
            })
        });
    }
    group.finish();
}

fn peaks(c: &mut Criterion) {
    let g = ScanGeometry::frog();
    // Legs of people on a wall at 8 m, and a confidence bump on each.
    let (gt, _) = frog_like(SCANS);
    let scenes: Vec<(Vec<f32>, Vec<f32>)> = gt
        .iter()
        .map(|people| {
            let mut ranges = vec![8.0f32; 720];
            let mut conf = vec![0.001f32; 720];
            for p in people {
                let (d, a) = (
                    (p.x as f64).hypot(p.y as f64),
                    (p.y as f64).atan2(p.x as f64),
                );
                let centre = ((a - g.angle_min()) / g.angle_increment()).round() as i64;
                let half = ((0.3 / d.max(0.3)).atan() / g.angle_increment()) as i64;
                for i in (centre - half).max(0)..=(centre + half).min(719) {
                    ranges[i as usize] = ranges[i as usize].min(d as f32);
                    let z = (i - centre) as f32 / half.max(1) as f32;
                    conf[i as usize] = conf[i as usize].max(0.9 * (-2.0 * z * z).exp());
                }
            }
            (ranges, conf)
        })
        .collect();
    let mut group = c.benchmark_group("lfe_peaks_per_scan");
    group.throughput(Throughput::Elements(SCANS as u64));
    group.bench_function("lfe_peaks", |b| {
        b.iter(|| {
            for (r, c) in &scenes {
                black_box(
                    lfe_peaks(&g, black_box(r), black_box(c), &PeakParams::default()).unwrap(),
                );
            }
        })
    });
    group.finish();
}

criterion_group!(benches, encode, decode, peaks);
criterion_main!(benches);
