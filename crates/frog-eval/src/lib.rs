//! `frog-eval`: the FROG / DROW benchmark evaluator.
//!
//! It owns everything between files and numbers: readers for datasets and
//! detections ([`io`]), whole-dataset evaluation on top of `frog-core`'s
//! per-scan matching ([`mod@evaluate`]), the options every front end shares
//! and their validation ([`options`]), PR curves and their metrics ([`curve`]),
//! per-range statistics ([`range_bins`]), reports ([`report`]), plots
//! ([`plot`]), synthetic benchmark data ([`synth`]) and the `frog-eval` CLI
//! ([`cli`]).
//!
//! Features: `cli` (default; the `frog-eval` binary with clap, progress
//! bars and log output, and [`plot`]) and `plot` (PR-curve plots). Without
//! them the crate is the evaluator library alone, as `frog_py` uses it.
//!
//! Architecture invariant: matching semantics live in `frog-core` only; this
//! crate orders, aggregates and presents. It never prints from library code
//! (the CLI does) and never panics on file contents: bad input is a typed
//! [`io::ReadError`] or [`evaluate::EvalError`].

#[cfg(feature = "cli")]
pub mod cli;
pub mod curve;
pub mod evaluate;
pub mod io;
pub mod options;
#[cfg(feature = "plot")]
pub mod plot;
pub mod range_bins;
pub mod report;
pub mod synth;

pub use curve::{Metrics, PrCurve};
pub use evaluate::{
    evaluate, evaluate_oracle, CurveResult, DetectionFilter, EvalError, EvalRequest,
};
pub use options::{EvalOptions, OptionsError};
pub use report::{evaluate_model, ModelReport};
