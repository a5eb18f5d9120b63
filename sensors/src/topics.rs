//! Every bus key, built in one place and named like the ROS 2 topic it carries, so that a ROS 2
//! driver behind a Zenoh–ROS 2 bridge, or any Zenoh client, can stand in for the simulator.
//! Each key says its payload; all payloads are CDR (see [`crate::messages`]), stamped in sensor
//! time.

use bumpstop_models::Eye;

/// The keys of one vehicle under namespace `ns` (e.g. `bumpstop`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    ns: String,
}

impl Topics {
    /// `ns` without leading or trailing slashes; an empty namespace puts keys at the root.
    pub fn new(ns: &str) -> Self {
        Self {
            ns: ns.trim_matches('/').to_string(),
        }
    }

    fn key(&self, rest: &str) -> String {
        if self.ns.is_empty() {
            rest.to_string()
        } else {
            format!("{}/{rest}", self.ns)
        }
    }

    fn eye(eye: Eye) -> &'static str {
        match eye {
            Eye::Left => "left",
            Eye::Right => "right",
        }
    }

    /// `sensor_msgs/Image` (rgb8) of one eye: `<ns>/camera/<eye>/image_raw`.
    pub fn image(&self, eye: Eye) -> String {
        self.key(&format!("camera/{}/image_raw", Self::eye(eye)))
    }

    /// `sensor_msgs/CameraInfo` of one eye: `<ns>/camera/<eye>/camera_info`.
    pub fn camera_info(&self, eye: Eye) -> String {
        self.key(&format!("camera/{}/camera_info", Self::eye(eye)))
    }

    /// `sensor_msgs/Imu` at the camera's pitch axis: `<ns>/imu/data`.
    pub fn imu(&self) -> String {
        self.key("imu/data")
    }

    /// Ground truth from the simulator: `<ns>/truth/<what>`.
    pub fn truth(&self, what: &str) -> String {
        self.key(&format!("truth/{}", what.trim_matches('/')))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_read_like_ros_topics() {
        let t = Topics::new("/bumpstop/");
        assert_eq!(t.image(Eye::Left), "bumpstop/camera/left/image_raw");
        assert_eq!(
            t.camera_info(Eye::Right),
            "bumpstop/camera/right/camera_info"
        );
        assert_eq!(t.imu(), "bumpstop/imu/data");
        assert_eq!(t.truth("camera_pose"), "bumpstop/truth/camera_pose");
        assert_eq!(Topics::new("").imu(), "imu/data");
    }
}
