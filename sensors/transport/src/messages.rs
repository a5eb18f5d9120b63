//! The wire format: ROS 2 messages (`sensor_msgs/Image`, `sensor_msgs/CameraInfo`,
//! `sensor_msgs/Imu` and their parts) in CDR little-endian with the 4-byte encapsulation header,
//! byte for byte what a ROS 2 node (or a Zenoh–ROS 2 bridge) sends, so that standard tooling
//! decodes them. [`encode`] and [`decode`] are the one entry point; field layouts follow the
//! `.msg` definitions (fixed arrays inline, sequences and strings with a u32 length, strings
//! NUL-terminated).

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds of the stamp (s).
    pub sec: i32,
    /// Nanoseconds past `sec` (ns, below 1 000 000 000).
    pub nanosec: u32,
}

impl Time {
    /// A sensor-time stamp from seconds (sim time or device clock).
    pub fn from_seconds(t: f64) -> Self {
        let sec = t.floor();
        let mut nanosec = ((t - sec) * 1e9).round() as u32;
        let mut sec = sec as i32;
        if nanosec >= 1_000_000_000 {
            sec += 1;
            nanosec -= 1_000_000_000;
        }
        Self { sec, nanosec }
    }

    /// The stamp in seconds (s).
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// When the data was acquired, in sensor time (sim time or device clock).
    pub stamp: Time,
    /// Coordinate frame the data is expressed in.
    pub frame_id: String,
}

/// `sensor_msgs/Image`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Acquisition stamp and the camera's frame.
    pub header: Header,
    /// Image height: number of rows (pixels).
    pub height: u32,
    /// Image width: number of columns (pixels).
    pub width: u32,
    /// `rgb8`, `bgr8` or `mono8` here.
    pub encoding: String,
    /// Nonzero if multi-byte pixel values are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixel data, row after row: `step` × `height` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost column of the region (pixels; 0 with the full image).
    pub x_offset: u32,
    /// Top row of the region (pixels; 0 with the full image).
    pub y_offset: u32,
    /// Region height (pixels; 0 means the full image).
    pub height: u32,
    /// Region width (pixels; 0 means the full image).
    pub width: u32,
    /// Whether a rectified region is to be computed from this raw one.
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and camera frame of the images this calibration describes.
    pub header: Header,
    /// Calibrated image height (pixels).
    pub height: u32,
    /// Calibrated image width (pixels).
    pub width: u32,
    /// Distortion model of `d` (e.g. `plumb_bob`, `rational_polynomial`, `equidistant`).
    pub distortion_model: String,
    /// Distortion coefficients, in the order `distortion_model` defines.
    pub d: Vec<f64>,
    /// Intrinsic matrix K of the raw image, 3×3 row-major: `[fx 0 cx; 0 fy cy; 0 0 1]` (pixels).
    pub k: [f64; 9],
    /// Rectification rotation R, 3×3 row-major (identity for a monocular camera).
    pub r: [f64; 9],
    /// Projection matrix P of the rectified image, 3×4 row-major:
    /// `[fx' 0 cx' Tx; 0 fy' cy' Ty; 0 0 1 0]` (pixels; `Tx` = −fx' × baseline for the right eye).
    pub p: [f64; 12],
    /// Horizontal binning factor (0 or 1: none).
    pub binning_x: u32,
    /// Vertical binning factor (0 or 1: none).
    pub binning_y: u32,
    /// Region of interest (all zeros: the full image).
    pub roi: RegionOfInterest,
}

impl CameraInfo {
    /// The message for a rig's eye calibration.
    pub fn from_calibration(c: &bumpstop_models::CameraInfo, header: Header) -> Self {
        Self {
            header,
            height: c.height,
            width: c.width,
            distortion_model: c.distortion_model.to_string(),
            d: c.d.to_vec(),
            k: c.k,
            r: c.r,
            p: c.p,
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        }
    }
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Quaternion {
    /// Vector part, x component.
    pub x: f64,
    /// Vector part, y component.
    pub y: f64,
    /// Vector part, z component.
    pub z: f64,
    /// Scalar part (1 for the identity rotation).
    pub w: f64,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component (unit set by the field that holds it).
    pub x: f64,
    /// y component (unit set by the field that holds it).
    pub y: f64,
    /// z component (unit set by the field that holds it).
    pub z: f64,
}

/// `sensor_msgs/Imu`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    /// Sample stamp and the IMU's frame.
    pub header: Header,
    /// Orientation of the IMU frame as a unit quaternion.
    pub orientation: Quaternion,
    /// Covariance of `orientation` about x, y, z, 3×3 row-major (rad²; all zeros: unknown).
    pub orientation_covariance: [f64; 9],
    /// Angular velocity about the IMU's axes (rad/s).
    pub angular_velocity: Vector3,
    /// Covariance of `angular_velocity`, 3×3 row-major ((rad/s)²; all zeros: unknown).
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration along the IMU's axes, gravity included (m/s²).
    pub linear_acceleration: Vector3,
    /// Covariance of `linear_acceleration`, 3×3 row-major ((m/s²)²; all zeros: unknown).
    pub linear_acceleration_covariance: [f64; 9],
}

impl Imu {
    /// An IMU at rest and level: identity orientation, +g on z, no rotation, covariances
    /// unknown (zero, the ROS convention).
    pub fn level(header: Header) -> Self {
        Self {
            header,
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
            orientation_covariance: [0.0; 9],
            angular_velocity: Vector3::default(),
            angular_velocity_covariance: [0.0; 9],
            linear_acceleration: Vector3 {
                x: 0.0,
                y: 0.0,
                z: bumpstop_models::vehicle::GRAVITY_M_PER_S2,
            },
            linear_acceleration_covariance: [0.0; 9],
        }
    }
}

/// A ROS 2 message type: its name and its `ros2msg` definition (the type's fields, then each
/// nested type after a `===` separator and a `MSG: pkg/Type` line, as rosbag2 and Foxglove read
/// schemas from MCAP files).
pub trait RosMessage: Serialize {
    /// The ROS 2 type name, e.g. `sensor_msgs/msg/Image`.
    const TYPE: &'static str;
    /// The type's `ros2msg` definition, nested types included.
    const DEFINITION: &'static str;
}

/// The `ros2msg` text of each nested type the bus's messages use: one definition per type.
macro_rules! definition_of {
    ("std_msgs/Header") => {
        "builtin_interfaces/Time stamp\nstring frame_id\n"
    };
    ("builtin_interfaces/Time") => {
        "int32 sec\nuint32 nanosec\n"
    };
    ("sensor_msgs/RegionOfInterest") => {
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
    };
    ("geometry_msgs/Quaternion") => {
        "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    };
    ("geometry_msgs/Vector3") => {
        "float64 x\nfloat64 y\nfloat64 z\n"
    };
    ("geometry_msgs/Point") => {
        "float64 x\nfloat64 y\nfloat64 z\n"
    };
    ("geometry_msgs/Polygon") => {
        "geometry_msgs/Point32[] points\n"
    };
    ("geometry_msgs/Point32") => {
        "float32 x\nfloat32 y\nfloat32 z\n"
    };
    ("geometry_msgs/Twist") => {
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
    };
    ("geometry_msgs/Pose") => {
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
    };
}

/// The nested types' definitions, each after a separator and its `MSG:` line.
macro_rules! nested {
    ($($name:tt),*) => {
        concat!($("================================================================================\nMSG: ", $name, "\n", definition_of!($name)),*)
    };
}

impl RosMessage for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
        nested!("std_msgs/Header", "builtin_interfaces/Time")
    );
}

impl RosMessage for CameraInfo {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
        nested!(
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "sensor_msgs/RegionOfInterest"
        )
    );
}

impl RosMessage for Imu {
    const TYPE: &'static str = "sensor_msgs/msg/Imu";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
        nested!(
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3"
        )
    );
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x coordinate (m).
    pub x: f64,
    /// y coordinate (m).
    pub y: f64,
    /// z coordinate (m).
    pub z: f64,
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position of the frame's origin (m).
    pub position: Point,
    /// Orientation as a unit quaternion.
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped`: ground-truth poses.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and the frame the pose is expressed in.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        nested!(
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion"
        )
    );
}

/// `geometry_msgs/PointStamped`: the monitor's output (the rig's vertical displacement in z).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PointStamped {
    /// Stamp and the frame the point is expressed in.
    pub header: Header,
    /// The point (m).
    pub point: Point,
}

impl RosMessage for PointStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PointStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Point point\n",
        nested!(
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Point"
        )
    );
}

/// `geometry_msgs/Point32`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point32 {
    /// x coordinate (in [`PolygonStamped`]: u, pixels).
    pub x: f32,
    /// y coordinate (in [`PolygonStamped`]: v, pixels).
    pub y: f32,
    /// z coordinate (in [`PolygonStamped`]: tip area, pixels).
    pub z: f32,
}

/// `geometry_msgs/Polygon`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Polygon {
    /// The polygon's vertices.
    pub points: Vec<Point32>,
}

/// `geometry_msgs/PolygonStamped`: the cone tips one eye sees in the `projected` camera mode,
/// one point per tip: x = u, y = v (pixels, CameraInfo's convention), z = tip area (pixels).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PolygonStamped {
    /// Stamp of the image the tips were seen in, and the eye's camera frame.
    pub header: Header,
    /// The tips, one point each.
    pub polygon: Polygon,
}

impl RosMessage for PolygonStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PolygonStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Polygon polygon\n",
        nested!(
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Polygon",
            "geometry_msgs/Point32"
        )
    );
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity along the frame's axes (m/s).
    pub linear: Vector3,
    /// Angular velocity about the frame's axes (rad/s).
    pub angular: Vector3,
}

/// `geometry_msgs/TwistStamped`: the vehicle's velocity in its own frame (`base_link`: x
/// forward), `twist.linear.x` its speed over the road.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and the frame the velocity is expressed in.
    pub header: Header,
    /// The velocity.
    pub twist: Twist,
}

impl RosMessage for TwistStamped {
    const TYPE: &'static str = "geometry_msgs/msg/TwistStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        nested!(
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Twist",
            "geometry_msgs/Vector3"
        )
    );
}

/// `std_msgs/String`: the monitor's per-frame quality as JSON.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StringMessage {
    /// The string.
    pub data: String,
}

impl RosMessage for StringMessage {
    const TYPE: &'static str = "std_msgs/msg/String";
    const DEFINITION: &'static str = "string data\n";
}

/// A message that cannot be decoded.
#[derive(Debug, thiserror::Error)]
#[error("cannot decode {type_name} ({bytes} bytes): {message}")]
pub struct DecodeError {
    /// Short name of the type decoded (e.g. `Image`).
    pub type_name: &'static str,
    /// Length of the input (bytes).
    pub bytes: usize,
    /// What the decoder reported.
    pub message: String,
}

/// CDR little-endian with the encapsulation header (0x00 0x01 0x00 0x00).
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    cdr::serialize::<_, _, cdr::CdrLe>(message, cdr::Infinite)
        .expect("ROS 2 message types always serialise")
}

/// Decodes a CDR message of type `T`; truncated, corrupt or wrongly typed bytes are an error, and
/// so are bytes left over after the message beyond the ≤ 3 bytes of final padding some ROS 2
/// middlewares add (a longer message of another type decoded as `T` leaves them).
pub fn decode<T: DeserializeOwned + Serialize>(bytes: &[u8]) -> Result<T, DecodeError> {
    let type_name = std::any::type_name::<T>()
        .rsplit("::")
        .next()
        .unwrap_or("message");
    let err = |message: String| DecodeError {
        type_name,
        bytes: bytes.len(),
        message,
    };
    if bytes.len() < 4 || bytes[..2] != [0x00, 0x01] {
        return Err(err(
            "expected the CDR little-endian encapsulation header 00 01 00 00".into(),
        ));
    }
    // cdr-encoding reads strings and byte sequences as slices of the input, so a length field
    // beyond the message is an error; the `cdr` crate that encodes allocates (and zero-fills)
    // whatever a length field says first: 4 GB for a damaged frame id.
    let (message, used) = cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(&bytes[4..])
        .map_err(|e| err(e.to_string()))?;
    let used = 4 + used;
    if bytes.len() > used + 3 {
        return Err(err(format!(
            "{} bytes left over after the message ({used} bytes)",
            bytes.len() - used
        )));
    }
    Ok(message)
}

/// The ROS 2 types the bus carries, by name (`sensor_msgs/msg/Image`, …).
pub const TYPES: [&str; 8] = [
    Image::TYPE,
    CameraInfo::TYPE,
    Imu::TYPE,
    PoseStamped::TYPE,
    PointStamped::TYPE,
    PolygonStamped::TYPE,
    TwistStamped::TYPE,
    StringMessage::TYPE,
];

/// The `ros2msg` definition of a type the bus carries, by its name.
pub fn definition(type_name: &str) -> Option<&'static str> {
    match type_name {
        Image::TYPE => Some(Image::DEFINITION),
        CameraInfo::TYPE => Some(CameraInfo::DEFINITION),
        Imu::TYPE => Some(Imu::DEFINITION),
        PoseStamped::TYPE => Some(PoseStamped::DEFINITION),
        PointStamped::TYPE => Some(PointStamped::DEFINITION),
        PolygonStamped::TYPE => Some(PolygonStamped::DEFINITION),
        TwistStamped::TYPE => Some(TwistStamped::DEFINITION),
        StringMessage::TYPE => Some(StringMessage::DEFINITION),
        _ => None,
    }
}

/// What is wrong with a message received or read as `type_name`.
#[derive(Debug, thiserror::Error)]
pub enum MessageError {
    /// A type name the bus does not carry.
    #[error("unknown message type {0:?} (expected one of {TYPES:?})")]
    UnknownType(String),
    /// Bytes that do not decode as the type.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// A decoded message whose contents disagree (image size vs header, String without `stamp_ns`).
    #[error("{0}")]
    Inconsistent(String),
}

/// Checks that `bytes` are a well-formed `type_name` message and returns its sensor stamp.
/// Images are also checked for a size that agrees with their header (known encoding, `step` ≥
/// `width` × bytes per pixel, `data` = `step` × `height`).
pub fn check(type_name: &str, bytes: &[u8]) -> Result<Time, MessageError> {
    Ok(match type_name {
        Image::TYPE => {
            let image: Image = decode(bytes)?;
            image.check_size()?;
            image.header.stamp
        }
        CameraInfo::TYPE => decode::<CameraInfo>(bytes)?.header.stamp,
        Imu::TYPE => {
            let imu: Imu = decode(bytes)?;
            imu.header.stamp
        }
        PoseStamped::TYPE => decode::<PoseStamped>(bytes)?.header.stamp,
        PointStamped::TYPE => decode::<PointStamped>(bytes)?.header.stamp,
        PolygonStamped::TYPE => decode::<PolygonStamped>(bytes)?.header.stamp,
        TwistStamped::TYPE => decode::<TwistStamped>(bytes)?.header.stamp,
        StringMessage::TYPE => {
            // The bench's JSON strings carry their stamp (`"stamp_ns"`).
            let m: StringMessage = decode(bytes)?;
            let stamp = serde_json::from_str::<serde_json::Value>(&m.data)
                .ok()
                .and_then(|v| v["stamp_ns"].as_u64())
                .ok_or_else(|| {
                    MessageError::Inconsistent(format!(
                        "std_msgs/String {:?}: expected JSON with a \"stamp_ns\" field",
                        m.data.chars().take(60).collect::<String>()
                    ))
                })?;
            Time::from_nanoseconds(stamp)
        }
        other => return Err(MessageError::UnknownType(other.to_string())),
    })
}

impl Image {
    /// Bytes per pixel of the encodings the bench reads.
    pub fn bytes_per_pixel(encoding: &str) -> Option<u32> {
        match encoding {
            "rgb8" | "bgr8" => Some(3),
            "mono8" => Some(1),
            _ => None,
        }
    }

    /// The size checks of [`check`].
    pub fn check_size(&self) -> Result<(), MessageError> {
        let bad = |m: String| Err(MessageError::Inconsistent(m));
        let Some(bpp) = Self::bytes_per_pixel(&self.encoding) else {
            return bad(format!(
                "image encoding {:?}: expected rgb8, bgr8 or mono8",
                self.encoding
            ));
        };
        if (self.step as u64) < self.width as u64 * bpp as u64 {
            return bad(format!(
                "image step {} is less than width {} × {bpp} bytes",
                self.step, self.width
            ));
        }
        let expected = self.step as u64 * self.height as u64;
        if self.data.len() as u64 != expected {
            return bad(format!(
                "image data has {} bytes, header says {expected} (step {} × height {})",
                self.data.len(),
                self.step,
                self.height
            ));
        }
        Ok(())
    }
}

/// One encoded message as the bus carries it and a recording stores it: its key (topic), type,
/// sensor stamp and CDR bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// The key (topic) it is published under.
    pub topic: String,
    /// ROS 2 type name (`sensor_msgs/msg/Image`, …).
    pub type_name: String,
    /// Sensor stamp of the message.
    pub stamp: Time,
    /// CDR bytes, encapsulation header included.
    pub bytes: Vec<u8>,
}

impl Encoded {
    /// Encodes `message` for `topic`; `stamp` is stored as given.
    pub fn new<T: RosMessage>(topic: impl Into<String>, stamp: Time, message: &T) -> Self {
        Self {
            topic: topic.into(),
            type_name: T::TYPE.to_string(),
            stamp,
            bytes: encode(message),
        }
    }
}

impl Time {
    /// Nanoseconds since the clock's zero (negative stamps clamp to 0).
    pub fn nanoseconds(&self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + self.nanosec as u64
    }

    /// A stamp from nanoseconds since the clock's zero (ns).
    pub fn from_nanoseconds(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// The stamp of a message that begins with a `std_msgs/Header` (images, camera info, IMU,
/// poses, polygons), read from its first bytes without decoding the rest: `None` for bytes too
/// short or not little-endian CDR.
pub fn header_stamp(bytes: &[u8]) -> Option<Time> {
    if bytes.len() < 12 || bytes[..2] != [0x00, 0x01] {
        return None;
    }
    let word = |i: usize| bytes[i..i + 4].try_into().ok();
    Some(Time {
        sec: i32::from_le_bytes(word(4)?),
        nanosec: u32::from_le_bytes(word(8)?),
    })
}

#[cfg(test)]
mod tests;
