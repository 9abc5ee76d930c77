//! Fitting any LaserScan (any f32 angle bits, any length) to the FROG
//! model's beams: no panic; a usable scan's plan reads, for every model
//! beam, one of the scan's own ranges (bit for bit) or +inf, from the beam
//! nearest its direction (checked against every beam for short scans).
#![no_main]
use frog_core::resample::{ResamplePlan, ScanLayout};
use frog_core::ScanGeometry;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 12 {
        return;
    }
    let f = |i: usize| f32::from_le_bytes(data[i..i + 4].try_into().unwrap());
    let (angle_min, angle_max, increment) = (f(0), f(4), f(8));
    let ranges: Vec<f32> = data[12..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let Ok(layout) = ScanLayout::from_laser_scan(angle_min, angle_max, increment, ranges.len())
    else {
        return;
    };
    let model = ScanGeometry::frog();
    let plan = ResamplePlan::new(layout, &model);
    let mut out = Vec::new();
    plan.fill(&ranges, &mut out).unwrap();
    assert_eq!(out.len(), plan.windows() * model.num_beams());
    for k in 0..plan.windows() {
        assert!(plan.rotation(k).is_finite());
        for j in 0..model.num_beams() {
            let v = out[k * model.num_beams() + j];
            match plan.source_beam(k, j) {
                Some(i) => assert_eq!(v.to_bits(), ranges[i].to_bits()),
                None => assert_eq!(v, f32::INFINITY),
            }
            if layout.count() <= 2048 {
                let direction = model.beam_angle(j) + plan.rotation(k);
                let off = |i: usize| {
                    let beam = layout.angle_min() + i as f64 * layout.increment();
                    frog_core::geometry::wrap_angle(direction - beam).abs()
                };
                let nearest = (0..layout.count()).map(off).fold(f64::INFINITY, f64::min);
                let half = 0.5 * layout.increment().abs();
                match plan.source_beam(k, j) {
                    Some(i) => assert!(off(i) <= nearest + 1e-9),
                    None => assert!(nearest >= half * (1.0 - 1e-9) - 1e-12),
                }
            }
        }
    }
});
