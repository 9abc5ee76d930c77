//! The angular z-buffer renderer equals testing every shape on every beam,
//! on random scenes seen by random scanners (any first-beam angle, fields
//! of view up to a full turn, shapes on every side and across the ±π seam),
//! and every hit lies on the shape it names.

use frog_core::raycast::{cast_scan, cast_scan_brute, Shape, Vec2};
use frog_core::ScanGeometry;
use proptest::prelude::*;

fn point() -> impl Strategy<Value = Vec2> {
    (-12.0f64..12.0, -12.0f64..12.0).prop_map(|(x, y)| Vec2::new(x, y))
}

fn shape() -> impl Strategy<Value = Shape> {
    prop_oneof![
        (point(), point()).prop_map(|(a, b)| Shape::Segment { a, b }),
        (point(), 0.01f64..1.5).prop_map(|(centre, radius)| Shape::Circle { centre, radius }),
        // Legs: small circles at a few metres.
        ((0.3f64..8.0), (-3.2f64..3.2), 0.04f64..0.09).prop_map(|(d, a, r)| Shape::Circle {
            centre: Vec2::new(d * a.cos(), d * a.sin()),
            radius: r
        }),
    ]
}

fn geometry() -> impl Strategy<Value = ScanGeometry> {
    use std::f64::consts::{PI, TAU};
    (
        prop_oneof![Just(360usize), Just(720), Just(450), 6usize..1500],
        prop_oneof![Just(-PI), Just(0.0), Just(PI / 2.0), -TAU..TAU],
        prop_oneof![Just(TAU), Just(PI), 0.2f64..TAU],
    )
        .prop_filter_map("valid", |(n, angle_min, fov)| {
            ScanGeometry::new(n, angle_min, fov / n as f64, 0.1, 20.0, 0.4).ok()
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn zbuffer_equals_brute_force(g in geometry(), shapes in prop::collection::vec(shape(), 0..25)) {
        let fast = cast_scan(&g, &shapes);
        let brute = cast_scan_brute(&g, &shapes);
        prop_assert_eq!(&fast, &brute);
        for (i, hit) in fast.iter().enumerate() {
            let Some(hit) = hit else { continue };
            let a = g.beam_angle(i);
            let p = Vec2::new(hit.range * a.cos(), hit.range * a.sin());
            // The hit point lies on the shape it names.
            let off = match shapes[hit.shape] {
                Shape::Circle { centre, radius } => ((p.x - centre.x).hypot(p.y - centre.y) - radius).abs(),
                Shape::Segment { a, b } => {
                    let (ex, ey) = (b.x - a.x, b.y - a.y);
                    ((p.x - a.x) * ey - (p.y - a.y) * ex).abs() / ex.hypot(ey)
                }
            };
            prop_assert!(off < 1e-6 * (1.0 + hit.range), "beam {} hit {:?} is {} m off its shape", i, hit, off);
        }
    }
}
