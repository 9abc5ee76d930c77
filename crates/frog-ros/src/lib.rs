//! `frog-ros`: FROG people detection where robots run it.
//!
//! It owns the ROS 2 side of `frog`: the people-detector node on
//! `ros2-client` ([`node`], with ROS argument and environment parsing in
//! [`params`]), the ROS messages and their CDR and schemas ([`msg`]), the
//! three published outputs ([`outputs`]), rosbag2 MCAP reading and
//! writing ([`bag`]) and the bag tools ([`tools`]: `replay`, `bag2h5`,
//! `h52bag`), the end-to-end DDS latency test ([`latency`]); and offline
//! detection over datasets ([`detect`]) and model benchmarks ([`bench`]),
//! all through the same [`frog_infer::Detector`], so the numbers
//! `frog-eval` reports are the node's. It also knows where the shipped
//! models live ([`shipped_model`]).
//!
//! Architecture invariant: no detection logic here (normalising,
//! resampling, decoding, NMS and peaks live in frog-core, inference in
//! frog-infer); this crate only moves data between DDS, files, the
//! detector and the user. It never sends DDS traffic unless asked to run
//! a node or the latency test.

pub mod bag;
pub mod bench;
pub mod detect;
pub mod latency;
pub mod msg;
pub mod node;
pub mod outputs;
pub mod params;
pub mod tools;

use std::path::PathBuf;

/// The shipped model `name` (e.g. `lfe-ppn.onnx`): `$FROG_MODELS/name`
/// when set, else the repository's `models/` folder (found beside the
/// executable's ancestors, then where this crate was built from).
pub fn shipped_model(name: &str) -> PathBuf {
    if let Some(dir) = std::env::var_os("FROG_MODELS") {
        return PathBuf::from(dir).join(name);
    }
    if let Ok(exe) = std::env::current_exe() {
        for dir in exe.ancestors().skip(1).take(5) {
            let candidate = dir.join("models").join(name);
            if candidate.is_file() {
                return candidate;
            }
        }
    }
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models")).join(name)
}
