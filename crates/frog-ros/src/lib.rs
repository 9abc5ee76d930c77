//! `frog-ros`: FROG people detection where robots run it.
//!
//! Today it owns offline detection over datasets ([`detect`]): a FROG (or
//! simulated) HDF5 file in, the benchmark's detections `.npz` out, through
//! the same [`frog_infer::Detector`] the ROS 2 node uses, so the numbers
//! `frog-eval` reports are the node's; latency and throughput of a model
//! against baselines in the same run ([`bench`]). It also knows where the
//! shipped models live ([`shipped_model`]).
//!
//! Architecture invariant: no detection logic here (normalising, decoding,
//! NMS and peaks live in frog-core, inference in frog-infer); this crate
//! only moves data between files, the detector and the user.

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
