//! ROS 2 graphs on Zenoh, as the bench's sinks read them.
//!
//! - **zenoh-bridge-ros2dds** maps the ROS topic `/ns/camera/left/image_raw` to the key
//!   `ns/camera/left/image_raw`: the bench's own keys, carrying the same CDR bytes but no
//!   encoding and no attachment. Sinks take the type from the key
//!   ([`crate::topics::Topics::type_for`]); such samples have no sequence number and are counted
//!   as unsequenced, never as lost.
//! - **rmw_zenoh** (ROS 2's Zenoh middleware) publishes a topic on
//!   `<domain>/<topic>/<dds type>/<type hash>`, e.g.
//!   `0/ns/imu/data/sensor_msgs::msg::dds_::Imu_/RIHS01_…`, with a 33-byte attachment: the
//!   publisher's sequence number (i64 LE), its clock at publishing (i64 LE, ns since the Unix
//!   epoch), then its 16-byte GID as a sequence (length byte 16, then the bytes). A sink told the
//!   domain ([`RmwZenoh`]) subscribes to `<domain>/<ns>/**` and reads every sample as if it had
//!   come on the bench's key, with its type, sequence and send time.

/// Length of rmw_zenoh's attachment.
pub const ATTACHMENT_LEN: usize = 33;

/// The DDS name of a ROS 2 type: `sensor_msgs/msg/Imu` → `sensor_msgs::msg::dds_::Imu_`.
pub fn dds_type(ros_type: &str) -> Option<String> {
    let (package, rest) = ros_type.split_once('/')?;
    let (kind, name) = rest.split_once('/')?;
    (!package.is_empty() && !kind.is_empty() && !name.is_empty() && !name.contains('/'))
        .then(|| format!("{package}::{kind}::dds_::{name}_"))
}

/// The ROS 2 name of a DDS type: `sensor_msgs::msg::dds_::Imu_` → `sensor_msgs/msg/Imu`.
pub fn ros_type(dds_type: &str) -> Option<String> {
    let mut parts = dds_type.split("::");
    let (package, kind, dds, name) = (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    let name = name.strip_suffix('_')?;
    (parts.next().is_none() && dds == "dds_" && !package.is_empty() && !name.is_empty())
        .then(|| format!("{package}/{kind}/{name}"))
}

/// rmw_zenoh's attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's sequence number of the sample.
    pub sequence: i64,
    /// The publisher's clock when it published (ns since the Unix epoch).
    pub source_time_ns: i64,
    /// The publisher's 16-byte GID.
    pub gid: [u8; 16],
}

impl Attachment {
    /// Reads the 33 bytes; anything else (another length, a GID length other than 16) is not
    /// rmw_zenoh's.
    pub fn parse(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != ATTACHMENT_LEN || bytes[16] != 16 {
            return None;
        }
        let word = |k: usize| i64::from_le_bytes(bytes[8 * k..8 * k + 8].try_into().expect("8"));
        Some(Self {
            sequence: word(0),
            source_time_ns: word(1),
            gid: bytes[17..].try_into().expect("16 bytes"),
        })
    }
}

/// Reads rmw_zenoh's keys of one ROS domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RmwZenoh {
    /// The ROS domain id: the first segment of its keys.
    pub domain: u32,
}

impl RmwZenoh {
    /// What a sink subscribes to for the bench's namespace `ns` (`<domain>/<ns>/**`).
    pub fn subscription(&self, ns: &str) -> String {
        let ns = ns.trim_matches('/');
        if ns.is_empty() {
            format!("{}/**", self.domain)
        } else {
            format!("{}/{ns}/**", self.domain)
        }
    }

    /// The topic (without its leading slash, so the bench's key) and the ROS 2 type of a key of
    /// this domain; `None` for a key of another domain or another shape.
    pub fn topic_and_type(&self, key: &str) -> Option<(String, String)> {
        let rest = key.strip_prefix(&format!("{}/", self.domain))?;
        let (rest, _type_hash) = rest.rsplit_once('/')?;
        let (topic, dds) = rest.rsplit_once('/')?;
        Some((topic.to_string(), ros_type(dds)?)).filter(|(t, _)| !t.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_map_both_ways() {
        assert_eq!(
            dds_type("sensor_msgs/msg/Imu").as_deref(),
            Some("sensor_msgs::msg::dds_::Imu_")
        );
        assert_eq!(
            ros_type("geometry_msgs::msg::dds_::PolygonStamped_").as_deref(),
            Some("geometry_msgs/msg/PolygonStamped")
        );
        assert_eq!(ros_type("std_msgs::msg::String"), None);
        assert_eq!(ros_type("a::b::dds_::C_::D_"), None);
        assert_eq!(dds_type("Imu"), None);
    }

    #[test]
    fn an_rmw_zenoh_key_gives_the_bench_key_and_type() {
        let r = RmwZenoh { domain: 7 };
        assert_eq!(r.subscription("/bumpstop/"), "7/bumpstop/**");
        let key = "7/bumpstop/imu/data/sensor_msgs::msg::dds_::Imu_/RIHS01_\
                   0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";
        assert_eq!(
            r.topic_and_type(key),
            Some(("bumpstop/imu/data".into(), "sensor_msgs/msg/Imu".into()))
        );
        // Humble's rmw_zenoh says it has no hash.
        assert_eq!(
            r.topic_and_type("7/chatter/std_msgs::msg::dds_::String_/TypeHashNotSupported"),
            Some(("chatter".into(), "std_msgs/msg/String".into()))
        );
        assert_eq!(
            r.topic_and_type("8/chatter/std_msgs::msg::dds_::String_/x"),
            None
        );
        assert_eq!(r.topic_and_type("7/bumpstop/imu/data"), None);
    }

    #[test]
    fn the_attachment_is_read_field_by_field() {
        let mut bytes = Vec::new();
        bytes.extend(42i64.to_le_bytes());
        bytes.extend(1_700_000_000_123_456_789i64.to_le_bytes());
        bytes.push(16);
        bytes.extend(1..=16u8);
        let a = Attachment::parse(&bytes).unwrap();
        assert_eq!(a.sequence, 42);
        assert_eq!(a.source_time_ns, 1_700_000_000_123_456_789);
        assert_eq!(a.gid[15], 16);
        assert_eq!(Attachment::parse(&bytes[..32]), None);
        bytes[16] = 8;
        assert_eq!(Attachment::parse(&bytes), None);
    }
}
