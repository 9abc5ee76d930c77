//! Any bytes as a CDR message of each type the node and the bag tools read
//! or write: an error or a value, never a panic or a huge allocation; a
//! value re-encodes and decodes to itself.
#![no_main]
use frog_ros::msg::{self, LaserScan, MarkerArray, PersonDetectionList, PoseArray};
use libfuzzer_sys::fuzz_target;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

fn round_trip<T: Serialize + DeserializeOwned + Debug>(data: &[u8]) {
    if let Ok(value) = msg::decode::<T>(data) {
        let again: T = msg::decode(&msg::encode(&value)).expect("our own encoding decodes");
        // NaN payloads compare unequal: compare the encodings instead.
        assert_eq!(msg::encode(&again), msg::encode(&value));
    }
}

fuzz_target!(|data: &[u8]| {
    round_trip::<LaserScan>(data);
    round_trip::<PersonDetectionList>(data);
    round_trip::<PoseArray>(data);
    round_trip::<MarkerArray>(data);
});
