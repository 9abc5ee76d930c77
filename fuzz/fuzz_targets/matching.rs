//! Random scenes (any float bits, NaN included): the fast matchers never
//! panic, credits are 0/1 and bounded, and on finite input they equal the oracle.
#![no_main]
use frog_core::matching::{self, oracle};
use frog_core::Point;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let floats: Vec<f32> = data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let Some((&d, rest)) = floats.split_first() else { return };
    let split = rest.len() / 4 * 2;
    let to_points = |v: &[f32]| v.chunks_exact(2).map(|p| Point { x: p[0], y: p[1] }).collect::<Vec<_>>();
    let (gt, dets) = (to_points(&rest[..split]), to_points(&rest[split..]));
    let (gt, dets) = (&gt[..gt.len().min(12)], &dets[..dets.len().min(16)]);
    let frog = matching::frog_credits(gt, dets, d);
    let drow = matching::drow_credits(gt, dets, d as f64);
    for credits in [&frog, &drow] {
        assert!(credits.iter().all(|&c| c <= 1));
        assert!(credits.iter().map(|&c| c as usize).sum::<usize>() <= gt.len().min(dets.len()));
    }
    if floats.iter().all(|v| v.is_finite()) {
        assert_eq!(frog, oracle::frog_credits(gt, dets, d));
        assert_eq!(drow, oracle::drow_credits(gt, dets, d as f64));
    }
});
