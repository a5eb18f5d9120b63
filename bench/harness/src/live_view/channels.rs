//! The live view's channels: their topics, schemas and message encodings, the one list the
//! server advertises, `docs/live-view.md` documents and the layout file may name.

use std::sync::Arc;

use foxglove::{Context, RawChannel, Schema};

/// A channel's topic, schema name and message encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Its topic.
    pub topic: &'static str,
    /// Schema name: a Foxglove schema (`foxglove.CompressedImage`) or one of ours (JSON).
    pub schema: &'static str,
    /// `protobuf` (Foxglove's schemas) or `json` (ours).
    pub encoding: &'static str,
}

const fn protobuf(topic: &'static str, schema: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema,
        encoding: "protobuf",
    }
}

const fn json(topic: &'static str, schema: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema,
        encoding: "json",
    }
}

/// The left eye, JPEG, decimated.
pub const LEFT_IMAGE: ChannelSpec = protobuf("/left/image", "foxglove.CompressedImage");
/// The right eye, JPEG, decimated.
pub const RIGHT_IMAGE: ChannelSpec = protobuf("/right/image", "foxglove.CompressedImage");
/// The left eye's calibration, from its camera info.
pub const LEFT_CALIBRATION: ChannelSpec =
    protobuf("/left/calibration", "foxglove.CameraCalibration");
/// The right eye's calibration.
pub const RIGHT_CALIBRATION: ChannelSpec =
    protobuf("/right/calibration", "foxglove.CameraCalibration");
/// The cone tips the monitor detected in the left eye, with their tracks.
pub const LEFT_ANNOTATIONS: ChannelSpec =
    protobuf("/left/annotations", "foxglove.ImageAnnotations");
/// The same in the right eye.
pub const RIGHT_ANNOTATIONS: ChannelSpec =
    protobuf("/right/annotations", "foxglove.ImageAnnotations");
/// The rig's vertical displacement by `exact`, mm.
pub const EXACT: ChannelSpec = json("/displacement/exact", "bumpstop.Displacement");
/// By `vision`, mm.
pub const VISION: ChannelSpec = json("/displacement/vision", "bumpstop.Displacement");
/// By `paper`, mm.
pub const PAPER: ChannelSpec = json("/displacement/paper", "bumpstop.Displacement");
/// The simulator's truth, mm from its first pose.
pub const TRUTH: ChannelSpec = json("/displacement/truth", "bumpstop.Displacement");
/// The IMU's rates and accelerations.
pub const IMU: ChannelSpec = json("/imu", "bumpstop.Imu");
/// The monitor's estimate of the camera clock against the IMU's.
pub const CLOCK_OFFSET: ChannelSpec = json("/monitor/clock_offset", "bumpstop.ClockOffset");
/// The running verdict as `<ns>/monitor/diagnosis` carries it.
pub const VERDICT: ChannelSpec = json("/monitor/verdict", "bumpstop.Verdict");
/// The running verdict's ratio of each part to the baseline, with its interval, by corner.
pub const CORNERS: ChannelSpec = json("/monitor/corners", "bumpstop.Corners");
/// Which parts the simulated car has (`<ns>/truth/parts`).
pub const PARTS: ChannelSpec = json("/truth/parts", "bumpstop.Parts");
/// The car, the road and the cones.
pub const SCENE: ChannelSpec = protobuf("/scene", "foxglove.SceneUpdate");
/// The rig in the world (truth), the eyes on the rig.
pub const TRANSFORMS: ChannelSpec = protobuf("/tf", "foxglove.FrameTransforms");

/// What the view sent and dropped so far, once a second.
pub const STATS: ChannelSpec = json("/view/stats", "bumpstop.ViewStats");

/// Every channel, as advertised.
pub const ALL: [ChannelSpec; 18] = [
    LEFT_IMAGE,
    RIGHT_IMAGE,
    LEFT_CALIBRATION,
    RIGHT_CALIBRATION,
    LEFT_ANNOTATIONS,
    RIGHT_ANNOTATIONS,
    EXACT,
    VISION,
    PAPER,
    TRUTH,
    IMU,
    CLOCK_OFFSET,
    VERDICT,
    CORNERS,
    PARTS,
    SCENE,
    TRANSFORMS,
    STATS,
];

/// The JSON schema of one of our JSON channels: an object with these numeric or free fields.
fn json_schema(schema: &str) -> &'static str {
    match schema {
        "bumpstop.Displacement" => {
            r#"{"type":"object","properties":{"stamp_ns":{"type":"integer"},"z_mm":{"type":"number"}}}"#
        }
        "bumpstop.Imu" => {
            r#"{"type":"object","properties":{"stamp_ns":{"type":"integer"},"angular_velocity":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"linear_acceleration":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}}}"#
        }
        "bumpstop.ClockOffset" => {
            r#"{"type":"object","properties":{"stamp_ns":{"type":"integer"},"estimate_ms":{"type":"number"},"sd_ms":{"type":"number"},"applied_ms":{"type":"number"},"applied":{"type":"boolean"}}}"#
        }
        "bumpstop.ViewStats" => {
            r#"{"type":"object","properties":{"stamp_ns":{"type":"integer"},"frames_sent":{"type":"integer"},"frames_dropped":{"type":"integer"},"clients":{"type":"integer"}}}"#
        }
        _ => r#"{"type":"object"}"#,
    }
}

/// The channels, opened on one context.
#[derive(Debug)]
pub struct Channels {
    raw: Vec<(ChannelSpec, Arc<RawChannel>)>,
}

impl Channels {
    /// Every channel of [`ALL`] on `context`.
    pub fn open(context: &Arc<Context>) -> Result<Self, foxglove::FoxgloveError> {
        let mut raw = Vec::with_capacity(ALL.len());
        for spec in ALL {
            let schema = match spec.encoding {
                "protobuf" => foxglove_schema(spec.schema),
                _ => Some(Schema::new(
                    spec.schema,
                    "jsonschema",
                    json_schema(spec.schema).as_bytes().to_vec(),
                )),
            };
            let channel = context
                .channel_builder(spec.topic)
                .message_encoding(spec.encoding)
                .schema(schema)
                .build_raw()?;
            raw.push((spec, channel));
        }
        Ok(Self { raw })
    }

    /// The channel of `spec`.
    pub fn get(&self, spec: ChannelSpec) -> &RawChannel {
        &self
            .raw
            .iter()
            .find(|(s, _)| s.topic == spec.topic)
            .expect("every spec is opened")
            .1
    }

    /// Whether a viewer subscribes to `spec`.
    pub fn wanted(&self, spec: ChannelSpec) -> bool {
        self.get(spec).has_sinks()
    }

    /// `bytes` on `spec`'s channel, logged at sensor time `stamp_ns`.
    pub fn log(&self, spec: ChannelSpec, stamp_ns: u64, bytes: &[u8]) {
        self.get(spec).log_with_meta(
            bytes,
            foxglove::PartialMetadata {
                log_time: Some(stamp_ns),
            },
        );
    }

    /// A Foxglove message on `spec`'s channel, when a viewer subscribes to it.
    pub fn log_message<M: foxglove::Encode>(&self, spec: ChannelSpec, stamp_ns: u64, m: &M) {
        if !self.wanted(spec) {
            return;
        }
        let mut buf = Vec::with_capacity(m.encoded_len().unwrap_or(256));
        if m.encode(&mut buf).is_ok() {
            self.log(spec, stamp_ns, &buf);
        }
    }

    /// A JSON value on `spec`'s channel, when a viewer subscribes to it.
    pub fn log_json(&self, spec: ChannelSpec, stamp_ns: u64, value: &serde_json::Value) {
        if self.wanted(spec) {
            self.log(spec, stamp_ns, value.to_string().as_bytes());
        }
    }
}

/// The schema of a Foxglove message by name.
fn foxglove_schema(name: &str) -> Option<Schema> {
    use foxglove::Encode;
    use foxglove::messages::*;
    match name {
        "foxglove.CompressedImage" => CompressedImage::get_schema(),
        "foxglove.CameraCalibration" => CameraCalibration::get_schema(),
        "foxglove.ImageAnnotations" => ImageAnnotations::get_schema(),
        "foxglove.SceneUpdate" => SceneUpdate::get_schema(),
        "foxglove.FrameTransforms" => FrameTransforms::get_schema(),
        _ => None,
    }
}

/// The topics a Foxglove layout (the app's exported JSON) names, anywhere in it: every string
/// value or object key that starts with `/` (panels name topics both ways), with any message
/// path (`.z_mm`, `{…}`) cut off.
pub fn layout_topics(layout: &serde_json::Value) -> Vec<String> {
    fn topic(s: &str, out: &mut Vec<String>) {
        if s.starts_with('/') {
            out.push(s.split(['.', '{', '[']).next().unwrap_or(s).to_string());
        }
    }
    fn walk(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) => topic(s, out),
            serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| {
                topic(k, out);
                walk(x, out);
            }),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(layout, &mut out);
    out.sort();
    out.dedup();
    out
}
