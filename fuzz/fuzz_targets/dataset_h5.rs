//! Any bytes as a FROG dataset file: the HDF5 readers (annotations only and
//! every array) return a dataset or a typed error, never a panic or an
//! unbounded allocation (libFuzzer's -rss_limit_mb catches those), and what
//! they accept is consistent: finite centres, one split label per scan.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // HDF5 reads files, not memory: one scratch file per process.
    let path = std::env::temp_dir().join(format!("frog-fuzz-{}.h5", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(dataset) = frog_eval::io::read_dataset(&path) {
        assert!(dataset.num_scans() > 0);
        for scan in dataset.ground_truth.iter() {
            assert!(scan.iter().all(|p| p.x.is_finite() && p.y.is_finite()));
        }
        if let Some(split) = &dataset.split {
            assert_eq!(split.len(), dataset.num_scans());
        }
    }
    if let Ok(arrays) = frog_eval::io::dataset::read_dataset_arrays(&path) {
        assert_eq!(arrays.scans.len(), arrays.circle_idx.len() * arrays.num_beams);
        assert_eq!(arrays.timestamps.len(), arrays.circle_idx.len());
    }
});
