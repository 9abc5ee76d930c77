//! Any shapes seen by any valid scanner (any float bits): the angular
//! z-buffer renderer never panics and equals testing every shape on every
//! beam.
#![no_main]
use frog_core::raycast::{cast_scan, cast_scan_brute, Shape, Vec2};
use frog_core::ScanGeometry;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let f: Vec<f64> = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    if f.len() < 3 {
        return;
    }
    let beams = (f[0].to_bits() % 1500) as usize + 6;
    let Ok(g) = ScanGeometry::new(beams, f[1], f[2], 0.1, 20.0, 0.4) else { return };
    let shapes: Vec<Shape> = f[3..]
        .chunks_exact(5)
        .take(20)
        .map(|s| {
            if s[0].to_bits() % 2 == 0 {
                Shape::Segment { a: Vec2::new(s[1], s[2]), b: Vec2::new(s[3], s[4]) }
            } else {
                Shape::Circle { centre: Vec2::new(s[1], s[2]), radius: s[3].abs() }
            }
        })
        .collect();
    assert_eq!(format!("{:?}", cast_scan(&g, &shapes)), format!("{:?}", cast_scan_brute(&g, &shapes)));
});
