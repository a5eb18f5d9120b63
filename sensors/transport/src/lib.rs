//! The transport every bumpstop source and sink shares, simulated or real: the wire format and
//! where it travels. Nothing here produces or consumes sensor data itself.
//!
//! * [`messages`]: the ROS 2 messages the bench exchanges (images, camera info, IMU, markers,
//!   truth), CDR-encoded, each with its type name and format version.
//! * [`topics`]: every bus key, built by one function per key that says what its payload is.
//! * [`bus`]: Zenoh sessions set up the bench's way — an `Outlet` that publishes, an `Inlet` that
//!   receives a namespace, sequence numbers, latency stamps and the end-of-stream handshake.
//! * [`ros2`]: rmw_zenoh's keys and attachments read as the bench's own.
//! * [`recording`]: MCAP files (ros2msg schemas, CDR, zstd/lz4) written, read and salvaged.
//! * [`calibration_file`]: ROS camera_calibration YAML to and from `CameraInfo`.
//!
//! Depends on `bumpstop-models` only among the project's crates; never on MuJoCo, the sources
//! (`bumpstop-sensors`) or the monitor.

#![warn(missing_docs)]

pub mod bus;
pub mod calibration_file;
pub mod messages;
pub mod recording;
pub mod ros2;
pub mod topics;
