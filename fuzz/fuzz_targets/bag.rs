//! Any bytes as a bare `.mcap` bag: the safe reader yields messages then at
//! most one error and stops, never a panic or an abort (mcap 0.26 can
//! abort on damaged compressed chunks without the options `BagReader` sets).
#![no_main]
use frog_ros::bag::BagReader;
use frog_ros::msg::LaserScan;
use libfuzzer_sys::fuzz_target;
use std::io::Write;

fuzz_target!(|data: &[u8]| {
    let mut file = tempfile::Builder::new().suffix(".mcap").tempfile().unwrap();
    file.write_all(data).unwrap();
    file.flush().unwrap();
    let Ok(reader) = BagReader::open(file.path()) else {
        return;
    };
    let mut failed = false;
    for item in reader {
        assert!(!failed, "an item after an error");
        match item {
            Ok(message) => {
                let _ = message.decode::<LaserScan>();
            }
            Err(_) => failed = true,
        }
    }
});
