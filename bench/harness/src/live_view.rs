//! The live view: a Foxglove WebSocket server (the protocol Foxglove's app and foxglove_bridge
//! speak) that shows a run as it goes — the eyes with the monitor's cone tips drawn on them,
//! each method's displacement against the truth, the IMU, the car in 3D and the running
//! verdict. Commands switch it on (`--foxglove`) and hand it what passes through them: the bus's
//! messages ([`LiveView::see`]) and, in the monitor, its samples, tips and verdicts.
//!
//! It never holds the run up: frames are decimated and JPEG-compressed on a thread of their own
//! (a frame that finds it busy is dropped and counted), every channel is skipped while no
//! viewer subscribes to it, and the server keeps at most [`BACKLOG`] messages per viewer,
//! dropping the oldest for one that stops reading.

pub mod channels;
mod images;
pub mod scene;
pub mod viewer;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use bumpstop_models::{Eye, Scenario};
use bumpstop_monitor::{ClockOffset, FrameMarkers, Sample, UsedBy};
use bumpstop_transport::messages::{
    CameraInfo, Imu, PointStamped, PolygonStamped, PoseStamped, StringMessage, decode, header_stamp,
};
use bumpstop_transport::topics::Topics;
use foxglove::messages::{
    CameraCalibration, CircleAnnotation, Color, ImageAnnotations, Point2, TextAnnotation,
};
use serde_json::json;

use channels::{ChannelSpec, Channels};
use scene::SceneModel;

/// Where the view listens unless told: loopback only.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";
/// Stereo pairs shown per second of sensor time unless told.
pub const DEFAULT_PAIRS_PER_S: f64 = 10.0;
/// Messages the server queues per viewer; beyond, it drops the oldest.
pub const BACKLOG: usize = 256;
/// Sensor time between re-sends of the scene and the view's counts, ns (a viewer that joins
/// late sees them within this).
const EVERY_NS: u64 = 1_000_000_000;
/// Sensor time between truths shown (the rig's pose and displacement), ns: 100 Hz.
const TRUTH_EVERY_NS: u64 = 10_000_000;
/// Sensor time between the wheels shown, ns: 30 Hz.
const WHEELS_EVERY_NS: u64 = 33_333_333;

/// How the view is set up.
#[derive(Debug, Clone)]
pub struct LiveViewSettings {
    /// The address it listens on.
    pub address: SocketAddr,
    /// Stereo pairs shown per second of sensor time.
    pub pairs_per_s: f64,
}

impl LiveViewSettings {
    /// Settings for `--foxglove [HOST:PORT]`: `address` as given (none: [`DEFAULT_ADDRESS`]).
    pub fn parse(address: Option<&str>) -> Result<Self, LiveViewError> {
        let text = address.unwrap_or(DEFAULT_ADDRESS);
        let address = text.parse().map_err(|_| LiveViewError::Address {
            given: text.to_string(),
        })?;
        Ok(Self {
            address,
            pairs_per_s: DEFAULT_PAIRS_PER_S,
        })
    }
}

/// Why the view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveViewError {
    /// `--foxglove` was not an address.
    #[error("--foxglove {given}: expected HOST:PORT with an IP address, e.g. 127.0.0.1:8765")]
    Address {
        /// What was given.
        given: String,
    },
    /// The server could not listen there.
    #[error("--foxglove {address}: cannot listen there: {reason}")]
    Listen {
        /// The address.
        address: SocketAddr,
        /// Why (the port is in use, the address is not this machine's).
        reason: String,
    },
    /// The encoder thread could not start.
    #[error("--foxglove: cannot start the image encoder: {0}")]
    Thread(#[from] std::io::Error),
}

/// What the view sent and dropped, for the command's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LiveViewCounts {
    /// Frames JPEG-compressed and sent.
    pub frames_sent: u64,
    /// Frames dropped because the encoder was behind.
    pub frames_dropped: u64,
    /// Frames in an encoding the view does not convert.
    pub frames_unshown: u64,
    /// Viewers connected when it stopped.
    pub viewers: usize,
}

/// The running view.
pub struct LiveView {
    /// The channels' context; the server holds it only weakly.
    _context: Arc<foxglove::Context>,
    topics: Topics,
    channels: Arc<Channels>,
    server: Option<foxglove::WebSocketServerHandle>,
    encoder: images::Encoder,
    scene: SceneModel,
    period_ns: u64,
    /// Per eye: the next stamp a frame is shown at, and the annotations' own.
    next_frame_ns: [u64; 2],
    next_marks_ns: [u64; 2],
    next_scene_ns: u64,
    next_truth_ns: u64,
    next_calibration_ns: [u64; 2],
    /// The truth's first height, the zero of its displacement.
    truth_zero_m: Option<f64>,
    /// Whether the bus carries the wheels' truth (then it poses them).
    wheel_truth: bool,
    next_wheels_ns: u64,
    /// The newest truth stamp ([`Self::new_drive_at`]).
    newest_truth_ns: u64,
    port: u16,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView")
            .field("port", &self.port)
            .finish_non_exhaustive()
    }
}

impl LiveView {
    /// Starts the server for the run under `topics`' namespace; `scenario` draws the car (and,
    /// with `road`, its road and cones). Fails before anything is sent when the address is
    /// taken or not this machine's.
    pub fn start(
        settings: &LiveViewSettings,
        topics: Topics,
        scenario: &Scenario,
        road: bool,
    ) -> Result<Self, LiveViewError> {
        let context = foxglove::Context::new();
        let channels = Arc::new(Channels::open(&context).map_err(|e| LiveViewError::Listen {
            address: settings.address,
            reason: e.to_string(),
        })?);
        let server = foxglove::WebSocketServer::new()
            .name("bumpstop")
            .bind(settings.address.ip().to_string(), settings.address.port())
            .context(&context)
            .message_backlog_size(BACKLOG)
            .start_blocking()
            .map_err(|e| LiveViewError::Listen {
                address: settings.address,
                reason: match e {
                    foxglove::FoxgloveError::Bind(io) => io.to_string(),
                    other => other.to_string(),
                },
            })?;
        let port = server.port();
        let encoder = images::Encoder::start(channels.clone())?;
        Ok(Self {
            _context: context,
            topics,
            channels,
            server: Some(server),
            encoder,
            scene: SceneModel::new(scenario, road),
            period_ns: (1e9 / settings.pairs_per_s.max(1e-3)) as u64,
            next_frame_ns: [0; 2],
            next_marks_ns: [0; 2],
            next_scene_ns: 0,
            next_truth_ns: 0,
            next_calibration_ns: [0; 2],
            truth_zero_m: None,
            newest_truth_ns: 0,
            wheel_truth: false,
            next_wheels_ns: 0,
            port,
        })
    }

    /// The port it listens on (the one asked for, or the one picked for port 0).
    pub fn port(&self) -> u16 {
        self.port
    }

    /// One of the bus's messages under the view's namespace (a sensor's, the truth's, or the
    /// monitor's output read back from a recording); other keys are ignored.
    pub fn see(&mut self, topic: &str, bytes: &[u8]) {
        let t = &self.topics;
        for eye in [Eye::Left, Eye::Right] {
            let k = eye.index();
            if topic == t.image(eye) {
                let Some(stamp) = header_stamp(bytes).map(|s| s.nanoseconds()) else {
                    return;
                };
                let spec = [channels::LEFT_IMAGE, channels::RIGHT_IMAGE][k];
                if stamp >= self.next_frame_ns[k] && self.channels.wanted(spec) {
                    self.next_frame_ns[k] = stamp + self.period_ns;
                    self.encoder.offer(eye, stamp, bytes);
                }
                return;
            }
            if topic == t.camera_info(eye) {
                let stamp = header_or_zero(bytes);
                if stamp >= self.next_calibration_ns[k]
                    && let Ok(info) = decode::<CameraInfo>(bytes)
                {
                    self.next_calibration_ns[k] = stamp + EVERY_NS;
                    self.calibration(eye, &info);
                }
                return;
            }
            if topic == t.markers(eye) {
                if let Ok(m) = decode::<PolygonStamped>(bytes) {
                    self.projected_tips(eye, &m);
                }
                return;
            }
        }
        if topic == t.imu() {
            if !self.channels.wanted(channels::IMU) {
                return;
            }
            if let Ok(imu) = decode::<Imu>(bytes) {
                let (w, a) = (imu.angular_velocity, imu.linear_acceleration);
                let stamp = imu.header.stamp.nanoseconds();
                self.channels.log_json(
                    channels::IMU,
                    stamp,
                    &json!({
                        "stamp_ns": stamp,
                        "angular_velocity": {"x": w.x, "y": w.y, "z": w.z},
                        "linear_acceleration": {"x": a.x, "y": a.y, "z": a.z},
                    }),
                );
            }
        } else if topic == t.camera_pose() {
            self.new_drive_at(header_or_zero(bytes));
            let watched = [
                channels::TRUTH,
                channels::TRANSFORMS,
                channels::SCENE,
                channels::STATS,
            ]
            .into_iter()
            .any(|c| self.channels.wanted(c));
            // The first pose is the truth's zero, watched or not.
            if (watched || self.truth_zero_m.is_none())
                && let Ok(p) = decode::<PoseStamped>(bytes)
            {
                self.truth(&p);
            }
        } else if topic == t.wheels() {
            if self.channels.wanted(channels::SCENE)
                && let Ok(m) = decode::<StringMessage>(bytes)
            {
                self.wheels(&m.data);
            }
        } else if topic == t.parts() {
            if let Ok(m) = decode::<StringMessage>(bytes) {
                self.json_text(channels::PARTS, header_or_zero(bytes), &m.data);
            }
        } else if topic == t.diagnosis() {
            if let Ok(m) = decode::<StringMessage>(bytes) {
                self.verdict(&m.data);
            }
        } else {
            for (method, spec) in [
                ("exact", channels::EXACT),
                ("vision", channels::VISION),
                ("paper", channels::PAPER),
            ] {
                if topic == t.displacement(method) {
                    if let Ok(p) = decode::<PointStamped>(bytes) {
                        self.displacement(spec, p.header.stamp.nanoseconds(), p.point.z);
                    }
                    return;
                }
            }
        }
    }

    /// The monitor's samples: each method's displacement.
    pub fn samples(&mut self, samples: &[Sample]) {
        for s in samples {
            for (spec, z) in [
                (channels::EXACT, s.exact_m),
                (channels::VISION, s.vision_m),
                (channels::PAPER, s.paper_m),
            ] {
                if let Some(z) = z {
                    self.displacement(spec, s.stamp_ns, z);
                }
            }
        }
    }

    /// The monitor's tips of decoupled frames, drawn on the eyes at the frames' rate shown.
    pub fn frame_markers(&mut self, frames: &[FrameMarkers]) {
        for f in frames {
            for k in 0..2 {
                let spec = [channels::LEFT_ANNOTATIONS, channels::RIGHT_ANNOTATIONS][k];
                if f.stamp_ns < self.next_marks_ns[k] || !self.channels.wanted(spec) {
                    continue;
                }
                self.next_marks_ns[k] = f.stamp_ns + self.period_ns;
                let tips: Vec<Tip> = f.eyes[k]
                    .iter()
                    .map(|t| Tip {
                        u: t.u,
                        v: t.v,
                        track: t.track,
                        used: t.used,
                    })
                    .collect();
                let a = annotations(f.stamp_ns, &tips, f.handover);
                self.channels.log_message(spec, f.stamp_ns, &a);
            }
        }
    }

    /// The monitor's clock-offset estimate at `stamp_ns`.
    pub fn clock_offset(&mut self, stamp_ns: u64, c: &ClockOffset) {
        self.channels.log_json(
            channels::CLOCK_OFFSET,
            stamp_ns,
            &json!({
                "stamp_ns": stamp_ns,
                "estimate_ms": c.estimate_ms,
                "sd_ms": c.sd_ms,
                "applied_ms": c.applied_ms,
                "applied": c.applied,
            }),
        );
    }

    /// A running verdict (its JSON, as `<ns>/monitor/diagnosis` carries it), and each part's
    /// ratio by corner.
    pub fn verdict(&mut self, verdict_json: &str) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(verdict_json) else {
            return;
        };
        let end_s = v["window"]["end_s"].as_f64().unwrap_or(0.0);
        let stamp = (end_s.max(0.0) * 1e9) as u64;
        self.channels.log_json(channels::VERDICT, stamp, &v);
        if let Some(candidates) = v["candidates"].as_array() {
            let mut corners = serde_json::Map::new();
            corners.insert("stamp_ns".into(), json!(stamp));
            for c in candidates {
                let (Some(corner), Some(part)) = (c["corner"].as_str(), c["component"].as_str())
                else {
                    continue;
                };
                let entry = corners
                    .entry(corner.to_string())
                    .or_insert_with(|| json!({}));
                entry[part] = json!({
                    "ratio": c["ratio"],
                    "low": c["ratio_interval"][0],
                    "high": c["ratio_interval"][1],
                });
            }
            self.channels.log_json(
                channels::CORNERS,
                stamp,
                &serde_json::Value::Object(corners),
            );
        }
    }

    /// What the view sent and dropped so far.
    pub fn counts(&self) -> LiveViewCounts {
        let c = &self.encoder.counts;
        LiveViewCounts {
            frames_sent: c.sent.load(Ordering::Relaxed),
            frames_dropped: c.dropped.load(Ordering::Relaxed),
            frames_unshown: c.unshown.load(Ordering::Relaxed),
            viewers: self.server.as_ref().map_or(0, |s| s.client_count()),
        }
    }

    /// Stops the server once the frames queued are sent; what it sent and dropped.
    pub fn stop(mut self) -> LiveViewCounts {
        self.encoder.stop();
        let counts = self.counts();
        self.shut();
        counts
    }

    /// Stops the encoder (what is queued is sent) and the server, once.
    fn shut(&mut self) {
        self.encoder.stop();
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }

    fn displacement(&self, spec: ChannelSpec, stamp_ns: u64, z_m: f64) {
        self.channels.log_json(
            spec,
            stamp_ns,
            &json!({"stamp_ns": stamp_ns, "z_mm": z_m * 1e3}),
        );
    }

    fn json_text(&self, spec: ChannelSpec, stamp_ns: u64, text: &str) {
        if self.channels.wanted(spec) && serde_json::from_str::<serde_json::Value>(text).is_ok() {
            self.channels.log(spec, stamp_ns, text.as_bytes());
        }
    }

    /// A truth stamped at `stamp_ns`: one much older than the newest starts a new drive (the
    /// demo's next speed), whose frames, tips, scene and zero start afresh.
    fn new_drive_at(&mut self, stamp_ns: u64) {
        if stamp_ns + EVERY_NS < self.newest_truth_ns {
            self.next_frame_ns = [0; 2];
            self.next_marks_ns = [0; 2];
            self.next_scene_ns = 0;
            self.next_truth_ns = 0;
            self.next_calibration_ns = [0; 2];
            self.next_wheels_ns = 0;
            self.truth_zero_m = None;
        }
        self.newest_truth_ns = stamp_ns;
    }

    /// The wheels' truth (its JSON), shown at most [`WHEELS_EVERY_NS`] apart.
    fn wheels(&mut self, json: &str) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(json) else {
            return;
        };
        let (Some(stamp), Some(travel), Some(z)) = (
            v["stamp_ns"].as_u64(),
            v["travel_m"].as_f64(),
            v["wheel_z_m"].as_array(),
        ) else {
            return;
        };
        let z: Vec<f64> = z.iter().filter_map(|x| x.as_f64()).collect();
        let Ok(z) = <[f64; 4]>::try_from(z) else {
            return;
        };
        if !self.wheel_truth {
            // The body stops carrying fixed wheels from its next update on.
            self.wheel_truth = true;
            self.next_scene_ns = 0;
        }
        if stamp < self.next_wheels_ns {
            return;
        }
        self.next_wheels_ns = stamp + WHEELS_EVERY_NS;
        self.channels
            .log_message(channels::SCENE, stamp, &self.scene.wheels(stamp, travel, z));
    }

    fn truth(&mut self, p: &PoseStamped) {
        let stamp = p.header.stamp.nanoseconds();
        if stamp < self.next_truth_ns {
            return;
        }
        self.next_truth_ns = stamp + TRUTH_EVERY_NS;
        let (x, q) = (p.pose.position, p.pose.orientation);
        let zero = *self.truth_zero_m.get_or_insert(x.z);
        self.displacement(channels::TRUTH, stamp, x.z - zero);
        self.channels.log_message(
            channels::TRANSFORMS,
            stamp,
            &self
                .scene
                .transforms(stamp, [x.x, x.y, x.z], [q.w, q.x, q.y, q.z]),
        );
        if stamp >= self.next_scene_ns {
            self.next_scene_ns = stamp + EVERY_NS;
            let fixed_wheels = !self.wheel_truth;
            self.channels.log_message(
                channels::SCENE,
                stamp,
                &self.scene.update(stamp, fixed_wheels),
            );
            let c = self.counts();
            self.channels.log_json(
                channels::STATS,
                stamp,
                &json!({
                    "stamp_ns": stamp,
                    "frames_sent": c.frames_sent,
                    "frames_dropped": c.frames_dropped,
                    "clients": c.viewers,
                }),
            );
        }
    }

    fn calibration(&self, eye: Eye, info: &CameraInfo) {
        let spec = [channels::LEFT_CALIBRATION, channels::RIGHT_CALIBRATION][eye.index()];
        let stamp = info.header.stamp.nanoseconds();
        let msg = CameraCalibration {
            timestamp: scene::stamp(stamp),
            frame_id: scene::EYES[eye.index()].into(),
            width: info.width,
            height: info.height,
            distortion_model: info.distortion_model.clone(),
            d: info.d.clone(),
            k: info.k.to_vec(),
            r: info.r.to_vec(),
            p: info.p.to_vec(),
        };
        self.channels.log_message(spec, stamp, &msg);
    }

    /// The projected camera's tips (no image, no tracks): drawn at the frames' rate shown.
    fn projected_tips(&mut self, eye: Eye, m: &PolygonStamped) {
        let k = eye.index();
        let spec = [channels::LEFT_ANNOTATIONS, channels::RIGHT_ANNOTATIONS][k];
        let stamp = m.header.stamp.nanoseconds();
        if stamp < self.next_marks_ns[k] || !self.channels.wanted(spec) {
            return;
        }
        self.next_marks_ns[k] = stamp + self.period_ns;
        let tips: Vec<Tip> = m
            .polygon
            .points
            .iter()
            .map(|p| Tip {
                u: p.x as f64,
                v: p.y as f64,
                track: None,
                used: UsedBy::default(),
            })
            .collect();
        self.channels
            .log_message(spec, stamp, &annotations(stamp, &tips, false));
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shut();
    }
}

/// A frame's stamp from its header, or 0.
fn header_or_zero(bytes: &[u8]) -> u64 {
    header_stamp(bytes).map_or(0, |s| s.nanoseconds())
}

/// A tip as drawn.
struct Tip {
    u: f64,
    v: f64,
    track: Option<u64>,
    used: UsedBy,
}

/// Circles on the tips — green: a method measures by its track; blue: on a track no method uses;
/// orange: seen in this eye only — each track's id beside it with the methods using it (`e`
/// exact, `v` vision, `p` paper), and a note when a filter handed over.
fn annotations(stamp_ns: u64, tips: &[Tip], handover: bool) -> ImageAnnotations {
    let ts = scene::stamp(stamp_ns);
    let colour = |r, g, b| Some(Color { r, g, b, a: 1.0 });
    let of = |t: &Tip| match (t.track, t.used) {
        (None, _) => colour(1.0, 0.55, 0.0),
        (
            Some(_),
            UsedBy {
                exact: false,
                vision: false,
                paper: false,
            },
        ) => colour(0.3, 0.6, 1.0),
        _ => colour(0.1, 0.9, 0.2),
    };
    let circles = tips
        .iter()
        .map(|t| CircleAnnotation {
            timestamp: ts,
            position: Some(Point2 { x: t.u, y: t.v }),
            diameter: 10.0,
            thickness: 2.0,
            fill_color: None,
            outline_color: of(t),
            metadata: Vec::new(),
        })
        .collect();
    let mut texts: Vec<TextAnnotation> = tips
        .iter()
        .filter_map(|t| {
            let id = t.track?;
            let methods: String = [
                (t.used.exact, 'e'),
                (t.used.vision, 'v'),
                (t.used.paper, 'p'),
            ]
            .into_iter()
            .filter_map(|(on, c)| on.then_some(c))
            .collect();
            Some(TextAnnotation {
                timestamp: ts,
                position: Some(Point2 {
                    x: t.u + 7.0,
                    y: t.v - 7.0,
                }),
                text: if methods.is_empty() {
                    id.to_string()
                } else {
                    format!("{id} {methods}")
                },
                font_size: 12.0,
                text_color: of(t),
                background_color: None,
                metadata: Vec::new(),
            })
        })
        .collect();
    if handover {
        texts.push(TextAnnotation {
            timestamp: ts,
            position: Some(Point2 { x: 10.0, y: 20.0 }),
            text: "handover".into(),
            font_size: 16.0,
            text_color: colour(1.0, 1.0, 0.0),
            background_color: None,
            metadata: Vec::new(),
        });
    }
    ImageAnnotations {
        timestamp: ts,
        circles,
        points: Vec::new(),
        texts,
        metadata: Vec::new(),
    }
}

#[cfg(test)]
mod tests;
