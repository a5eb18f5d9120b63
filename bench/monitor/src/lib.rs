//! The monitor under test: bus messages in — left/right `Image`s, their `CameraInfo`, `Imu` —
//! the camera's vertical displacement out, per method and frame, with quality flags. It knows
//! nothing of the simulator: the same code runs on simulated, replayed or real sensors.
//!
//! Each image's cone tips are found on arrival ([`vision`]); frames are paired by stamp and the
//! IMU's attitude interpolated to them ([`sync`]); a pair waits until the IMU has passed its
//! stamp (or gives up after [`IMU_WAIT_NS`] and is flagged), then its tips are matched and
//! placed in 3D, tracked, and decoupled ([`decoupling`]: `exact`, `vision`, `paper`).
//! [`Monitor::feed`] takes one message and returns the samples it completes; [`recording`]
//! runs it over MCAP files. Malformed messages are counted and logged, never fatal.
//!
//! Depends on `bumpstop-models` and `bumpstop-transport` (messages, keys, recordings) and on
//! OpenCV; never on MuJoCo, the sensor sources, the harness or the command line.

#![warn(missing_docs)]

pub mod decoupling;
pub mod recording;
pub mod sync;
pub mod vision;

mod frame_markers;
mod options;
mod sample;

pub use frame_markers::*;
pub use options::*;
pub use sample::*;

use std::collections::{BTreeSet, VecDeque};

use bumpstop_models::Eye;
use bumpstop_transport::messages::{CameraInfo, Image, Imu, PolygonStamped, decode};
use bumpstop_transport::topics::Topics;
use serde::Serialize;

use crate::decoupling::{
    AttitudeCorrection, FilterSettings, Flags, MarkerFilter, Paper, RigGeometry, across_gap,
};
use crate::sync::{AttitudeAt, AttitudeTrack, Paired, StereoPairer};
use crate::vision::tracking::{Tracker, TrackerSettings};
use crate::vision::{Blob, MarkerSettings, StereoRig, VisionError, detect};

pub(crate) struct Waiting {
    stamp_ns: u64,
    left: Vec<Blob>,
    right: Vec<Blob>,
}

/// The monitor's state.
pub struct Monitor {
    topics: Topics,
    infos: [Option<CameraInfo>; 2],
    rig: Option<(StereoRig, RigGeometry)>,
    /// A calibration given to the monitor, which the bus's camera info does not replace.
    fixed_calibration: bool,
    markers: MarkerSettings,
    pairer: StereoPairer<Vec<Blob>>,
    attitude: AttitudeTrack,
    waiting: VecDeque<Waiting>,
    tracker: Tracker,
    exact: MarkerFilter,
    paper: Paper,
    /// `vision`: the IMU attitude corrected by the markers' disagreement, then the `exact`
    /// filter on it.
    vision_attitude: AttitudeCorrection,
    vision: MarkerFilter,
    /// `vision` on the cameras alone, whatever IMU messages come.
    ignore_imu: bool,
    /// Whether the markers' agreement has measured the tilt yet.
    tilt_measured: bool,
    /// Stamp of the newest IMU message, for the sampling interval its gyro covariance is per.
    newest_imu_ns: Option<u64>,
    newest_frame_ns: u64,
    /// Stamp of the last frame decoupled (the accelerometer is integrated from there).
    last_frame_ns: Option<u64>,
    /// What the monitor has seen and refused so far.
    pub counts: Counts,
    /// The last few refusals, for the report.
    pub log: Vec<String>,
    /// A frame that did not fit the calibration given ([`Self::fix_calibration`]): the
    /// calibration is not this camera's, which no later frame mends.
    pub misfit: Option<String>,
    /// Each decoupled frame's tips, kept for [`Self::take_frame_markers`] when asked for.
    frame_markers: Option<Vec<FrameMarkers>>,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Monitor")
            .field("counts", &self.counts)
            .finish()
    }
}

impl Monitor {
    /// A monitor on `topics` with the default settings.
    pub fn new(topics: Topics) -> Self {
        Self {
            topics,
            infos: [None, None],
            rig: None,
            fixed_calibration: false,
            markers: MarkerSettings::default(),
            // Stamps of one pair agree within 1 ms; a frame waits 50 ms for its partner.
            pairer: StereoPairer::new(1_000_000, 50_000_000),
            attitude: AttitudeTrack::new(IMU_MAX_GAP_NS, 2_000_000_000),
            waiting: VecDeque::new(),
            tracker: Tracker::new(TrackerSettings::default()),
            exact: MarkerFilter::new(FilterSettings::default()),
            paper: Paper::default(),
            vision_attitude: AttitudeCorrection::new(DEFAULT_TILT_SIGMA_RAD, TILT_CORRELATION_S),
            vision: MarkerFilter::new(FilterSettings {
                level_markers_m: Some(LEVEL_MARKER_SPREAD_M),
                ..FilterSettings::default()
            }),
            ignore_imu: false,
            tilt_measured: false,
            newest_imu_ns: None,
            newest_frame_ns: 0,
            last_frame_ns: None,
            counts: Counts::default(),
            log: Vec::new(),
            misfit: None,
            frame_markers: None,
        }
    }

    /// The settings the `exact` filter runs with (its tilt noise follows the IMU's stated
    /// gyro noise once the first reading arrives).
    pub fn filter_settings(&self) -> &FilterSettings {
        &self.exact.settings
    }

    /// A monitor set up as `options` say.
    pub fn with_options(topics: Topics, options: MonitorOptions) -> Self {
        let mut m = Self::new(topics);
        m.vision.settings.level_markers_m = match options.marker_heights {
            MarkerHeights::Level => Some(LEVEL_MARKER_SPREAD_M),
            MarkerHeights::Unknown => None,
        };
        m.ignore_imu = options.ignore_imu;
        m.attitude.from_gyro = options.attitude == AttitudeSource::Gyro;
        m
    }

    /// The IMU's own tilt accuracy, where it gives one (ROS: all zeros is unknown), sets the
    /// `vision` method's attitude error model before it starts.
    fn tilt_sigma(&mut self, covariance: &[f64; 9]) {
        let (pitch, roll) = (covariance[0], covariance[4]);
        if pitch.is_finite()
            && roll.is_finite()
            && pitch > 0.0
            && roll > 0.0
            && !self.vision.started()
        {
            let sigma = pitch.max(roll).sqrt();
            self.vision_attitude = self.vision_attitude.with_tilt(sigma, TILT_CORRELATION_S);
            self.vision.settings.mount_sigma_rad =
                if sigma <= MOUNT_TILT_SIGMA_RAD && !self.ignore_imu {
                    MOUNT_SIGMA_RAD
                } else {
                    0.0
                };
        }
    }

    /// The gyro's stated noise (ROS: per reading, (rad/s)²; all zeros is unknown), over the
    /// interval since the last reading, gives its angle random walk, which sets the `exact`
    /// method's tilt noise before it starts ([`FilterSettings::tilt_noise_for_gyro`]).
    fn gyro_noise(&mut self, stamp_ns: u64, covariance: &[f64; 9]) {
        let newest = self.newest_imu_ns.replace(stamp_ns);
        if self.exact.started() {
            return;
        }
        let variance = covariance[0].max(covariance[4]);
        let Some(dt) = newest
            .filter(|&t| stamp_ns > t && stamp_ns - t <= IMU_MAX_GAP_NS)
            .map(|t| (stamp_ns - t) as f64 * 1e-9)
        else {
            return;
        };
        if variance.is_finite() && variance > 0.0 {
            let density = (variance * dt).sqrt();
            self.exact.settings.tilt_noise_rad = FilterSettings::tilt_noise_for_gyro(density);
        }
    }

    fn refuse(&mut self, topic: &str, why: impl std::fmt::Display) {
        self.counts.refused += 1;
        if self.log.len() < 20 {
            self.log.push(format!("{topic}: {why}"));
        }
    }

    fn rig_of(l: &CameraInfo, r: &CameraInfo) -> Result<(StereoRig, RigGeometry), VisionError> {
        let rig = StereoRig::new(l, r)?;
        let geometry = RigGeometry {
            baseline_m: rig.baseline_m,
            focal_px: rig.fy,
            width_px: l.width as f64,
            height_px: l.height as f64,
        };
        Ok((rig, geometry))
    }

    /// Uses this calibration (e.g. from `calibrate`) for every frame; the camera info on the
    /// bus is then passed over.
    pub fn fix_calibration(
        &mut self,
        left: CameraInfo,
        right: CameraInfo,
    ) -> Result<(), VisionError> {
        self.rig = Some(Self::rig_of(&left, &right)?);
        self.infos = [Some(left), Some(right)];
        self.fixed_calibration = true;
        Ok(())
    }

    /// Feeds one bus message (CDR bytes on its key); returns the samples it completes.
    ///
    /// ```
    /// use bumpstop_monitor::Monitor;
    /// use bumpstop_transport::messages::{Header, Imu, Time, encode};
    /// use bumpstop_transport::topics::Topics;
    ///
    /// let topics = Topics::new("bumpstop");
    /// let mut monitor = Monitor::new(topics.clone());
    /// let header = Header { stamp: Time::from_nanoseconds(1_000_000), frame_id: "imu".into() };
    /// // An IMU reading alone completes no sample: a displacement needs a stereo pair.
    /// assert!(monitor.feed(&topics.imu(), &encode(&Imu::level(header))).is_empty());
    /// assert_eq!(monitor.counts.imu, 1);
    /// // Bytes that are no message are refused and counted, never a panic.
    /// assert!(monitor.feed(&topics.imu(), b"not CDR").is_empty());
    /// assert_eq!(monitor.counts.refused, 1);
    /// ```
    pub fn feed(&mut self, topic: &str, bytes: &[u8]) -> Vec<Sample> {
        for eye in [Eye::Left, Eye::Right] {
            let k = eye.index();
            if topic == self.topics.image(eye) {
                return self.image(topic, eye, bytes);
            }
            if topic == self.topics.markers(eye) {
                return self.projected(topic, eye, bytes);
            }
            if topic == self.topics.camera_info(eye) {
                if self.fixed_calibration {
                    return self.drain(false);
                }
                // Each frame's info carries its own stamp, which is dropped: the rig is
                // rebuilt only where the calibration itself changes.
                let info = decode::<CameraInfo>(bytes).map(|info| CameraInfo {
                    header: Default::default(),
                    ..info
                });
                match info {
                    Ok(info) if self.infos[k].as_ref() != Some(&info) => {
                        self.infos[k] = Some(info);
                        self.rig = None;
                        if let [Some(l), Some(r)] = &self.infos {
                            match Self::rig_of(l, r) {
                                Ok(rig) => self.rig = Some(rig),
                                Err(e) => self.refuse(topic, e),
                            }
                        }
                    }
                    Ok(_) => {}
                    Err(e) => self.refuse(topic, e),
                }
                return self.drain(false);
            }
        }
        if topic == self.topics.imu() {
            if self.ignore_imu {
                return Vec::new();
            }
            match decode::<Imu>(bytes) {
                Ok(imu) => {
                    let (o, a, w) = (
                        imu.orientation,
                        imu.linear_acceleration,
                        imu.angular_velocity,
                    );
                    self.tilt_sigma(&imu.orientation_covariance);
                    self.gyro_noise(
                        imu.header.stamp.nanoseconds(),
                        &imu.angular_velocity_covariance,
                    );
                    if self.attitude.push_with_gyro(
                        imu.header.stamp.nanoseconds(),
                        [o.w, o.x, o.y, o.z],
                        [a.x, a.y, a.z],
                        [w.x, w.y, w.z],
                    ) {
                        self.counts.imu += 1;
                    } else {
                        self.refuse(topic, "attitude is not a rotation (NaN or zero quaternion)");
                    }
                }
                Err(e) => self.refuse(topic, e),
            }
            return self.drain(false);
        }
        Vec::new()
    }

    fn image(&mut self, topic: &str, eye: Eye, bytes: &[u8]) -> Vec<Sample> {
        let image: Image = match decode(bytes) {
            Ok(i) => i,
            Err(e) => {
                self.refuse(topic, e);
                return Vec::new();
            }
        };
        if let Err(e) = image.check_size() {
            self.refuse(topic, e);
            return Vec::new();
        }
        let k = eye.index();
        // (ROS: the size calibrated at; binned or cropped frames are smaller, and not checked.)
        if let Some(info) = &self.infos[k]
            && info.width > 0
            && info.binning_x <= 1
            && info.binning_y <= 1
            && info.roi.width == 0
            && (info.width, info.height) != (image.width, image.height)
        {
            let (w, h) = (info.width, info.height);
            let source = if self.fixed_calibration {
                "the calibration's"
            } else {
                "its camera info's"
            };
            let why = format!(
                "image {}x{} does not match {source} {w}x{h}",
                image.width, image.height
            );
            if self.fixed_calibration && self.misfit.is_none() {
                self.misfit = Some(format!("{topic}: {why}"));
            }
            self.refuse(topic, why);
            return Vec::new();
        }
        let rgb = match image.encoding.as_str() {
            "rgb8" if image.step == 3 * image.width => image.data,
            "bgr8" if image.step == 3 * image.width => {
                let mut d = image.data;
                d.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
                d
            }
            other => {
                self.refuse(
                    topic,
                    format!(
                        "{other} image (step {}): the cone detector needs packed rgb8 or bgr8",
                        image.step
                    ),
                );
                return Vec::new();
            }
        };
        let blobs = match detect(&rgb, image.width, image.height, &self.markers) {
            Ok(b) => b,
            Err(e) => {
                self.refuse(topic, e);
                return Vec::new();
            }
        };
        self.frame(eye, image.header.stamp.nanoseconds(), blobs)
    }

    /// One eye's tips from the `projected` camera mode (x = u, y = v, z = area, pixels): the
    /// same path as an image's after the detector.
    fn projected(&mut self, topic: &str, eye: Eye, bytes: &[u8]) -> Vec<Sample> {
        let msg: PolygonStamped = match decode(bytes) {
            Ok(m) => m,
            Err(e) => {
                self.refuse(topic, e);
                return Vec::new();
            }
        };
        let mut blobs = Vec::with_capacity(msg.polygon.points.len());
        for p in &msg.polygon.points {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && p.z >= 0.0) {
                self.refuse(
                    topic,
                    format!(
                        "tip ({}, {}, area {}) is not a pixel position",
                        p.x, p.y, p.z
                    ),
                );
                return Vec::new();
            }
            if (p.z as f64) < self.markers.min_area as f64 {
                continue;
            }
            let (u, v) = (p.x as f64, p.y as f64);
            blobs.push(Blob {
                u,
                v,
                area: p.z.round() as u32,
                // A point: the source publishes only tips seen whole.
                bbox: [u.floor() as i32, v.floor() as i32, 1, 1],
            });
        }
        self.frame(eye, msg.header.stamp.nanoseconds(), blobs)
    }

    /// One eye's tips at `stamp`, into the stereo pairing.
    fn frame(&mut self, eye: Eye, stamp: u64, blobs: Vec<Blob>) -> Vec<Sample> {
        self.counts.images += 1;
        self.newest_frame_ns = self.newest_frame_ns.max(stamp);
        for p in self.pairer.push(eye, stamp, blobs) {
            match p {
                Paired::Pair {
                    stamp_ns,
                    left,
                    right,
                } => {
                    self.counts.pairs += 1;
                    let at = self.waiting.partition_point(|w| w.stamp_ns <= stamp_ns);
                    self.waiting.insert(
                        at,
                        Waiting {
                            stamp_ns,
                            left,
                            right,
                        },
                    );
                }
                Paired::Alone { .. } => self.counts.alone += 1,
            }
        }
        self.drain(false)
    }

    /// Processes the waiting pairs whose attitude is known (all of them at the end).
    fn drain(&mut self, end: bool) -> Vec<Sample> {
        let mut out = Vec::new();
        while let Some(w) = self.waiting.front() {
            if self.rig.is_none() {
                break;
            }
            let waited = self.newest_frame_ns.saturating_sub(w.stamp_ns) > IMU_WAIT_NS;
            // The frame in the IMU's clock; the rates need the attitude a little beyond it.
            let imu_ns = self.imu_stamp(w.stamp_ns);
            let beyond = matches!(
                self.attitude.at(imu_ns + RATE_HALF_SPAN_NS),
                AttitudeAt::Pending
            );
            let (attitude, gap) = match self.attitude.at(imu_ns) {
                _ if self.ignore_imu => (None, false),
                _ if beyond && !(end || waited) => break,
                AttitudeAt::Known(q) => (Some(q), false),
                AttitudeAt::Gap { attitude, .. } => (Some(attitude), true),
                AttitudeAt::Pending | AttitudeAt::Lost => (None, true),
            };
            let w = self.waiting.pop_front().expect("front exists");
            out.push(self.process(w, imu_ns, attitude, gap));
        }
        out
    }

    /// A camera stamp in the IMU's clock: less the clock offset `vision` estimates.
    fn imu_stamp(&self, camera_ns: u64) -> u64 {
        let offset_ns = (self.vision_attitude.clock_offset() * 1e9).round() as i64;
        (camera_ns as i64 - offset_ns).max(0) as u64
    }

    /// The camera clock's offset against the IMU's as estimated (positive: camera stamps late),
    /// ms; `None` before the markers have compared the two, and without an IMU.
    pub fn clock_offset(&self) -> Option<ClockOffset> {
        let (offset, sd, applied) = self.vision_attitude.clock_estimate();
        (self.tilt_measured && !self.camera_only()).then_some(ClockOffset {
            estimate_ms: offset * 1e3,
            sd_ms: sd * 1e3,
            applied_ms: self.vision_attitude.clock_offset() * 1e3,
            applied,
        })
    }

    /// The camera's mount against the IMU as `vision` estimates it; `None` where it is not
    /// estimated (an IMU stating its tilt coarser than [`MOUNT_TILT_SIGMA_RAD`], or none) or
    /// before the first marker.
    pub fn camera_mount(&self) -> Option<CameraMount> {
        if self.vision.settings.mount_sigma_rad <= 0.0 {
            return None;
        }
        let (m, sd) = self.vision.mount()?;
        Some(CameraMount {
            pitch_mrad: m[0] * 1e3,
            pitch_sd_mrad: sd[0] * 1e3,
            roll_mrad: m[1] * 1e3,
            roll_sd_mrad: sd[1] * 1e3,
        })
    }

    fn process(
        &mut self,
        w: Waiting,
        imu_ns: u64,
        attitude: Option<nalgebra::UnitQuaternion<f64>>,
        imu_gap: bool,
    ) -> Sample {
        let (rig, geometry) = self.rig.as_ref().expect("checked by drain");
        let geometry = *geometry;
        let markers = match rig.triangulate(&w.left, &w.right) {
            Ok(m) => m,
            Err(e) => {
                self.refuse("stereo", e);
                Vec::new()
            }
        };
        self.tracker.update(w.stamp_ns, &markers);
        let seen: BTreeSet<u64> = self
            .tracker
            .tracks
            .iter()
            .filter(|t| t.missed == 0)
            .map(|t| t.id)
            .collect();
        let mut flags = Flags {
            imu_gap,
            ..Flags::default()
        };
        let stamp_s = w.stamp_ns as f64 * 1e-9;
        let (exact, paper, vision) = match attitude {
            Some(q) => {
                let motion = self
                    .last_frame_ns
                    .and_then(|t0| self.attitude.vertical_motion(t0, imu_ns));
                self.last_frame_ns = Some(imu_ns);
                self.attitude.hold_from(imu_ns);
                // Pitch (nose up) and roll (left side up) rates, as the correction turns.
                let rates = self
                    .attitude
                    .body_rates(imu_ns, RATE_HALF_SPAN_NS)
                    .map(|w| nalgebra::Vector2::new(-w.y, w.x));
                if imu_gap {
                    // The attitude is interpolated across the gap: `vision` takes the tilt
                    // from the markers for the frame.
                    self.vision_attitude.loosen(IMU_GAP_TILT_SIGMA_RAD);
                }
                let v = self.vision_step(stamp_s, &seen, &q, motion, rates, &geometry);
                let tracks = &self.tracker.tracks;
                // Across an IMU gap `exact` takes what the interpolated attitude missed from
                // its markers on their learnt heights, for that frame only.
                let exact_attitude = if imu_gap {
                    self.exact
                        .agreement(stamp_s, tracks, &seen, &q, &geometry)
                        .map_or(q, |(delta, covariance)| {
                            across_gap(&q, delta, covariance, IMU_GAP_TILT_SIGMA_RAD)
                        })
                } else {
                    q
                };
                let (e, fe) =
                    self.exact
                        .update(stamp_s, tracks, &seen, &exact_attitude, motion, &geometry);
                let (p, fp) = self.paper.update(tracks, &seen, &q, &geometry);
                flags.marker_lost = fe.marker_lost && fp.marker_lost;
                flags.handover = fe.handover || fp.handover;
                (e, p, v)
            }
            None if self.camera_only() => {
                // No IMU: the level markers give the whole tilt, from a level rig onwards,
                // and the motion model runs without an accelerometer.
                if !self.tilt_measured {
                    self.vision_attitude = AttitudeCorrection::new(
                        CAMERA_ONLY_TILT_SIGMA_RAD,
                        CAMERA_ONLY_TILT_CORRELATION_S,
                    );
                }
                let level = nalgebra::UnitQuaternion::identity();
                let v = self.vision_step(stamp_s, &seen, &level, None, None, &geometry);
                flags.marker_lost = v.is_none();
                (None, None, v)
            }
            None => {
                flags.marker_lost = markers.is_empty();
                (None, None, None)
            }
        };
        self.log_frame_markers(&w, &markers, flags.handover);
        Sample {
            stamp_ns: w.stamp_ns,
            exact_m: exact,
            paper_m: paper,
            vision_m: vision,
            markers: markers.len(),
            flags,
        }
    }

    /// `vision` for one frame: the markers' agreement corrects `attitude`, then the filter runs
    /// on the corrected attitude.
    fn vision_step(
        &mut self,
        stamp_s: f64,
        seen: &BTreeSet<u64>,
        attitude: &nalgebra::UnitQuaternion<f64>,
        motion: Option<crate::sync::VerticalMotion>,
        rates: Option<nalgebra::Vector2<f64>>,
        geometry: &RigGeometry,
    ) -> Option<f64> {
        let tracks = &self.tracker.tracks;
        self.vision_attitude.predict(stamp_s);
        let predicted = self.vision.mounted(&self.vision_attitude.apply(attitude));
        if let Some((delta, covariance)) = self
            .vision
            .agreement(stamp_s, tracks, seen, &predicted, geometry)
        {
            // Level markers: a frame's agreement rests on its own rays and disparities, so its
            // errors are that frame's. Learnt heights carry theirs over hundreds of frames: one
            // frame's agreement is then worth far less than its formal covariance says.
            let correlated = if self.vision.settings.level_markers_m.is_some() {
                1.0
            } else {
                AGREEMENT_CORRELATED_FRAMES
            };
            // The correction found stands for the IMU's tilt error and the camera's mount
            // together: the tilt error takes it as its model says (a slow, bounded error), the
            // mount as a lasting one, with the tilt error's uncertainty as noise — for an IMU
            // that states its tilt to 1e-5 rad, all of it.
            let tilt = self.vision_attitude.tilt_covariance();
            self.vision_attitude
                .update(delta, covariance * correlated, rates);
            self.vision
                .observe_mount(delta, covariance * correlated + tilt);

            self.tilt_measured = true;
        }
        if self.camera_only() && !self.tilt_measured {
            // Without an IMU the tilt is unknown until the markers have measured it once:
            // heights learnt before would carry the error.
            return None;
        }
        let corrected = self.vision_attitude.apply(attitude);
        // What the correction does not know of the tilt reaches each marker's height row as
        // its range times the angle.
        self.vision.settings.tilt_noise_rad =
            FilterSettings::tilt_noise_for_correction(self.vision_attitude.tilt_covariance());
        self.vision
            .update(stamp_s, tracks, seen, &corrected, motion, geometry)
            .0
    }

    /// Whether `vision` runs on the cameras alone: the IMU is ignored, or none has been heard,
    /// and the markers are level (only then do they give the tilt itself).
    fn camera_only(&self) -> bool {
        (self.ignore_imu || self.counts.imu == 0) && self.vision.settings.level_markers_m.is_some()
    }

    /// End of input: pairs still waiting are processed, frames still alone counted.
    pub fn finish(&mut self) -> Vec<Sample> {
        for p in self.pairer.flush() {
            if let Paired::Alone { .. } = p {
                self.counts.alone += 1;
            }
        }
        self.drain(true)
    }
}

#[cfg(test)]
mod tests;
