//! Scene simulation throughput (no file): 500 FROG scans in 10 scenes,
//! with the default randomisation, and without people or furniture (what
//! the scene content costs).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use frog_core::sim::{simulate, SimConfig};
use frog_core::ScanGeometry;
use std::hint::black_box;

fn sim(c: &mut Criterion) {
    let full = SimConfig::new(ScanGeometry::frog());
    let bare = SimConfig {
        people: (0, 0),
        furniture: (0, 0),
        plants: (0, 0),
        pillars: (0, 0),
        benches: (0, 0),
        fences: (0, 0),
        ..full.clone()
    };
    let mut group = c.benchmark_group("simulate_500_frog_scans");
    group.throughput(Throughput::Elements(500));
    group.sample_size(10);
    group.bench_function("default_scenes", |b| {
        b.iter(|| simulate(black_box(&full), 500, 1))
    });
    group.bench_function("walls_only", |b| {
        b.iter(|| simulate(black_box(&bare), 500, 1))
    });
    group.finish();
}

criterion_group!(benches, sim);
criterion_main!(benches);
