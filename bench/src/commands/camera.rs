//! `bumpstop camera`: a real stereo camera, or a video of one, on the bus as the simulator
//! publishes its eyes: `sensor_msgs/Image` (bgr8) on `<ns>/camera/<eye>/image_raw` and the
//! calibration's `sensor_msgs/CameraInfo` on `<ns>/camera/<eye>/camera_info`, both eyes of a
//! pair under one stamp, frame ids `<ns>_left_optical` and `<ns>_right_optical`.

use std::io::Write;
use std::time::Duration;

use anyhow::Result;
use bumpstop_models::Eye;
use bumpstop_sensors::pacing::{Pacer, Pacing};
use bumpstop_sensors::real::camera::{CameraError, Capture, CaptureSettings, Layout};
use bumpstop_sensors::source::{Ended, Run, Source};
use bumpstop_transport::calibration_file::StereoCalibration;
use bumpstop_transport::messages::{CameraInfo, Encoded, Header, Image, RosMessage, Time};
use bumpstop_transport::topics::Topics;

use super::publishing::{Pace, Session, Wait, publish};
use crate::cli::{CameraArgs, LayoutArg};

/// A stereo camera (or a video of one) as a source: per pair, both eyes' images and camera
/// infos under the pair's stamp.
struct CameraSource {
    capture: Capture,
    infos: [CameraInfo; 2],
    frame_ids: [String; 2],
    topics: Topics,
    pairs: u64,
    first_ns: Option<u64>,
    last_ns: u64,
    /// How far apart the two eyes of a pair were grabbed.
    pairing: bumpstop_harness::latency::Histogram,
}

impl Source for CameraSource {
    type Error = CameraError;

    fn keys(&self) -> Vec<(String, String)> {
        [Eye::Left, Eye::Right]
            .into_iter()
            .flat_map(|eye| {
                [
                    (self.topics.image(eye), Image::TYPE.to_string()),
                    (self.topics.camera_info(eye), CameraInfo::TYPE.to_string()),
                ]
            })
            .collect()
    }

    fn next(&mut self, out: &mut Vec<Encoded>) -> Result<bool, CameraError> {
        let Some(frame) = self.capture.next_pair()? else {
            return Ok(false);
        };
        self.first_ns.get_or_insert(frame.stamp_ns);
        self.last_ns = frame.stamp_ns;
        if let Some(e) = frame.pairing_error_ns {
            self.pairing.add(e);
        }
        let stamp = Time::from_nanoseconds(frame.stamp_ns);
        for ((eye, data), (info, frame_id)) in [(Eye::Left, frame.left), (Eye::Right, frame.right)]
            .into_iter()
            .zip(self.infos.iter().zip(&self.frame_ids))
        {
            let header = Header {
                stamp,
                frame_id: frame_id.clone(),
            };
            let image = Image {
                header: header.clone(),
                height: frame.height,
                width: frame.width,
                encoding: "bgr8".into(),
                is_bigendian: 0,
                step: 3 * frame.width,
                data,
            };
            out.push(Encoded::new(self.topics.image(eye), stamp, &image));
            let info = CameraInfo {
                header,
                ..info.clone()
            };
            out.push(Encoded::new(self.topics.camera_info(eye), stamp, &info));
        }
        self.pairs += 1;
        Ok(true)
    }
}

impl CameraSource {
    /// The source over `capture`, each eye's images under its calibration's camera info.
    fn new(capture: Capture, calibration: &StereoCalibration, topics: &Topics) -> Self {
        let ns = topics.namespace().replace('/', "_");
        Self {
            capture,
            infos: [calibration.left.clone(), calibration.right.clone()],
            frame_ids: [format!("{ns}_left_optical"), format!("{ns}_right_optical")],
            topics: topics.clone(),
            pairs: 0,
            first_ns: None,
            last_ns: 0,
            pairing: bumpstop_harness::latency::Histogram::new(),
        }
    }
}

pub fn run(args: &CameraArgs, out: &mut dyn Write) -> Result<()> {
    let calibration = calibration(args)?;
    let (settings, duration) = capture_settings(args, &calibration)?;
    let topics = Topics::new(&args.bus.namespace);
    let mut view =
        super::live_view::start(&args.view, &topics, &super::live_view::default_car(), false)?;
    let capture = match &args.file {
        Some(path) => Capture::file(path, settings)?,
        None => Capture::devices(&args.device, settings)?,
    };
    let pacing = pacing(args)?;
    let mut source = CameraSource::new(capture, &calibration, &topics);
    let wait = Wait {
        subscribers: args.wait_for_subscribers,
        sinks: args.wait_for_sinks,
        lossless: pacing.lossless(),
    };
    let mut session = Session::open(
        &args.bus,
        &topics,
        "camera",
        pacing.lossless(),
        source.keys(),
        wait,
    )?;
    let mut pacer = Pacer::new(pacing, Duration::from_millis(2));
    let mut run = publish(
        &mut source,
        Some(&mut session),
        Pace {
            pacer: &mut pacer,
            duration,
            tap: &mut |m| {
                if let Some(v) = view.as_mut() {
                    v.see(&m.topic, &m.bytes);
                }
                Ok(())
            },
            missed: &mut |span| eprintln!("camera: {span}"),
        },
        &mut |_, _| {},
    )?;
    super::live_view::finish(view);
    // The sinks hear the end of the stream even when the camera failed.
    session.close(run.failure.take())?;
    report(out, args, &calibration, source, &run, &pacer)
}

/// `--calibration`, loaded and checked: both eyes must be of one size, the capture's.
fn calibration(args: &CameraArgs) -> Result<StereoCalibration> {
    let calibration = StereoCalibration::load(&args.calibration)
        .map_err(|e| anyhow::anyhow!("--calibration: {e}"))?;
    let (l, r) = (&calibration.left, &calibration.right);
    if (l.width, l.height) != (r.width, r.height) {
        anyhow::bail!(
            "--calibration {}: the eyes are {}x{} and {}x{}; expected one size",
            args.calibration.display(),
            l.width,
            l.height,
            r.width,
            r.height
        );
    }
    Ok(calibration)
}

/// The capture's settings and the run's `--duration-s`, from the flags and the calibration's
/// eye size.
fn capture_settings(
    args: &CameraArgs,
    calibration: &StereoCalibration,
) -> Result<(CaptureSettings, Option<Duration>)> {
    if !(args.start_s.is_finite() && args.start_s >= 0.0) {
        anyhow::bail!("--start-s: expected a number ≥ 0, got {}", args.start_s);
    }
    let duration = args
        .duration_s
        .map(|d| super::positive("--duration-s", d).map(Duration::from_secs_f64))
        .transpose()?;
    let settings = CaptureSettings {
        layout: match args.layout {
            LayoutArg::SideBySide => Layout::SideBySide,
            LayoutArg::TwoDevices => Layout::TwoDevices,
        },
        eye_width: calibration.left.width,
        eye_height: calibration.left.height,
        fps: super::positive("--fps", args.fps)?,
        start_ns: (args.start_s * 1e9).round() as u64,
    };
    Ok((settings, duration))
}

/// The pacing: a file is paced by its own stamps (`--rate`, or lockstep with `--fast`); a
/// device by itself.
fn pacing(args: &CameraArgs) -> Result<Pacing> {
    Ok(match (&args.file, args.fast) {
        (Some(_), true) => Pacing::Lockstep,
        (Some(_), false) => Pacing::Realtime {
            rate: super::positive("--rate", args.rate)?,
        },
        (None, _) => Pacing::Fast,
    })
}

/// Prints what the run published, as JSON or text.
fn report(
    out: &mut dyn Write,
    args: &CameraArgs,
    calibration: &StereoCalibration,
    source: CameraSource,
    run: &Run<CameraError>,
    pacer: &Pacer,
) -> Result<()> {
    let l = &calibration.left;
    let interrupted = run.ended == Ended::Interrupted;
    let CameraSource {
        capture,
        pairs,
        first_ns,
        last_ns,
        pairing,
        ..
    } = source;
    let start_elapsed = run.wall;
    let source = match &args.file {
        Some(p) => p.display().to_string(),
        None => args.device.join(" + "),
    };
    let span_s = (last_ns - first_ns.unwrap_or(last_ns)) as f64 * 1e-9;
    // Where a device's stamps came from (a file's are its own time).
    let stamps = match &args.file {
        Some(_) => serde_json::json!("file"),
        None => serde_json::json!({
            "driver": capture.driver_stamps,
            "grab": capture.grab_stamps,
        }),
    };
    let pairing_ms = pairing.percentiles();
    if args.json {
        let json = serde_json::json!({
            "source": source,
            "pairs": pairs,
            "first_stamp_s": first_ns.map(|t| t as f64 * 1e-9),
            "last_stamp_s": first_ns.map(|_| last_ns as f64 * 1e-9),
            "seconds": start_elapsed.as_secs_f64(),
            "interrupted": interrupted,
            "pairing_error_ms": pairing_ms,
            "stamps": stamps,
            "baseline_m": calibration.baseline_m(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
    } else {
        writeln!(
            out,
            "{}camera {source}: {pairs} stereo pairs over {span_s:.2} s of stamps in {:.2} s ({}x{} eyes, baseline {:.1} mm)",
            if interrupted { "interrupted: " } else { "" },
            start_elapsed.as_secs_f64(),
            l.width,
            l.height,
            calibration.baseline_m() * 1e3
        )?;
        if args.file.is_none() {
            writeln!(
                out,
                "  frame stamps: {} from the driver (monotonic clock, moved onto the wall clock), {} from the host clock at the grab",
                capture.driver_stamps, capture.grab_stamps
            )?;
        }
        if let Some(p) = pairing_ms {
            writeln!(
                out,
                "  pairing error: median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
                p.p50, p.p99, p.max
            )?;
        }
        if let Some(line) = pacer.summary() {
            writeln!(out, "{line}")?;
        }
    }
    Ok(())
}
