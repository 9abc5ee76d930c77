//! Any scanner geometry (any float bits): validation accepts only finite,
//! at-most-one-turn geometries; on those, the anchor grid's sparse encoding
//! equals the literal one for people anywhere (the ±π seam included),
//! decoding returns finite detections, and angles wrap into [-π, π).
#![no_main]
use frog_core::geometry::{normalize_range, wrap_angle};
use frog_core::ppn::AnchorGrid;
use frog_core::{Point, ScanGeometry};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let f: Vec<f64> = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    if f.len() < 6 {
        return;
    }
    let w = wrap_angle(f[0]);
    assert!(w.is_nan() || (-std::f64::consts::PI..std::f64::consts::PI).contains(&w));
    let _ = normalize_range(f[1] as f32, f[2], f[3]);
    let beams = (f[0].to_bits() % 2000) as usize;
    let Ok(g) = ScanGeometry::new(beams, f[1], f[2], f[3], f[4], f[5]) else { return };
    assert!(g.fov() <= std::f64::consts::TAU * (1.0 + 1e-6) + g.angle_increment());
    let Ok(grid) = AnchorGrid::new(g) else { return };
    if grid.grid_len() > 1 << 16 {
        return; // the literal encoding is quadratic: keep iterations fast
    }
    let people: Vec<Point> = f[6..].chunks_exact(2).take(4).map(|p| Point { x: p[0] as f32, y: p[1] as f32 }).collect();
    if let Ok(targets) = grid.encode(&people, 0.25) {
        assert_eq!(targets, grid.encode_literal(&people, 0.25));
        if let Ok(dets) = grid.decode(&targets, 0.5) {
            assert!(dets.iter().all(|d| d.x.is_finite() && d.y.is_finite()));
        }
    }
});
