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

    /// The namespace, without slashes at its ends.
    pub fn namespace(&self) -> &str {
        &self.ns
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

    /// `geometry_msgs/PolygonStamped` of one eye's cone tips in the `projected` camera mode:
    /// `<ns>/camera/<eye>/markers`.
    pub fn markers(&self, eye: Eye) -> String {
        self.key(&format!("camera/{}/markers", Self::eye(eye)))
    }

    /// `sensor_msgs/Imu` at the camera's pitch axis: `<ns>/imu/data`.
    pub fn imu(&self) -> String {
        self.key("imu/data")
    }

    /// Ground truth from the simulator: `<ns>/truth/<what>`.
    pub fn truth(&self, what: &str) -> String {
        self.key(&format!("truth/{}", what.trim_matches('/')))
    }

    /// The true camera pose (`geometry_msgs/PoseStamped`, world frame).
    pub fn camera_pose(&self) -> String {
        self.truth("camera_pose")
    }

    /// Which parts the simulated car has (`std_msgs/String`, JSON: `stamp_ns` and each part's
    /// ratio to nominal by corner, FL FR RL RR: `spring`, `damper`, `tire`), published at the
    /// drive's start and whenever a developing fault changes a part, when the scenario has
    /// faults: `<ns>/truth/parts`.
    pub fn parts(&self) -> String {
        self.truth("parts")
    }

    /// Where the simulated car's wheels are (`std_msgs/String`, JSON: `stamp_ns`, `travel_m`
    /// the distance driven, `wheel_z_m` each hub's rise from equilibrium and `road_m` the road
    /// under each tire, FL FR RL RR), at the camera's rate: `<ns>/truth/wheels`.
    pub fn wheels(&self) -> String {
        self.truth("wheels")
    }

    /// The vehicle's velocity (`geometry_msgs/TwistStamped`, frame `base_link`: x forward;
    /// `twist.linear.x` the speed over the road, m/s), at the camera's rate from the simulator,
    /// or from a rig's CAN or GNSS: `<ns>/vehicle/twist`. The analysis commands take the drive's
    /// speed from it where `--speed-kmh` is not given.
    pub fn twist(&self) -> String {
        self.key("vehicle/twist")
    }

    /// The monitor's output of one method (`geometry_msgs/PointStamped`, the rig's vertical
    /// displacement in `point.z`, metres): `<ns>/monitor/<method>/displacement`.
    pub fn displacement(&self, method: &str) -> String {
        self.key(&format!("monitor/{method}/displacement"))
    }

    /// The monitor's per-frame quality (`std_msgs/String`, JSON: stamp, markers, flags), also
    /// for frames without a displacement: `<ns>/monitor/quality`.
    pub fn quality(&self) -> String {
        self.key("monitor/quality")
    }

    /// The monitor's running fault verdict (`std_msgs/String`, JSON: the verdict, its test and
    /// the window it rests on): `<ns>/monitor/diagnosis`.
    pub fn diagnosis(&self) -> String {
        self.key("monitor/diagnosis")
    }

    /// The bench's own control key: a source's end-of-stream summary (JSON).
    pub fn end_of_stream(&self) -> String {
        self.key("bench/end_of_stream")
    }

    /// The liveliness token of a bench sink (record, monitor) with Zenoh id `zid`.
    pub fn sink(&self, zid: &str) -> String {
        self.key(&format!("bench/sink/{zid}"))
    }

    /// Where a sink acknowledges end of stream `stream` once it holds every earlier message.
    pub fn ack(&self, stream: &str, zid: &str) -> String {
        self.key(&format!("bench/ack/{stream}/{zid}"))
    }

    /// Whether `key` is one of the bench's own control keys rather than a sensor's.
    pub fn is_control(&self, key: &str) -> bool {
        key.starts_with(&self.key("bench/"))
    }

    /// Every key of the namespace.
    pub fn everything(&self) -> String {
        self.key("**")
    }

    /// The message type a key carries by its name, for publishers that do not say it in the
    /// sample's encoding (e.g. a ROS 2 bridge).
    pub fn type_for(key: &str) -> Option<&'static str> {
        use crate::messages::{
            CameraInfo, Image, Imu, PointStamped, PolygonStamped, PoseStamped, RosMessage,
            StringMessage, TwistStamped,
        };
        if key.ends_with("/image_raw") || key == "image_raw" {
            Some(Image::TYPE)
        } else if key.ends_with("/camera_info") || key == "camera_info" {
            Some(CameraInfo::TYPE)
        } else if key.ends_with("imu/data") {
            Some(Imu::TYPE)
        } else if key.ends_with("truth/camera_pose") {
            Some(PoseStamped::TYPE)
        } else if key.ends_with("monitor/quality")
            || key.ends_with("monitor/diagnosis")
            || key.ends_with("truth/parts")
            || key.ends_with("truth/wheels")
        {
            Some(StringMessage::TYPE)
        } else if key.ends_with("/displacement") {
            Some(PointStamped::TYPE)
        } else if key.ends_with("/markers") {
            Some(PolygonStamped::TYPE)
        } else if key.ends_with("vehicle/twist") {
            Some(TwistStamped::TYPE)
        } else {
            None
        }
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
        assert_eq!(t.everything(), "bumpstop/**");
        assert_eq!(Topics::new("").everything(), "**");
        assert_eq!(
            Topics::type_for(&t.image(Eye::Right)),
            Some("sensor_msgs/msg/Image")
        );
        assert_eq!(Topics::type_for(&t.imu()), Some("sensor_msgs/msg/Imu"));
        assert_eq!(t.twist(), "bumpstop/vehicle/twist");
        assert_eq!(
            Topics::type_for(&t.twist()),
            Some("geometry_msgs/msg/TwistStamped")
        );
        assert_eq!(Topics::type_for(&t.end_of_stream()), None);
    }
}
