//! Properties of fitting scans to a model's beams (`frog_core::resample`)
//! over random scanners: every model beam reads the scan beam nearest its
//! direction (or +inf where no beam points), windows cover every direction
//! of the scan, and the model's own geometry passes through unchanged.

use frog_core::geometry::wrap_angle;
use frog_core::resample::{ResamplePlan, ScanLayout};
use frog_core::ScanGeometry;
use proptest::prelude::*;
use std::f64::consts::{PI, TAU};

fn models() -> impl Strategy<Value = ScanGeometry> {
    prop_oneof![
        Just(ScanGeometry::frog()),
        Just(ScanGeometry::drow()),
        (12usize..2000, 0.3f64..TAU)
            .prop_map(|(w, fov)| ScanGeometry::centred(w, fov, 0.1, 12.0, 0.4).unwrap()),
    ]
}

/// A scanner: beam count, first angle, signed increment (within one turn).
fn layouts() -> impl Strategy<Value = ScanLayout> {
    let partial_or_exact = (
        1usize..5000,
        -PI..PI,
        0.05f64..1.0,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_filter_map(
            "within one turn",
            |(count, angle_min, share, clockwise, full)| {
                let fov = if full { TAU } else { share * TAU };
                let inc = fov / count as f64 * if clockwise { -1.0 } else { 1.0 };
                ScanLayout::new(count, angle_min, inc).ok()
            },
        );
    // Full turns whose seam is not one increment: `count * |inc|` from
    // half an increment short of 2π (a short last sector) to one increment
    // over (overlapping beams, as drivers that publish 2π / (count - 1)).
    let near_full = (1usize..5000, -PI..PI, -0.5f64..1.0, any::<bool>()).prop_filter_map(
        "a full turn",
        |(count, angle_min, over, clockwise)| {
            let inc = TAU / (count as f64 - over) * if clockwise { -1.0 } else { 1.0 };
            ScanLayout::new(count, angle_min, inc)
                .ok()
                .filter(ScanLayout::is_full_turn)
        },
    );
    prop_oneof![partial_or_exact, near_full]
}

/// The obviously right nearest beam: every beam's direction wrapped into
/// one turn and sorted; a direction's nearest beam is one of the two it
/// falls between (cyclically).
struct NearestByAngle {
    angle_min: f64,
    increment: f64,
    sorted: Vec<f64>,
}

impl NearestByAngle {
    fn new(layout: &ScanLayout) -> Self {
        let mut sorted: Vec<f64> = (0..layout.count())
            .map(|i| (layout.angle_min() + i as f64 * layout.increment()).rem_euclid(TAU))
            .collect();
        sorted.sort_by(f64::total_cmp);
        Self {
            angle_min: layout.angle_min(),
            increment: layout.increment(),
            sorted,
        }
    }

    /// Angle (radians, along the circle) from `direction` to beam `i`.
    fn distance_to(&self, i: usize, direction: f64) -> f64 {
        wrap_angle(direction - (self.angle_min + i as f64 * self.increment)).abs()
    }

    /// Angle from `direction` to the nearest beam.
    fn distance(&self, direction: f64) -> f64 {
        let d = direction.rem_euclid(TAU);
        let n = self.sorted.len();
        let above = self.sorted.partition_point(|&a| a < d);
        [above % n, (above + n - 1) % n]
            .iter()
            .map(|&k| wrap_angle(d - self.sorted[k]).abs())
            .fold(f64::INFINITY, f64::min)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn each_model_beam_reads_the_nearest_scan_beam(layout in layouts(), model in models()) {
        let plan = ResamplePlan::new(layout, &model);
        let oracle = NearestByAngle::new(&layout);
        let half = 0.5 * layout.increment().abs();
        for k in 0..plan.windows() {
            for j in 0..model.num_beams() {
                let direction = model.beam_angle(j) + plan.rotation(k);
                let nearest = oracle.distance(direction);
                match plan.source_beam(k, j) {
                    Some(i) => {
                        prop_assert!(i < layout.count());
                        let off = oracle.distance_to(i, direction);
                        prop_assert!(off <= nearest + 1e-9,
                            "window {} beam {}: {} rad from scan beam {}, but a beam is {} away", k, j, off, i, nearest);
                        if !layout.is_full_turn() {
                            prop_assert!(off <= half * (1.0 + 1e-9) + 1e-12,
                                "window {} beam {}: {} rad from scan beam {} (partial scan)", k, j, off, i);
                        }
                    }
                    None => {
                        // No beam within half an increment: outside the scan.
                        prop_assert!(!layout.is_full_turn());
                        prop_assert!(nearest >= half * (1.0 - 1e-9) - 1e-12,
                            "window {} beam {}: no beam read, but one is {} rad away", k, j, nearest);
                    }
                }
            }
        }
    }

    #[test]
    fn fill_copies_scan_ranges_or_no_return(layout in layouts(), model in models(), seed in any::<u32>()) {
        let plan = ResamplePlan::new(layout, &model);
        let ranges: Vec<f32> = (0..layout.count()).map(|i| (i as u32 ^ seed) as f32 * 1e-3).collect();
        let mut out = Vec::new();
        plan.fill(&ranges, &mut out).unwrap();
        prop_assert_eq!(out.len(), plan.windows() * model.num_beams());
        for k in 0..plan.windows() {
            for j in 0..model.num_beams() {
                let v = out[k * model.num_beams() + j];
                match plan.source_beam(k, j) {
                    Some(i) => prop_assert_eq!(v.to_bits(), ranges[i].to_bits()),
                    None => prop_assert_eq!(v, f32::INFINITY),
                }
            }
        }
        // Wrong lengths are errors, not panics.
        prop_assert!(plan.fill(&ranges[..ranges.len() - 1], &mut out).is_err());
    }

    #[test]
    fn windows_cover_every_scan_direction(layout in layouts(), model in models()) {
        let plan = ResamplePlan::new(layout, &model);
        let half = model.fov() / 2.0;
        let centre = model.angle_min() + half;
        // Directions across the scan: each within a window's view, and for
        // scans wider than the model, well inside one (a quarter of the
        // model's field of view from its centre, plus half a beam).
        let wide = layout.fov() > model.fov() + 0.5 * layout.increment().abs();
        let span = layout.count() as f64 * layout.increment();
        for step in 0..200 {
            let along = (step as f64 + 0.5) / 200.0;
            let d = layout.angle_min() + along * span;
            let best = (0..plan.windows())
                .map(|k| wrap_angle(d - (centre + plan.rotation(k))).abs())
                .fold(f64::INFINITY, f64::min);
            // Edges of a partial scan sit at a window's edge, as on the
            // model's own sensor; everything else is well inside one.
            let from_edge = (along.min(1.0 - along)) * span.abs();
            let interior = layout.is_full_turn() || from_edge >= half / 2.0;
            let slack = model.angle_increment() + layout.increment().abs();
            let limit = if wide && interior { half / 2.0 + slack } else { half + slack + layout.increment().abs() };
            prop_assert!(best <= limit + 1e-9, "direction {} is {} from every window centre (limit {})", d, best, limit);
        }
    }

    #[test]
    fn the_model_geometry_is_the_identity(model in models()) {
        // As a driver would send it: f32 angles.
        let w = model.num_beams();
        let layout = ScanLayout::from_laser_scan(
            model.angle_min() as f32,
            model.beam_angle(w - 1) as f32,
            model.angle_increment() as f32,
            w,
        ).unwrap();
        let plan = ResamplePlan::new(layout, &model);
        prop_assert!(plan.is_identity());
        prop_assert_eq!(plan.windows(), 1);
    }

    #[test]
    fn laser_scan_messages_never_panic(
        angle_min in any::<f32>(), angle_max in any::<f32>(), inc in any::<f32>(), len in 0usize..3000,
    ) {
        if let Ok(layout) = ScanLayout::from_laser_scan(angle_min, angle_max, inc, len) {
            prop_assert_eq!(layout.count(), len);
            let plan = ResamplePlan::new(layout, &ScanGeometry::frog());
            let mut out = Vec::new();
            plan.fill(&vec![1.0; len], &mut out).unwrap();
            prop_assert!(out.iter().all(|&r| r == 1.0 || r == f32::INFINITY));
        }
    }
}
