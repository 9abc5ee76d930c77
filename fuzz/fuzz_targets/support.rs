//! Support of a detection (`frog_core::support::Beams`) over any beams
//! (any f64 angle bits, increment of either sign, any ranges and point):
//! no panic, and the windowed count equals testing every beam.
#![no_main]
use frog_core::support::Beams;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 40 {
        return;
    }
    let f = |i: usize| f64::from_le_bytes(data[i..i + 8].try_into().unwrap());
    let (angle_min, increment, x, y, radius) = (f(0), f(8), f(16), f(24), f(32));
    let ranges: Vec<f32> = data[40..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let near = 0.1;
    let beams = Beams {
        angle_min,
        increment,
        ranges: &ranges,
        near,
    };
    let got = beams.support(x, y, radius);
    // Only meaningful inputs have an obvious answer to compare with.
    if !(angle_min.is_finite() && increment.is_finite() && increment != 0.0) {
        return;
    }
    if !(x.is_finite() && y.is_finite() && radius >= 0.0) {
        assert_eq!(got, 0);
        return;
    }
    let brute = (0..ranges.len())
        .filter(|&i| {
            let r = ranges[i] as f64;
            let a = angle_min + i as f64 * increment;
            r.is_finite() && r >= near && (r * a.cos() - x).hypot(r * a.sin() - y) <= radius
        })
        .count();
    // Points exactly on the disc's edge may round either way in the two
    // angle computations: allow that only when some point is that close.
    if got != brute {
        let edge = (0..ranges.len()).any(|i| {
            let r = ranges[i] as f64;
            let a = angle_min + i as f64 * increment;
            r.is_finite() && ((r * a.cos() - x).hypot(r * a.sin() - y) - radius).abs() < 1e-9 * (1.0 + radius)
        });
        assert!(edge, "windowed {got}, every beam {brute}");
    }
});
