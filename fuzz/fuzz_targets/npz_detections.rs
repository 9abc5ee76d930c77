//! Any bytes given to the `.npz` reader and the detections validation yield
//! detections or a typed error, never a panic; accepted detections are finite.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.npz");
    let Ok(arrays) = frog_eval::io::npz::read(path, data, &["people", "idxs", "nums", "circles", "circle_idx", "circle_num"]) else {
        return;
    };
    if let Ok(dets) = frog_eval::io::detections::from_arrays(path, arrays) {
        for scan in dets.iter() {
            assert!(scan.iter().all(|d| d.score.is_finite() && d.x.is_finite() && d.y.is_finite()));
        }
    }
});
