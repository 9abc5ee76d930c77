//! Scan geometry (SPEC section 1): beam angles, the known sensors, polar to
//! Cartesian, and the network input normalisation shared by training, the
//! offline detector and the ROS node.

use crate::scans::Point;
use thiserror::Error;

/// Most beams a scan may have (2^24; real sensors have thousands).
pub const MAX_BEAMS: usize = 1 << 24;

/// Shortest length a geometry may have (1 mm): person radius, `far - near`.
pub const MIN_LENGTH: f64 = 1e-3;
/// Longest length a geometry may have (1,000 km): `far`, person radius.
pub const MAX_LENGTH: f64 = 1e6;
/// Smallest angle between beams (1 nanoradian).
pub const MIN_INCREMENT: f64 = 1e-9;

/// Relative slack on "at most one turn", for increments rounded to float32
/// in a `LaserScan`.
const TURN_SLACK: f64 = 1e-6;

/// `a` wrapped into `[-π, π)`. Angles already in that range come back
/// unchanged, bit for bit, so the wrap costs nothing where no seam is near.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (-PI..PI).contains(&a) {
        return a;
    }
    let w = (a + PI).rem_euclid(TAU) - PI;
    // `rem_euclid` can round up to exactly TAU.
    if w >= PI {
        w - TAU
    } else {
        w
    }
}

/// Why a geometry cannot be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    #[error("no known sensor has {0} beams (known: 720 for FROG, 450 for DROW); give the geometry explicitly")]
    UnknownSensor(usize),
    #[error("invalid scan geometry: {0}")]
    Invalid(String),
}

/// Where the beams of a scan point and which ranges are meaningful.
///
/// Fields are private: every value comes through [`ScanGeometry::new`]'s
/// validation, so code holding a geometry can rely on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanGeometry {
    num_beams: usize,
    angle_min: f64,
    angle_increment: f64,
    near: f64,
    far: f64,
    person_radius: f64,
}

impl ScanGeometry {
    /// A scan of `num_beams` covering `[-fov/2, +fov/2)`, the dataset convention.
    pub fn centred(
        num_beams: usize,
        fov: f64,
        near: f64,
        far: f64,
        person_radius: f64,
    ) -> Result<Self, GeometryError> {
        Self::new(
            num_beams,
            -fov / 2.0,
            fov / num_beams.max(1) as f64,
            near,
            far,
            person_radius,
        )
    }

    /// A geometry from explicit values, validated.
    pub fn new(
        num_beams: usize,
        angle_min: f64,
        angle_increment: f64,
        near: f64,
        far: f64,
        person_radius: f64,
    ) -> Result<Self, GeometryError> {
        let g = Self {
            num_beams,
            angle_min,
            angle_increment,
            near,
            far,
            person_radius,
        };
        let finite = [angle_min, angle_increment, near, far, person_radius]
            .iter()
            .all(|v| v.is_finite());
        if num_beams == 0
            || num_beams > MAX_BEAMS
            || !finite
            || angle_increment <= 0.0
            || near < 0.0
            || far <= near
            || person_radius <= 0.0
        {
            return Err(GeometryError::Invalid(format!(
                "{g:?}: need 0 < beams <= {MAX_BEAMS}, increment > 0, 0 <= near < far and radius > 0, all finite"
            )));
        }
        // Physical scales: millimetres to a thousand kilometres, and beams at
        // least a nanoradian apart. Beyond them arithmetic meets subnormal
        // floats (anchor depths of 1e-320 m) and nothing sensible remains.
        if !(person_radius >= MIN_LENGTH
            && far - near >= MIN_LENGTH
            && far <= MAX_LENGTH
            && person_radius <= MAX_LENGTH
            && angle_increment >= MIN_INCREMENT)
        {
            return Err(GeometryError::Invalid(format!(
                "{g:?}: need person radius and far - near of at least {MIN_LENGTH} m, far and radius at most {MAX_LENGTH} m, and beams at least {MIN_INCREMENT:e} rad apart"
            )));
        }
        let turn = std::f64::consts::TAU * (1.0 + TURN_SLACK);
        // The beams may span at most one turn. A last beam that repeats the
        // first one's direction is allowed: some 360-degree drivers publish
        // `increment = 2π / (count - 1)`.
        if (num_beams - 1) as f64 * angle_increment > turn {
            return Err(GeometryError::Invalid(format!(
                "{num_beams} beams {angle_increment} rad apart span {:.4} rad, more than one turn (2π = 6.2832); check the field of view or the increment",
                (num_beams - 1) as f64 * angle_increment
            )));
        }
        if angle_min.abs() > turn {
            return Err(GeometryError::Invalid(format!(
                "angle_min {angle_min} rad is beyond ±2π; give the first beam's angle within one turn of forward"
            )));
        }
        Ok(g)
    }

    /// The FROG sensor: 720 beams over 180 degrees, 0.2-10 m, person radius 0.4 m.
    pub fn frog() -> Self {
        Self::centred(720, std::f64::consts::PI, 0.2, 10.0, 0.4).expect("constants are valid")
    }

    /// The DROW sensor: 450 beams over 225 degrees, 0.2-15 m, person radius 0.35 m.
    pub fn drow() -> Self {
        Self::centred(450, 225f64.to_radians(), 0.2, 15.0, 0.35).expect("constants are valid")
    }

    /// The known sensor with `num_beams` beams.
    pub fn from_width(num_beams: usize) -> Result<Self, GeometryError> {
        match num_beams {
            720 => Ok(Self::frog()),
            450 => Ok(Self::drow()),
            w => Err(GeometryError::UnknownSensor(w)),
        }
    }

    /// A centred geometry of `num_beams` beams: the known sensor's values
    /// where one has that width, each replaced by the value given. An unknown
    /// width needs all four values.
    pub fn with_overrides(
        num_beams: usize,
        fov: Option<f64>,
        near: Option<f64>,
        far: Option<f64>,
        person_radius: Option<f64>,
    ) -> Result<Self, GeometryError> {
        let base = match Self::from_width(num_beams) {
            Ok(known) => (known.fov(), known.near, known.far, known.person_radius),
            Err(unknown) => match (fov, near, far, person_radius) {
                (Some(f), Some(n), Some(x), Some(r)) => (f, n, x, r),
                _ => return Err(unknown),
            },
        };
        Self::centred(
            num_beams,
            fov.unwrap_or(base.0),
            near.unwrap_or(base.1),
            far.unwrap_or(base.2),
            person_radius.unwrap_or(base.3),
        )
    }

    /// From `sensor_msgs/LaserScan` metadata. The field of view is
    /// `count * angle_increment` (not `angle_max - angle_min`, one increment short).
    pub fn from_laser_scan(
        angle_min: f32,
        angle_increment: f32,
        count: usize,
        near: f64,
        far: f64,
        person_radius: f64,
    ) -> Result<Self, GeometryError> {
        Self::new(
            count,
            angle_min as f64,
            angle_increment as f64,
            near,
            far,
            person_radius,
        )
    }

    /// Beams per scan.
    pub fn num_beams(&self) -> usize {
        self.num_beams
    }
    /// Angle of beam 0 (radians, counter-clockwise, 0 = forward).
    pub fn angle_min(&self) -> f64 {
        self.angle_min
    }
    /// Angle between neighbouring beams (radians, > 0).
    pub fn angle_increment(&self) -> f64 {
        self.angle_increment
    }
    /// Ranges are clipped to `[near, far]` metres for the network.
    pub fn near(&self) -> f64 {
        self.near
    }
    /// See [`ScanGeometry::near`].
    pub fn far(&self) -> f64 {
        self.far
    }
    /// Person radius in metres (anchor spacing and NMS radius).
    pub fn person_radius(&self) -> f64 {
        self.person_radius
    }

    /// Field of view in radians.
    pub fn fov(&self) -> f64 {
        self.num_beams as f64 * self.angle_increment
    }

    /// Angle of beam `i`.
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.angle_min + i as f64 * self.angle_increment
    }

    /// Angles of every beam.
    pub fn beam_angles(&self) -> Vec<f64> {
        (0..self.num_beams).map(|i| self.beam_angle(i)).collect()
    }

    /// Cartesian points of a scan's finite ranges (non-finite ranges give NaN points).
    pub fn to_points(&self, ranges: &[f32]) -> Vec<Point> {
        ranges
            .iter()
            .enumerate()
            .map(|(i, &r)| {
                let (r, a) = (r as f64, self.beam_angle(i));
                if r.is_finite() {
                    polar_to_point(r, a)
                } else {
                    Point {
                        x: f32::NAN,
                        y: f32::NAN,
                    }
                }
            })
            .collect()
    }

    /// Network input normalisation of one range (SPEC 1).
    pub fn normalize_range(&self, r: f32) -> f32 {
        normalize_range(r, self.near, self.far)
    }
}

/// Distance of a point from the sensor: SPEC 3's `hypot(x, y)`, in float64
/// (the squares of float32 coordinates are exact there, so this is the
/// correctly rounded hypot up to one float64 rounding). The one range
/// function of the detection filter, the range bins and the reports.
#[inline]
pub fn point_range(p: Point) -> f64 {
    let (x, y) = (p.x as f64, p.y as f64);
    (x * x + y * y).sqrt()
}

/// `(distance, angle)` to a point.
pub fn polar_to_point(distance: f64, angle: f64) -> Point {
    Point {
        x: (distance * angle.cos()) as f32,
        y: (distance * angle.sin()) as f32,
    }
}

/// A point's `(distance, angle)`.
pub fn point_to_polar(p: Point) -> (f64, f64) {
    let (x, y) = (p.x as f64, p.y as f64);
    (x.hypot(y), y.atan2(x))
}

/// The range a no-return reading (`+inf`) stands for before the clip to
/// `[near, far]` (SPEC 1, the released loader): a model whose far lies
/// beyond it sees no return as a wall at this range, not at its far.
pub const NO_RETURN_RANGE: f64 = 100.0;

/// `x = 1 - clip(r', near, far) / far` with `r' = r` for finite `r`, 100 for
/// `+inf` (no return) and 0 for NaN and `-inf` (invalid, too close), as the
/// released training loader did.
pub fn normalize_range(r: f32, near: f64, far: f64) -> f32 {
    let r = if r.is_finite() {
        r as f64
    } else if r == f32::INFINITY {
        NO_RETURN_RANGE
    } else {
        0.0
    };
    // `max` then `min` rather than `clamp`, which panics when near > far or
    // either is NaN: this is public and must not. A geometry's own values
    // are always valid (`ScanGeometry::new`).
    (1.0 - r.max(near).min(far) / far) as f32
}

/// Normalises every range of `ranges` in place-free fashion into `out`.
pub fn normalize_into(ranges: &[f32], near: f64, far: f64, out: &mut [f32]) {
    for (o, &r) in out.iter_mut().zip(ranges) {
        *o = normalize_range(r, near, far);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_replace_known_values_and_unknown_widths_need_all() {
        assert_eq!(
            ScanGeometry::with_overrides(720, None, None, None, None),
            Ok(ScanGeometry::frog())
        );
        let g = ScanGeometry::with_overrides(720, None, None, Some(8.0), None).unwrap();
        assert_eq!((g.far, g.near, g.person_radius), (8.0, 0.2, 0.4));
        assert_eq!(
            ScanGeometry::with_overrides(600, Some(3.0), Some(0.1), Some(5.0), None),
            Err(GeometryError::UnknownSensor(600))
        );
        let custom = ScanGeometry::with_overrides(600, Some(3.0), Some(0.1), Some(5.0), Some(0.3));
        assert_eq!(custom, ScanGeometry::centred(600, 3.0, 0.1, 5.0, 0.3));
        assert!(ScanGeometry::with_overrides(720, None, Some(20.0), None, None).is_err());
    }

    #[test]
    fn frog_beams_cover_half_open_fov() {
        let g = ScanGeometry::frog();
        assert_eq!(g.beam_angle(0), -std::f64::consts::FRAC_PI_2);
        assert!(
            (g.beam_angle(719) - (std::f64::consts::FRAC_PI_2 - std::f64::consts::PI / 720.0))
                .abs()
                < 1e-12
        );
        assert!((g.fov() - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(ScanGeometry::from_width(450).unwrap(), ScanGeometry::drow());
        assert!(ScanGeometry::from_width(100).is_err());
    }

    #[test]
    fn laser_scan_fov_is_count_times_increment() {
        let g = ScanGeometry::from_laser_scan(-1.0, 0.01, 200, 0.2, 10.0, 0.4).unwrap();
        assert!((g.fov() - 2.0).abs() < 1e-6);
        assert!(ScanGeometry::from_laser_scan(0.0, 0.0, 10, 0.2, 10.0, 0.4).is_err());
        assert!(ScanGeometry::from_laser_scan(0.0, 0.01, 10, 5.0, 1.0, 0.4).is_err());
    }

    #[test]
    fn normalisation_rules() {
        assert_eq!(normalize_range(5.0, 0.2, 10.0), 0.5);
        assert_eq!(normalize_range(f32::INFINITY, 0.2, 10.0), 0.0);
        assert_eq!(
            normalize_range(f32::NAN, 0.2, 10.0),
            (1.0 - 0.2 / 10.0) as f32
        );
        assert_eq!(
            normalize_range(f32::NEG_INFINITY, 0.2, 10.0),
            (1.0 - 0.02f64) as f32
        );
        assert_eq!(normalize_range(0.05, 0.2, 10.0), (1.0 - 0.02f64) as f32);
        assert_eq!(normalize_range(50.0, 0.2, 10.0), 0.0);
    }

    #[test]
    fn at_most_one_turn() {
        use std::f64::consts::{PI, TAU};
        assert!(ScanGeometry::centred(720, 7.0, 0.2, 10.0, 0.4).is_err());
        assert!(ScanGeometry::centred(720, 1e300, 0.2, 10.0, 0.4).is_err());
        assert!(ScanGeometry::centred(360, TAU, 0.2, 10.0, 0.4).is_ok());
        // A float32 increment of a full turn, and a driver repeating the first beam.
        assert!(
            ScanGeometry::from_laser_scan(0.0, (TAU / 360.0) as f32, 360, 0.2, 8.0, 0.4).is_ok()
        );
        assert!(ScanGeometry::from_laser_scan(
            -PI as f32,
            (TAU / 359.0) as f32,
            360,
            0.2,
            8.0,
            0.4
        )
        .is_ok());
        assert!(ScanGeometry::from_laser_scan(
            -PI as f32,
            (TAU / 358.0) as f32,
            360,
            0.2,
            8.0,
            0.4
        )
        .is_err());
        assert!(ScanGeometry::new(360, 1e6, 0.01, 0.2, 8.0, 0.4).is_err());
        assert!(ScanGeometry::new(360, PI / 2.0, 0.01, 0.2, 8.0, 0.4).is_ok());
    }

    #[test]
    fn normalize_range_never_panics() {
        // near > far, NaN limits: a value (maybe NaN), never a panic.
        assert_eq!(normalize_range(5.0, 10.0, 2.0), 0.0);
        assert!(normalize_range(5.0, f64::NAN, f64::NAN).is_nan());
        assert!(normalize_range(5.0, 0.2, f64::NAN).is_nan());
        assert_eq!(normalize_range(5.0, f64::NAN, 10.0), 0.5);
    }

    #[test]
    fn physical_scales_only() {
        assert!(ScanGeometry::new(432, 1e-309, 7.9e-310, 2e-322, 1.2e-317, 5.3e-320).is_err());
        assert!(ScanGeometry::centred(720, 3.0, 0.1, 10.0, 1e-4).is_err());
        assert!(ScanGeometry::centred(720, 3.0, 0.1, 1e7, 0.4).is_err());
        assert!(ScanGeometry::centred(720, 3.0, 0.1, 1e6, 1e-3).is_ok());
    }

    #[test]
    fn wrap_angle_rules() {
        use std::f64::consts::{PI, TAU};
        assert_eq!(wrap_angle(0.3), 0.3);
        assert_eq!(wrap_angle(-PI), -PI);
        assert_eq!(wrap_angle(PI), -PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert!((wrap_angle(-TAU + 0.1) - 0.1).abs() < 1e-15);
        for k in -50..50 {
            let a = k as f64 * 0.731;
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-12);
        }
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn polar_round_trip() {
        let p = polar_to_point(3.0, 0.5);
        let (d, a) = point_to_polar(p);
        assert!((d - 3.0).abs() < 1e-6 && (a - 0.5).abs() < 1e-6);
    }
}
