//! Evaluator throughput: the fast protocols against the literal oracle on the
//! same generated scans, and the metrics of a full-size curve.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use frog_benches::frog_like;
use frog_eval::curve::{EerRule, Metrics};
use frog_eval::evaluate::evaluate_with_metrics;
use frog_eval::{evaluate, evaluate_oracle, EvalRequest};
use std::hint::black_box;

fn protocols(c: &mut Criterion) {
    let (gt, dets) = frog_like(2_000);
    let requests = [
        (
            "frog_5_distances",
            EvalRequest {
                frog: vec![0.3, 0.35, 0.4, 0.45, 0.5],
                drow: vec![],
            },
        ),
        (
            "drow_2_distances",
            EvalRequest {
                frog: vec![],
                drow: vec![0.3, 0.5],
            },
        ),
    ];
    let mut group = c.benchmark_group("evaluate_2000_scans");
    group.throughput(Throughput::Elements(dets.num_items() as u64));
    group.sample_size(10);
    for (name, request) in &requests {
        group.bench_with_input(BenchmarkId::new("fast", name), request, |b, r| {
            b.iter(|| evaluate(black_box(&gt), black_box(&dets), r).unwrap())
        });
        group.bench_with_input(BenchmarkId::new("oracle", name), request, |b, r| {
            b.iter(|| evaluate_oracle(black_box(&gt), black_box(&dets), r).unwrap())
        });
    }
    group.finish();
}

fn metrics(c: &mut Criterion) {
    let (gt, dets) = frog_like(20_000);
    let curve = evaluate(
        &gt,
        &dets,
        &EvalRequest {
            frog: vec![0.5],
            drow: vec![],
        },
    )
    .unwrap()
    .remove(0)
    .curve;
    let mut group = c.benchmark_group("metrics");
    group.throughput(Throughput::Elements(curve.len() as u64));
    group.sample_size(20);
    // The fused single pass against each metric computed by its own pass.
    group.bench_function("frog_curve_all_metrics", |b| {
        b.iter(|| Metrics::of(black_box(&curve), 101, EerRule::Frog))
    });
    group.bench_function("frog_curve_metrics_one_by_one", |b| {
        b.iter(|| Metrics::of_separately(black_box(&curve), 101, EerRule::Frog))
    });
    group.finish();
}

/// What the CLI does per model: both protocols at once with their metrics,
/// curves not stored, against curves first and metrics after.
fn whole_evaluation(c: &mut Criterion) {
    let (gt, dets) = frog_like(2_000);
    let request = EvalRequest {
        frog: vec![0.3, 0.35, 0.4, 0.45, 0.5],
        drow: vec![0.3, 0.5],
    };
    let mut group = c.benchmark_group("evaluate_2000_scans_with_metrics");
    group.throughput(Throughput::Elements(dets.num_items() as u64));
    group.sample_size(10);
    group.bench_function("both_protocols_walked_metrics", |b| {
        b.iter(|| {
            evaluate_with_metrics(black_box(&gt), black_box(&dets), &request, 101, false).unwrap()
        })
    });
    group.bench_function("both_protocols_curves_then_metrics", |b| {
        b.iter(|| {
            evaluate(black_box(&gt), black_box(&dets), &request)
                .unwrap()
                .iter()
                .map(|c| Metrics::of_separately(&c.curve, 101, EerRule::Frog).ap)
                .sum::<f64>()
        })
    });
    group.finish();
}

criterion_group!(benches, protocols, metrics, whole_evaluation);
criterion_main!(benches);
