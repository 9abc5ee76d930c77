//! Any text given to the KITTI line parser yields finite detections or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(dets) = frog_eval::io::kitti::parse_file(std::path::Path::new("000000.txt"), &text) {
        assert!(dets.iter().all(|d| d.score.is_finite() && d.x.is_finite() && d.y.is_finite()));
    }
});
