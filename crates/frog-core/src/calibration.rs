//! Score calibration: a detection's network score re-stated as the
//! probability that it is a person, given what else is known about it.
//!
//! Why: mAP pools the detections of every scan and ranks them by score, so
//! a score must mean the same at every range. LFE-PPN's objectness does
//! not: trained mostly on near people, it scores a far person with five
//! returns 0.01 and near clutter 0.3. A logistic regression of "within
//! 0.3 m of a person" on the network's logit, the detection's support (its
//! returns within a person's radius, [`crate::support`]) and its range,
//! fitted on simulated scans the network never saw, puts the pooled ranking
//! right (`frog_train calibrate` fits it and stores it in the model file).
//!
//! The form is fixed here (`logistic-v1`): with `s` the score clamped to
//! `[1e-4, 1 - 1e-4]`, `lg = ln(s / (1 - s))`, `ls = ln(1 + support)` and
//! `lr = ln(max(range, 0.1))`, the calibrated score is
//! `sigmoid(w · [lg, ls, lr, ls*lr, lg*ls, lg*lr, 1])`. `support` is in the
//! model's beams: a scan from another scanner counts its returns times its
//! increment over the model's ([`ScoreCalibration::apply`] takes the count
//! already scaled).

use thiserror::Error;

/// The one form of [`ScoreCalibration`] this crate computes.
pub const FORM: &str = "logistic-v1";

/// How many weights [`FORM`] has.
pub const WEIGHTS: usize = 7;

/// The largest weight magnitude taken: far beyond any fit (they are of
/// order 1-10), small enough that the weighted sum of the bounded features
/// stays finite, so a calibrated score is never NaN.
pub const MAX_WEIGHT: f64 = 1e6;

/// The weights of [`FORM`]; see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreCalibration {
    weights: [f64; WEIGHTS],
}

/// Why weights are not a [`ScoreCalibration`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CalibrationError {
    #[error("expected {WEIGHTS} comma-separated weights, found {found}")]
    Count { found: usize },
    #[error("weight {index} is {value:?}, expected a finite number of magnitude at most 1e6")]
    NotFinite { index: usize, value: String },
    #[error("form {found:?} is not one this build computes (expected {FORM:?})")]
    Form { found: String },
}

impl ScoreCalibration {
    /// The calibration with these weights (all finite).
    pub fn new(weights: [f64; WEIGHTS]) -> Result<Self, CalibrationError> {
        if let Some(index) = weights.iter().position(|w| !(w.abs() <= MAX_WEIGHT)) {
            return Err(CalibrationError::NotFinite {
                index,
                value: weights[index].to_string(),
            });
        }
        Ok(Self { weights })
    }

    /// The calibration that changes no score in `[1e-4, 1 - 1e-4]` (up to
    /// rounding): weight 1 on the logit, 0 elsewhere.
    pub fn identity() -> Self {
        let mut weights = [0.0; WEIGHTS];
        weights[0] = 1.0;
        Self { weights }
    }

    /// Parses `form` (must be [`FORM`]) and `weights`, [`WEIGHTS`] numbers
    /// separated by commas (spaces around them allowed), as a model file's
    /// metadata stores them.
    pub fn parse(form: &str, weights: &str) -> Result<Self, CalibrationError> {
        if form.trim() != FORM {
            return Err(CalibrationError::Form {
                found: form.to_string(),
            });
        }
        let parts: Vec<&str> = weights.split(',').map(str::trim).collect();
        if parts.len() != WEIGHTS {
            return Err(CalibrationError::Count { found: parts.len() });
        }
        let mut w = [0.0; WEIGHTS];
        for (index, (slot, text)) in w.iter_mut().zip(&parts).enumerate() {
            *slot = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.abs() <= MAX_WEIGHT)
                .ok_or_else(|| CalibrationError::NotFinite {
                    index,
                    value: text.to_string(),
                })?;
        }
        Ok(Self { weights: w })
    }

    /// The weights, in the order of the module documentation.
    pub fn weights(&self) -> &[f64; WEIGHTS] {
        &self.weights
    }

    /// The features of one detection, in the order of the weights.
    pub fn features(score: f32, support: f64, range: f64) -> [f64; WEIGHTS] {
        // NaN scores and supports clamp to the low end: no evidence.
        let s = if score.is_nan() {
            1e-4
        } else {
            (score as f64).clamp(1e-4, 1.0 - 1e-4)
        };
        let lg = (s / (1.0 - s)).ln();
        let ls = if support > 0.0 {
            support.min(1e6).ln_1p()
        } else {
            0.0
        };
        let lr = if range >= 0.1 {
            range.min(1e6).ln()
        } else {
            0.1f64.ln()
        };
        [lg, ls, lr, ls * lr, lg * ls, lg * lr, 1.0]
    }

    /// The calibrated score of a detection with network `score`, `support`
    /// returns (in the model's beams) and `range` metres from the sensor;
    /// always in `[0, 1]`, never NaN.
    pub fn apply(&self, score: f32, support: f64, range: f64) -> f32 {
        let x = Self::features(score, support, range);
        let z: f64 = self.weights.iter().zip(&x).map(|(w, v)| w * v).sum();
        // exp of a large |z| saturates to 0 or 1, never NaN.
        (1.0 / (1.0 + (-z).exp())) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn identity_keeps_scores() {
        let c = ScoreCalibration::identity();
        for s in [1e-4f32, 0.01, 0.3, 0.5, 0.77, 0.9999] {
            assert!(
                (c.apply(s, 7.0, 4.0) - s).abs() <= 1e-6 * s.max(1e-3),
                "{s}"
            );
        }
        // Outside the clamp: the clamp's ends.
        assert!((c.apply(0.0, 0.0, 0.0) - 1e-4).abs() < 1e-9);
        assert!((c.apply(1.0, 0.0, 0.0) - (1.0 - 1e-4)).abs() < 1e-6);
        assert!((c.apply(f32::NAN, 0.0, 0.0) - 1e-4).abs() < 1e-9);
    }

    #[test]
    fn features_are_the_documented_ones() {
        let x = ScoreCalibration::features(0.5, 3.0, 2.0);
        let (ls, lr) = (4.0f64.ln(), 2.0f64.ln());
        let want = [0.0, ls, lr, ls * lr, 0.0, 0.0, 1.0];
        for (a, b) in x.iter().zip(&want) {
            assert!((a - b).abs() < 1e-12, "{x:?}");
        }
        // Range below 0.1 m counts as 0.1 m; no support as 0.
        let near = ScoreCalibration::features(0.5, -1.0, 0.0);
        assert_eq!(near[1], 0.0);
        assert!((near[2] - 0.1f64.ln()).abs() < 1e-15);
    }

    #[test]
    fn a_range_weight_ranks_far_detections_higher() {
        let mut w = [0.0; WEIGHTS];
        w[0] = 1.0;
        w[2] = 1.5;
        let c = ScoreCalibration::new(w).unwrap();
        assert!(c.apply(0.1, 5.0, 8.0) > c.apply(0.1, 5.0, 2.0));
    }

    #[test]
    fn parse_takes_the_metadata_text_and_refuses_the_rest() {
        let c = ScoreCalibration::parse("logistic-v1", " 1, 0,0 ,0,0,0, -0.5").unwrap();
        assert_eq!(c.weights(), &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.5]);
        assert_eq!(
            ScoreCalibration::parse("logistic-v2", "1,0,0,0,0,0,0"),
            Err(CalibrationError::Form {
                found: "logistic-v2".into()
            })
        );
        assert_eq!(
            ScoreCalibration::parse(FORM, "1,0,0"),
            Err(CalibrationError::Count { found: 3 })
        );
        assert_eq!(
            ScoreCalibration::parse(FORM, "1,0,0,nan,0,0,0"),
            Err(CalibrationError::NotFinite {
                index: 3,
                value: "nan".into()
            })
        );
        assert!(ScoreCalibration::parse(FORM, "1,0,0,0,0,0,1e999").is_err());
        // Finite but so large that the sum would overflow to inf - inf.
        assert!(ScoreCalibration::parse(FORM, "1.7e308,0,0,0,0,0,1.7e308").is_err());
        assert!(ScoreCalibration::parse(FORM, "1e6,0,0,0,0,0,-1e6").is_ok());
        assert!(ScoreCalibration::parse(FORM, "").is_err());
        assert!(ScoreCalibration::new([0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0]).is_err());
    }

    proptest! {
        #[test]
        fn calibrated_scores_are_probabilities(
            w in proptest::array::uniform7(prop_oneof![-1e3f64..1e3, Just(MAX_WEIGHT), Just(-MAX_WEIGHT)]),
            score in prop_oneof![any::<f32>(), 0.0f32..1.0],
            support in prop_oneof![any::<f64>(), 0.0f64..100.0],
            range in prop_oneof![any::<f64>(), 0.0f64..30.0],
        ) {
            let c = ScoreCalibration::new(w).unwrap();
            let p = c.apply(score, support, range);
            prop_assert!((0.0..=1.0).contains(&p), "{p}");
        }

        #[test]
        fn higher_logit_weight_keeps_order_within_one_range_and_support(
            a in 0.0f32..1.0, b in 0.0f32..1.0, support in 0.0f64..50.0, range in 0.0f64..20.0,
        ) {
            // Positive weight on the logit, none on its products: order kept.
            let c = ScoreCalibration::new([0.7, 0.3, 1.2, 0.0, 0.0, 0.0, -2.0]).unwrap();
            if a < b {
                prop_assert!(c.apply(a, support, range) <= c.apply(b, support, range));
            }
        }
    }
}
