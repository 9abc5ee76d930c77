//! The ROS 2 messages the node and the bag tools speak: Rust types (serde,
//! so `ros2-client` puts them on the wire), their `ros2msg` schema texts
//! (as rosbag2 stores them in MCAP) and CDR encoding with the 4-byte
//! encapsulation header (as rosbag2 stores messages).
//!
//! Layouts are those of ROS 2 Jazzy (the `visualization_msgs/Marker`
//! texture and mesh fields exist since Iron).

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch (times before it saturate at 0).
    pub fn to_nanos(self) -> u64 {
        if self.sec < 0 {
            return 0;
        }
        (self.sec as u64) * 1_000_000_000 + self.nanosec.min(999_999_999) as u64
    }

    /// From nanoseconds since the epoch (beyond 2038 saturates).
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// From seconds since the epoch, rounded to the nearest nanosecond.
    /// Whole seconds and the fraction are split first (exactly), so epoch
    /// timestamps survive `from_seconds` then [`Time::to_seconds`] bit for
    /// bit (their f64 spacing is far coarser than a nanosecond).
    pub fn from_seconds(s: f64) -> Self {
        if !(s > 0.0) {
            return Self::default();
        }
        if s >= i32::MAX as f64 {
            return Self {
                sec: i32::MAX,
                nanosec: 999_999_999,
            };
        }
        let whole = s.floor();
        let nanos = ((s - whole) * 1e9).round() as u32;
        let (sec, nanosec) = if nanos >= 1_000_000_000 {
            (whole as i32 + 1, 0)
        } else {
            (whole as i32, nanos)
        };
        Self { sec, nanosec }
    }

    /// Seconds since the epoch.
    pub fn to_seconds(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `builtin_interfaces/Duration`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/LaserScan`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

/// `upo_laser_people_msgs/PersonDetection`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PersonDetection {
    #[serde(rename = "type")]
    pub kind: u32,
    pub score: f32,
    pub position: Point,
}

/// `PersonDetection::TYPE_UNSPECIFIED`.
pub const TYPE_UNSPECIFIED: u32 = 0;

/// `upo_laser_people_msgs/PersonDetectionList`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PersonDetectionList {
    pub header: Header,
    pub detections: Vec<PersonDetection>,
}

/// `std_msgs/ColorRGBA`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `sensor_msgs/CompressedImage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker` (Jazzy layout).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRgba,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRgba>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UvCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

/// `Marker::CYLINDER`.
pub const MARKER_CYLINDER: i32 = 3;
/// `Marker::ADD`.
pub const MARKER_ADD: i32 = 0;
/// `Marker::DELETEALL`.
pub const MARKER_DELETEALL: i32 = 3;

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

/// A message type: its ROS name and `ros2msg` schema.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> + 'static {
    /// Package of the type (`sensor_msgs`).
    const PACKAGE: &'static str;
    /// Type name in the package (`LaserScan`).
    const NAME: &'static str;

    /// `pkg/msg/Type`, as rosbag2 names schemas.
    fn type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The schema text rosbag2 stores: the type's fields, then every type
    /// it uses, each after a line of 80 `=` and `MSG: pkg/Type`.
    fn schema() -> String {
        schema_of(&format!("{}/{}", Self::PACKAGE, Self::NAME))
    }
}

macro_rules! ros_message {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosMessage for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}
ros_message!(LaserScan, "sensor_msgs", "LaserScan");
ros_message!(
    PersonDetectionList,
    "upo_laser_people_msgs",
    "PersonDetectionList"
);
ros_message!(MarkerArray, "visualization_msgs", "MarkerArray");
ros_message!(PoseArray, "geometry_msgs", "PoseArray");

/// Field lists of every type used here (`pkg/Type`, text).
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    (
        "sensor_msgs/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
    ),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    ),
    (
        "geometry_msgs/Pose",
        "Point position\nQuaternion orientation\n",
    ),
    (
        "geometry_msgs/PoseArray",
        "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n",
    ),
    (
        "upo_laser_people_msgs/PersonDetection",
        "uint32 TYPE_UNSPECIFIED=0\nuint32 type\nfloat32 score\ngeometry_msgs/Point position\n",
    ),
    (
        "upo_laser_people_msgs/PersonDetectionList",
        "std_msgs/Header header\nPersonDetection[] detections\n",
    ),
    ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"),
    ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v\n"),
    (
        "sensor_msgs/CompressedImage",
        "std_msgs/Header header\nstring format\nuint8[] data\n",
    ),
    ("visualization_msgs/MeshFile", "string filename\nuint8[] data\n"),
    (
        "visualization_msgs/Marker",
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n",
    ),
    (
        "visualization_msgs/MarkerArray",
        "Marker[] markers\n",
    ),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

fn definition(name: &str) -> &'static str {
    DEFINITIONS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, d)| *d)
        .unwrap_or_else(|| panic!("no definition of {name}: add it to DEFINITIONS"))
}

/// The types a definition's fields use, as `pkg/Type` (a bare `Type` is
/// in the definition's own package).
fn dependencies(name: &str) -> Vec<String> {
    let package = name.split('/').next().unwrap_or("");
    let mut deps = Vec::new();
    for line in definition(name).lines() {
        let Some(field_type) = line.split_whitespace().next() else {
            continue;
        };
        if line.contains('=') && !line.contains(' ') {
            continue;
        }
        let base = field_type.split('[').next().unwrap_or(field_type);
        if PRIMITIVES.contains(&base)
            || line
                .split_whitespace()
                .nth(1)
                .is_some_and(|f| f.contains('='))
        {
            continue;
        }
        let full = if base.contains('/') {
            base.to_string()
        } else {
            format!("{package}/{base}")
        };
        deps.push(full);
    }
    deps
}

/// The full `ros2msg` schema of `name` (`pkg/Type`).
fn schema_of(name: &str) -> String {
    // Depth-first, each dependency once, in first-use order (as rosbag2).
    let mut order: Vec<String> = Vec::new();
    let mut stack: Vec<String> = dependencies(name).into_iter().rev().collect();
    while let Some(dep) = stack.pop() {
        if order.contains(&dep) || dep == name {
            continue;
        }
        let inner = dependencies(&dep);
        order.push(dep);
        stack.extend(inner.into_iter().rev());
    }
    let mut text = definition(name).to_string();
    for dep in order {
        text.push_str(&"=".repeat(80));
        text.push_str("\nMSG: ");
        text.push_str(&dep);
        text.push('\n');
        text.push_str(definition(&dep));
    }
    text
}

/// Why a message's bytes could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("{len} bytes: too short for the 4-byte CDR encapsulation header")]
    NoHeader { len: usize },
    #[error("encapsulation {0:02x} {1:02x}: only plain CDR (00 00 big endian, 00 01 little endian) is read")]
    Encapsulation(u8, u8),
    #[error("{0}")]
    Decode(String),
}

/// Little-endian CDR with its encapsulation header (`00 01 00 00`), as
/// rosbag2 stores messages.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(message)
        .expect("the message types here always serialise");
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&body);
    out
}

/// A message from CDR bytes with their encapsulation header.
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::NoHeader { len: bytes.len() });
    }
    let body = &bytes[4..];
    let result = match (bytes[0], bytes[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        (a, b) => return Err(CdrError::Encapsulation(a, b)),
    };
    result
        .map(|(value, _)| value)
        .map_err(|e| CdrError::Decode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laser_scan_schema_has_its_dependencies_once() {
        let s = LaserScan::schema();
        assert!(s.starts_with("std_msgs/Header header\n"));
        assert_eq!(s.matches("MSG: std_msgs/Header\n").count(), 1);
        assert_eq!(s.matches("MSG: builtin_interfaces/Time\n").count(), 1);
        let sep = format!("\n{}\nMSG: ", "=".repeat(80));
        assert_eq!(s.matches(&sep).count(), 2);
        assert!(!s.contains('\r'));
    }

    #[test]
    fn marker_array_schema_names_every_nested_type() {
        let s = MarkerArray::schema();
        for t in [
            "visualization_msgs/Marker",
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "builtin_interfaces/Duration",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
            "std_msgs/ColorRGBA",
            "sensor_msgs/CompressedImage",
            "visualization_msgs/UVCoordinate",
            "visualization_msgs/MeshFile",
        ] {
            assert_eq!(s.matches(&format!("MSG: {t}\n")).count(), 1, "{t}");
        }
        let p = PersonDetectionList::schema();
        assert!(p.contains("MSG: upo_laser_people_msgs/PersonDetection\n"));
        assert!(p.contains("MSG: geometry_msgs/Point\n"));
    }

    #[test]
    fn laser_scan_cdr_layout_is_the_wire_layout() {
        let scan = LaserScan {
            header: Header {
                stamp: Time { sec: 7, nanosec: 9 },
                frame_id: "laser".into(),
            },
            angle_min: -1.0,
            angle_max: 1.0,
            angle_increment: 0.5,
            ranges: vec![1.0, 2.0, 3.0, 4.0, 5.0],
            ..Default::default()
        };
        let bytes = encode(&scan);
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        // stamp (8) + string length 6 ("laser\0") at 8..12, chars 12..18.
        assert_eq!(&bytes[4..8], &7i32.to_le_bytes());
        assert_eq!(&bytes[12..16], &6u32.to_le_bytes());
        assert_eq!(&bytes[16..22], b"laser\0");
        // Pad to 4 after 18 bytes of body: angle_min at body offset 20.
        assert_eq!(&bytes[24..28], &(-1.0f32).to_le_bytes());
        let back: LaserScan = decode(&bytes).unwrap();
        assert_eq!(back, scan);
    }

    #[test]
    fn damaged_bytes_are_errors() {
        let bytes = encode(&LaserScan {
            ranges: vec![1.0; 100],
            ..Default::default()
        });
        assert!(decode::<LaserScan>(&bytes[..2]).is_err());
        assert!(decode::<LaserScan>(&[0, 7, 0, 0, 1, 2]).is_err());
        for cut in 4..bytes.len() {
            assert!(decode::<LaserScan>(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        // A length claiming 2^31 ranges in a short message.
        let mut huge = bytes.clone();
        let at = huge.len() - 4 - 400 - 4;
        huge[at..at + 4].copy_from_slice(&0x8000_0000u32.to_le_bytes());
        assert!(decode::<LaserScan>(&huge).is_err());
    }

    #[test]
    fn time_round_trips_nanoseconds() {
        for ns in [0u64, 1, 999_999_999, 1_700_000_000_123_456_789] {
            assert_eq!(Time::from_nanos(ns).to_nanos(), ns);
        }
        assert_eq!(Time::from_seconds(-3.0), Time::default());
        assert_eq!(Time::from_seconds(1.5).nanosec, 500_000_000);
        // Epoch timestamps come back bit for bit.
        let mut t = 1_700_000_000.0f64;
        for _ in 0..10_000 {
            t += 0.0250001234;
            assert_eq!(Time::from_seconds(t).to_seconds(), t, "{t}");
        }
    }
}
