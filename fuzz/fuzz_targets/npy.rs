//! Any bytes given to the `.npy` parser yield an array or an error, never a
//! panic, and a parsed array's element count matches its shape.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(array) = frog_eval::io::npy::parse(data) {
        assert_eq!(array.len(), array.shape.iter().product::<usize>());
    }
});
