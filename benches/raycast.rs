//! Rendering one FROG scan (720 beams) of a room with furniture legs and
//! people: the angular z-buffer against every shape on every beam.

use criterion::{criterion_group, criterion_main, Criterion};
use frog_core::raycast::{cast_scan, cast_scan_brute, Shape, Vec2};
use frog_core::ScanGeometry;
use std::hint::black_box;

/// An 8 x 6 m room around the sensor (4 walls in 12 segments), 6 tables of
/// 4 legs, 8 people of 2 legs: 60 shapes.
fn room() -> Vec<Shape> {
    let mut shapes = Vec::new();
    let corners = [(-1.0, -3.0), (7.0, -3.0), (7.0, 3.0), (-1.0, 3.0)];
    for w in 0..4 {
        let (a, b) = (corners[w], corners[(w + 1) % 4]);
        for k in 0..3 {
            let (t0, t1) = (k as f64 / 3.0, (k as f64 + 0.9) / 3.0); // doorway-like gaps
            let p = |t: f64| Vec2::new(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            shapes.push(Shape::Segment { a: p(t0), b: p(t1) });
        }
    }
    for t in 0..6 {
        let (cx, cy) = (1.0 + t as f64, if t % 2 == 0 { 1.5 } else { -1.5 });
        for (dx, dy) in [(-0.4, -0.3), (0.4, -0.3), (0.4, 0.3), (-0.4, 0.3)] {
            shapes.push(Shape::Circle {
                centre: Vec2::new(cx + dx, cy + dy),
                radius: 0.02,
            });
        }
    }
    for p in 0..8 {
        let (cx, cy) = (1.5 + 0.6 * p as f64, -2.0 + 0.5 * p as f64);
        for dy in [-0.12, 0.12] {
            shapes.push(Shape::Circle {
                centre: Vec2::new(cx, cy + dy),
                radius: 0.06,
            });
        }
    }
    shapes
}

fn render(c: &mut Criterion) {
    let g = ScanGeometry::frog();
    let shapes = room();
    assert_eq!(cast_scan(&g, &shapes), cast_scan_brute(&g, &shapes));
    let mut group = c.benchmark_group("raycast_frog_scan_60_shapes");
    group.bench_function("zbuffer", |b| {
        b.iter(|| cast_scan(black_box(&g), black_box(&shapes)))
    });
    group.bench_function("brute_force", |b| {
        b.iter(|| cast_scan_brute(black_box(&g), black_box(&shapes)))
    });
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
