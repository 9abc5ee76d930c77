//! The three messages published for each scan, built the same way by the
//! node and by `replay`: `PersonDetectionList`, `MarkerArray` (one
//! `DELETEALL`, then a cylinder per person) and `PoseArray`.

use crate::msg::{
    ColorRgba, Header, Marker, MarkerArray, PersonDetection, PersonDetectionList, Point, Pose,
    PoseArray, Quaternion, Vector3, MARKER_ADD, MARKER_CYLINDER, MARKER_DELETEALL,
    TYPE_UNSPECIFIED,
};
use frog_core::Detection;
use nalgebra::{Isometry2, Point2, Vector2};

/// Height of the marker cylinders (metres).
pub const MARKER_HEIGHT: f64 = 1.5;
/// Marker namespace.
pub const MARKER_NS: &str = "people";

/// A static transform from the laser's frame into the output frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFrame {
    /// `None`: keep the scan's own frame (and no transform).
    pub frame: Option<String>,
    /// Pose of the laser in the output frame.
    pub laser_in_output: Isometry2<f64>,
}

impl Default for OutputFrame {
    fn default() -> Self {
        Self {
            frame: None,
            laser_in_output: Isometry2::identity(),
        }
    }
}

impl OutputFrame {
    /// Output in `frame`, the laser at (`x`, `y`) with heading `yaw` there.
    pub fn new(frame: Option<String>, x: f64, y: f64, yaw: f64) -> Self {
        Self {
            frame,
            laser_in_output: Isometry2::new(Vector2::new(x, y), yaw),
        }
    }

    /// Header of the outputs: the scan's, its frame replaced when set.
    pub fn header(&self, scan: &Header) -> Header {
        Header {
            stamp: scan.stamp,
            frame_id: self.frame.clone().unwrap_or_else(|| scan.frame_id.clone()),
        }
    }

    /// A detection's position in the output frame.
    pub fn position(&self, d: &Detection) -> Point {
        let p = self.laser_in_output * Point2::new(d.x as f64, d.y as f64);
        Point {
            x: p.x,
            y: p.y,
            z: 0.0,
        }
    }
}

/// What one scan's detections are published as.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    pub people: PersonDetectionList,
    pub markers: MarkerArray,
    pub poses: PoseArray,
}

/// The three messages for `detections` of the scan with header `scan`.
pub fn build_outputs(
    scan: &Header,
    detections: &[Detection],
    frame: &OutputFrame,
    person_radius: f64,
) -> Outputs {
    let header = frame.header(scan);
    let positions: Vec<Point> = detections.iter().map(|d| frame.position(d)).collect();
    let people = PersonDetectionList {
        header: header.clone(),
        detections: detections
            .iter()
            .zip(&positions)
            .map(|(d, &position)| PersonDetection {
                kind: TYPE_UNSPECIFIED,
                score: d.score,
                position,
            })
            .collect(),
    };
    let mut markers = Vec::with_capacity(detections.len() + 1);
    markers.push(Marker {
        header: header.clone(),
        ns: MARKER_NS.into(),
        action: MARKER_DELETEALL,
        ..Marker::default()
    });
    for (i, (d, p)) in detections.iter().zip(&positions).enumerate() {
        markers.push(Marker {
            header: header.clone(),
            ns: MARKER_NS.into(),
            id: i as i32,
            kind: MARKER_CYLINDER,
            action: MARKER_ADD,
            pose: Pose {
                position: Point {
                    x: p.x,
                    y: p.y,
                    z: MARKER_HEIGHT / 2.0,
                },
                orientation: Quaternion::default(),
            },
            scale: Vector3 {
                x: 2.0 * person_radius,
                y: 2.0 * person_radius,
                z: MARKER_HEIGHT,
            },
            // Stronger detections more opaque.
            color: ColorRgba {
                r: 0.1,
                g: 0.8,
                b: 0.2,
                a: 0.3 + 0.7 * d.score.clamp(0.0, 1.0),
            },
            ..Marker::default()
        });
    }
    let poses = PoseArray {
        header,
        poses: positions
            .iter()
            .map(|&position| Pose {
                position,
                orientation: Quaternion::default(),
            })
            .collect(),
    };
    Outputs {
        people,
        markers: MarkerArray { markers },
        poses,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Time;

    #[test]
    fn frog_base_link_transform_moves_people_forward() {
        let scan = Header {
            stamp: Time { sec: 3, nanosec: 4 },
            frame_id: "laser".into(),
        };
        let dets = [Detection {
            score: 0.9,
            x: 1.0,
            y: 2.0,
        }];
        let frame = OutputFrame::new(
            Some("base_link".into()),
            0.22,
            0.0,
            std::f64::consts::FRAC_PI_2,
        );
        let out = build_outputs(&scan, &dets, &frame, 0.4);
        assert_eq!(out.people.header.frame_id, "base_link");
        assert_eq!(out.people.header.stamp, scan.stamp);
        let p = out.people.detections[0].position;
        // Rotated a quarter turn left, then 0.22 m forward.
        assert!((p.x - (0.22 - 2.0)).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
        assert_eq!(out.markers.markers.len(), 2);
        assert_eq!(out.markers.markers[0].action, MARKER_DELETEALL);
        assert_eq!(out.markers.markers[1].kind, MARKER_CYLINDER);
        assert!((out.markers.markers[1].scale.x - 0.8).abs() < 1e-12);
        assert_eq!(out.poses.poses[0].position, p);
    }

    #[test]
    fn default_frame_keeps_the_scan_header_and_positions() {
        let scan = Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "front_laser".into(),
        };
        let dets = [Detection {
            score: 0.5,
            x: -3.25,
            y: 0.125,
        }];
        let out = build_outputs(&scan, &dets, &OutputFrame::default(), 0.4);
        assert_eq!(out.people.header, scan);
        assert_eq!(out.people.detections[0].position.x, -3.25);
        assert_eq!(out.people.detections[0].position.y, 0.125);
        let empty = build_outputs(&scan, &[], &OutputFrame::default(), 0.4);
        assert_eq!(empty.markers.markers.len(), 1);
        assert!(empty.people.detections.is_empty());
    }
}
