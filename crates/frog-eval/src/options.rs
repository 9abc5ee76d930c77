//! Evaluation options: their defaults and their validation, in one place for
//! every front end (the CLI, `frog_py.evaluate`, `frog_py.Evaluator`), so a
//! value is accepted or rejected with the same message wherever it is given.

use crate::evaluate::{DetectionFilter, EvalRequest};
use crate::report::distance_key;
use thiserror::Error;

/// Fewest and most recall levels of the interpolated AP.
pub const AP_POINTS: std::ops::RangeInclusive<usize> = 2..=100_000;
/// Most association distances per protocol.
pub const MAX_DISTANCES: usize = 1000;
/// Smallest and largest association distance (metres): distances are
/// reported under two-decimal keys, so a centimetre is the resolution.
pub const DISTANCE_RANGE: std::ops::RangeInclusive<f64> = 0.01..=100.0;
/// Smallest range-bin width (metres).
pub const MIN_RANGE_BIN: f64 = 0.01;
/// Most range bins of a report: the bins cover at most this many widths
/// from the sensor, whatever `max_range` is.
pub const MAX_RANGE_BINS: usize = 10_000;

/// A rejected option. Messages name the option as Python spells it and the
/// CLI flag after it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum OptionsError {
    #[error("{protocol} distances (--{flag}): {reason}")]
    Distances {
        protocol: &'static str,
        flag: &'static str,
        reason: String,
    },
    #[error("min_score (--min-score) must be a number, got NaN")]
    MinScore,
    #[error("max_range (--max-range) must be a positive number of metres or inf, got {0:?}")]
    MaxRange(f64),
    #[error("ap_points (--ap-points) must be an integer in 2..=100000, got {0}")]
    ApPoints(usize),
    #[error("range_bin (--range-bin) must be a finite width of at least 0.01 m, got {0}")]
    RangeBin(f64),
}

/// Everything that shapes an evaluation besides its inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    pub request: EvalRequest,
    pub filter: DetectionFilter,
    /// Recall levels of the headline AP (101 by default, 11 for `benchmark.py`).
    pub ap_points: usize,
    /// Width of the range bins in metres.
    pub range_bin_width: f64,
    /// Store every curve's points in the report (CSV files, plots, Python).
    /// Metrics never need them: they are computed while the curves are walked.
    pub keep_curves: bool,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            request: EvalRequest {
                frog: paper_distances(),
                drow: vec![0.3, 0.5],
            },
            filter: DetectionFilter::default(),
            ap_points: 101,
            range_bin_width: 2.0,
            keep_curves: true,
        }
    }
}

/// The paper's association distances, 0.30:0.05:0.50 m.
pub fn paper_distances() -> Vec<f64> {
    vec![0.30, 0.35, 0.40, 0.45, 0.50]
}

impl EvalOptions {
    /// Checks every option; the first bad one is reported.
    pub fn validate(&self) -> Result<(), OptionsError> {
        check_distances(&self.request.frog, "frog", "distances")?;
        check_distances(&self.request.drow, "drow", "drow-distances")?;
        if self.filter.min_score.is_nan() {
            return Err(OptionsError::MinScore);
        }
        if !(self.filter.max_range > 0.0) {
            return Err(OptionsError::MaxRange(self.filter.max_range as f64));
        }
        if !AP_POINTS.contains(&self.ap_points) {
            return Err(OptionsError::ApPoints(self.ap_points));
        }
        if !(self.range_bin_width.is_finite() && self.range_bin_width >= MIN_RANGE_BIN) {
            return Err(OptionsError::RangeBin(self.range_bin_width));
        }
        Ok(())
    }
}

/// The filter's range limit from a user's float64: the filter compares in
/// float32 (as the reference's float32 arrays do), so a positive value that
/// rounds to 0 is refused with its own value in the message.
pub fn max_range_f32(value: f64) -> Result<f32, OptionsError> {
    let limit = value as f32;
    if value > 0.0 && limit > 0.0 {
        Ok(limit)
    } else {
        Err(OptionsError::MaxRange(value))
    }
}

/// Distances of one protocol: each within [`DISTANCE_RANGE`], at most
/// [`MAX_DISTANCES`], and no two with the same report key (two decimals),
/// which would overwrite each other in the JSON and the curve files.
pub fn check_distances(
    distances: &[f64],
    protocol: &'static str,
    flag: &'static str,
) -> Result<(), OptionsError> {
    let fail = |reason: String| OptionsError::Distances {
        protocol,
        flag,
        reason,
    };
    if distances.len() > MAX_DISTANCES {
        return Err(fail(format!(
            "{} values; at most {MAX_DISTANCES}",
            distances.len()
        )));
    }
    for (i, &d) in distances.iter().enumerate() {
        if !DISTANCE_RANGE.contains(&d) {
            return Err(fail(format!(
                "association distance {d:?} is not between 0.01 and 100 metres"
            )));
        }
        if let Some(j) = distances[..i]
            .iter()
            .position(|&e| distance_key(e) == distance_key(d))
        {
            return Err(fail(format!(
                "{} and {d} are the same distance to the centimetre (both reported as \"{}\"); give each distance once",
                distances[j],
                distance_key(d)
            )));
        }
    }
    Ok(())
}

/// A `--geometry` value: `frog`, `drow`, `360` (an RPLidar-like 360-beam
/// scanner, 0.15-12 m) or `W,FOV_DEG,NEAR,FAR` (centred, person radius
/// 0.4 m). The error text names the flag and what was expected.
pub fn parse_geometry(text: &str) -> Result<frog_core::ScanGeometry, String> {
    use frog_core::ScanGeometry;
    let invalid = |e: frog_core::geometry::GeometryError| format!("--geometry {text}: {e}");
    match text.trim().to_ascii_lowercase().as_str() {
        "frog" => Ok(ScanGeometry::frog()),
        "drow" => Ok(ScanGeometry::drow()),
        "360" => ScanGeometry::from_laser_scan(
            -std::f32::consts::PI,
            (std::f64::consts::TAU / 360.0) as f32,
            360,
            0.15,
            12.0,
            0.4,
        )
        .map_err(invalid),
        custom => {
            let parts: Vec<&str> = custom.split(',').map(str::trim).collect();
            let bad = || {
                format!(
                    "--geometry {text}: expected frog, drow, 360 or W,FOV_DEG,NEAR,FAR (e.g. 1080,270,0.05,25)"
                )
            };
            let [w, fov, near, far] = parts.as_slice() else {
                return Err(bad());
            };
            let w: usize = w.parse().map_err(|_| bad())?;
            let num = |v: &str| v.parse::<f64>().map_err(|_| bad());
            ScanGeometry::centred(w, num(fov)?.to_radians(), num(near)?, num(far)?, 0.4)
                .map_err(invalid)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(f: impl FnOnce(&mut EvalOptions)) -> Result<(), OptionsError> {
        let mut o = EvalOptions::default();
        f(&mut o);
        o.validate()
    }

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert_eq!(with(|_| ()), Ok(()));
        assert!(matches!(
            with(|o| o.request.frog = vec![0.3, 0.3]),
            Err(OptionsError::Distances { .. })
        ));
        assert!(matches!(
            with(|o| o.request.drow = vec![0.301, 0.304]),
            Err(OptionsError::Distances {
                protocol: "drow",
                ..
            })
        ));
        assert!(with(|o| o.request.frog = vec![0.001]).is_err());
        assert!(with(|o| o.request.frog = vec![f64::NAN]).is_err());
        assert!(with(|o| o.request.frog = vec![1e300]).is_err());
        assert!(with(|o| o.request.frog = vec![-1.0]).is_err());
        assert!(with(|o| o.request.frog = (1..=1001).map(|i| i as f64 * 0.01).collect()).is_err());
        assert_eq!(
            with(|o| o.filter.min_score = f32::NAN),
            Err(OptionsError::MinScore)
        );
        assert_eq!(with(|o| o.filter.min_score = f32::NEG_INFINITY), Ok(()));
        assert_eq!(with(|o| o.filter.max_range = f32::INFINITY), Ok(()));
        for bad in [0.0, -1.0, f32::NAN] {
            assert!(matches!(
                with(|o| o.filter.max_range = bad),
                Err(OptionsError::MaxRange(_))
            ));
        }
        assert_eq!(with(|o| o.ap_points = 1), Err(OptionsError::ApPoints(1)));
        assert_eq!(
            with(|o| o.ap_points = 1 << 40),
            Err(OptionsError::ApPoints(1 << 40))
        );
        for bad in [0.0, 1e-9, f64::INFINITY, f64::NAN] {
            assert!(matches!(
                with(|o| o.range_bin_width = bad),
                Err(OptionsError::RangeBin(_))
            ));
        }
    }
}
