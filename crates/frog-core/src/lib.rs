//! `frog-core`: the pure computational heart of `frog`.
//!
//! It owns the data layout of many scans in flat arrays ([`scans`]), the
//! per-scan matching of both evaluation protocols with their slow literal
//! oracles ([`matching`]), and the detector geometry shared by training,
//! offline detection and the ROS node: scan geometry and normalisation
//! ([`geometry`]), the PPN anchor grid, targets, decoding and NMS ([`ppn`]),
//! LFE-Peaks post-processing ([`peaks`]), score calibration
//! ([`calibration`]), fitting scans from any scanner
//! to a model's beams ([`resample`]), a classical leg-pair detector
//! as the baseline ([`legs`]), 2D ray casting against
//! segments and circles ([`raycast`]) and the scene simulator built on it
//! ([`sim`]).
//!
//! Architecture invariant: this crate never does I/O (no files, no network,
//! no environment, no logging sinks) and never panics on data it is given:
//! malformed layouts come back as typed errors. Everything here is a pure
//! function of its arguments, so every binding (CLI, Python, ROS) computes the
//! same bits.

// `!(x >= bound)` is how this crate says "fails the bound, NaN included":
// rewriting it as `x < bound` would let NaN through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod calibration;
pub mod geometry;
pub mod legs;
pub mod matching;
pub mod peaks;
pub mod ppn;
pub mod raycast;
pub mod resample;
pub mod scans;
pub mod sim;
pub mod support;

pub use geometry::ScanGeometry;
pub use matching::Protocol;
pub use peaks::PeakParams;
pub use ppn::AnchorGrid;
pub use scans::{Detection, LayoutError, PerScan, Point, RowError};
