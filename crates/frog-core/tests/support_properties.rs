//! `frog_core::support` over random sensors, scans and detections: the
//! windowed count equals testing every beam.

use frog_core::support::{retain_supported, support, Beams};
use frog_core::{Detection, ScanGeometry};
use proptest::prelude::*;
use std::f64::consts::{PI, TAU};

fn geometries() -> impl Strategy<Value = ScanGeometry> {
    prop_oneof![
        Just(ScanGeometry::frog()),
        Just(ScanGeometry::drow()),
        (
            1usize..1500,
            0.05f64..1.0,
            -2.0 * PI..2.0 * PI,
            any::<bool>()
        )
            .prop_filter_map("valid", |(w, share, angle_min, full)| {
                let fov = if full { TAU } else { share * TAU };
                ScanGeometry::new(w, angle_min, fov / w as f64, 0.1, 12.0, 0.4).ok()
            }),
        // Full turns whose seam is not one increment: half a beam short to
        // a beam over (drivers that publish 2π / (count - 1)).
        (8usize..1500, -0.5f64..1.0, -PI..PI).prop_filter_map("valid", |(w, over, angle_min)| {
            ScanGeometry::new(w, angle_min, TAU / (w as f64 - over), 0.1, 12.0, 0.4).ok()
        }),
    ]
}

fn brute(g: &ScanGeometry, ranges: &[f32], x: f64, y: f64, radius: f64) -> usize {
    (0..g.num_beams())
        .filter(|&i| {
            let r = ranges[i] as f64;
            let a = g.beam_angle(i);
            r.is_finite() && r >= g.near() && (r * a.cos() - x).hypot(r * a.sin() - y) <= radius
        })
        .count()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn windowed_support_equals_every_beam(
        g in geometries(),
        seed in any::<u64>(),
        spots in prop::collection::vec((0.0f64..14.0, -PI..PI), 1..20),
        radius in 0.0f64..1.5,
    ) {
        // A room-like scan: smooth ranges with holes, NaN, +inf and zeros.
        let w = g.num_beams();
        let mut s = seed | 1;
        let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s >> 11) as f64 / (1u64 << 53) as f64 };
        let base = 0.5 + 8.0 * next();
        let ranges: Vec<f32> = (0..w).map(|i| {
            let u = next();
            if u < 0.05 { f32::NAN } else if u < 0.1 { f32::INFINITY } else if u < 0.12 { 0.0 }
            else { (base + (i as f64 * 0.05).sin() + 0.3 * next()) as f32 }
        }).collect();
        let mut dets = Vec::new();
        for &(d, a) in &spots {
            let (x, y) = (d * a.cos(), d * a.sin());
            prop_assert_eq!(support(&g, &ranges, x, y, radius), brute(&g, &ranges, x, y, radius), "at ({}, {})", x, y);
            // And on a return itself (where support matters most).
            let i = ((a.abs() * 1e3) as usize) % w;
            let r = ranges[i] as f64;
            if r.is_finite() {
                let (px, py) = (r * g.beam_angle(i).cos(), r * g.beam_angle(i).sin());
                prop_assert_eq!(support(&g, &ranges, px, py, radius), brute(&g, &ranges, px, py, radius), "on beam {} at ({}, {})", i, px, py);
            }
            dets.push(Detection { score: 0.5, x: x as f32, y: y as f32 });
        }
        // The same beams listed clockwise (from the last one, negative
        // increment), and with another `near`: counted the same way.
        let reversed: Vec<f32> = ranges.iter().rev().copied().collect();
        let clockwise = Beams {
            angle_min: g.beam_angle(w - 1),
            increment: -g.angle_increment(),
            ranges: &reversed,
            near: g.near(),
        };
        let far_near = Beams { near: 2.0, ..Beams::of(&g, &ranges) };
        for d in &dets {
            let (x, y) = (d.x as f64, d.y as f64);
            prop_assert_eq!(clockwise.support(x, y, radius), brute(&g, &ranges, x, y, radius));
            let want = (0..w).filter(|&i| {
                let r = ranges[i] as f64;
                let a = g.beam_angle(i);
                r.is_finite() && r >= 2.0 && (r * a.cos() - x).hypot(r * a.sin() - y) <= radius
            }).count();
            prop_assert_eq!(far_near.support(x, y, radius), want);
        }
        let mut kept = dets.clone();
        retain_supported(&g, &ranges, &mut kept, radius, 3);
        let want: Vec<_> = dets.into_iter().filter(|d| brute(&g, &ranges, d.x as f64, d.y as f64, radius) >= 3).collect();
        prop_assert_eq!(kept, want);
    }
}
