//! `bumpstop sim`: run a scenario and publish what its sensors see on the bus — stereo images
//! and camera info at the camera rate, IMU at its rate, the true camera pose every step — paced
//! lock-step, in real time or as fast as possible; optionally recorded to MCAP in the same pass.

use std::io::Write;

use anyhow::Result;

#[cfg(feature = "render")]
use bumpstop_transport::recording::background::BackgroundRecorder;

use crate::cli::SimArgs;

#[cfg(not(feature = "render"))]
pub fn run(_: &SimArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("sim: this bumpstop was built without the `render` feature (MuJoCo and EGL)")
}

/// The pacing the flags ask for.
pub fn pacing(arg: crate::cli::PacingArg, rate: f64) -> Result<bumpstop_sensors::pacing::Pacing> {
    use crate::cli::PacingArg;
    use bumpstop_sensors::pacing::Pacing;
    Ok(match arg {
        PacingArg::Lockstep => Pacing::Lockstep,
        PacingArg::Realtime => Pacing::Realtime {
            rate: super::positive("--rate", rate)?,
        },
        PacingArg::Fast => Pacing::Fast,
    })
}

/// A progress bar on stderr (hidden when stderr is not a terminal) over `total_s` of sensor time.
pub fn progress(total_s: f64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(
        Some((total_s * 1e3).round().max(1.0) as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar
}

/// Shows sensor time `t_s` of `total_s` and the real-time factor on `bar`.
pub fn show_progress(bar: &indicatif::ProgressBar, t_s: f64, total_s: f64, wall_s: f64) {
    bar.set_position((t_s * 1e3).round() as u64);
    bar.set_message(format!(
        "sensor time {t_s:.2} / {total_s:.2} s, {:.2}x real time",
        t_s / wall_s.max(1e-9)
    ));
}

#[cfg(feature = "render")]
pub fn run(args: &SimArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Duration;

    use bumpstop_sensors::pacing::Pacer;
    use bumpstop_sensors::sim::source::SimSource;
    use bumpstop_sensors::source::{Ended, Source};
    use bumpstop_transport::messages::Encoded;
    use bumpstop_transport::topics::Topics;

    use super::publishing::{Finished, Pace, Session, Wait, publish};

    let scenario = scenario(args)?;
    let pacing = pacing(args.pacing, args.rate)?;
    let late = Duration::from_secs_f64(super::positive("--late-ms", args.late_ms)? * 1e-3);
    let topics = Topics::new(&args.bus.namespace);
    let mut view = super::live_view::start(&args.view, &topics, &scenario, true)?;
    let mut source = source(args, &scenario, &topics)?;
    let wait = Wait {
        subscribers: args.wait_for_subscribers,
        sinks: args.wait_for_sinks,
        lossless: pacing.lossless(),
    };
    let mut session = (!args.no_bus)
        .then(|| {
            let keys = Source::keys(&source);
            Session::open(&args.bus, &topics, "sim", pacing.lossless(), keys, wait)
        })
        .transpose()?;
    let (mut recorder, mut video) = outputs(args, &scenario)?;
    let mut pacer = Pacer::new(pacing, late);
    let total = source.duration_s();
    let bar = progress(total);
    let mut tap = |m: &Encoded| -> Result<(), bumpstop_sensors::source::TapError> {
        if let Some(r) = recorder.as_mut() {
            r.write_encoded(m)?;
        }
        if let Some(v) = video.as_mut() {
            v.take(&topics, m)?;
        }
        if let Some(v) = view.as_mut() {
            v.see(&m.topic, &m.bytes);
        }
        Ok(())
    };
    let run = publish(
        &mut source,
        session.as_mut(),
        Pace {
            pacer: &mut pacer,
            duration: None,
            tap: &mut tap,
            missed: &mut |span| bar.println(format!("sim: {span}")),
        },
        &mut |source: &SimSource, run| {
            show_progress(&bar, source.time_s(), total, run.wall.as_secs_f64())
        },
    )?;
    let interrupted = run.ended == Ended::Interrupted;
    bar.finish_and_clear();
    super::live_view::finish(view);
    let finished = session.map(Session::finish).transpose()?;
    if let Some(e) = run.failure {
        return Err(e.into());
    }
    // The files are finished before the session is closed (the fields are taken in order), so
    // that its teardown cannot leave them unfinished.
    let written = Written {
        recorded: recorder.map(|r| r.finish()).transpose()?,
        video: video.map(|v| v.finish()).transpose()?,
        published: finished.map(Finished::close).transpose()?,
    };
    let wall = run.wall.as_secs_f64();
    let simulated = source.time_s();
    writeln!(
        out,
        "{}{:.2} s simulated in {:.2} s ({:.2}x real time, pacing {}): {} stereo pairs, {} IMU samples, truth per step",
        if interrupted { "interrupted: " } else { "" },
        simulated,
        wall,
        simulated / wall,
        pacing.name(),
        source.frames,
        source.imu_samples
    )?;
    writeln!(out, "{}", stages(&source, &run))?;
    report_outputs(out, args, &topics, &pacer, written)?;
    for (key, n) in &run.late {
        writeln!(out, "  late on {key}: {n}")?;
    }
    Ok(())
}

/// Where a run's wall time went, stage by stage, in one line.
#[cfg(feature = "render")]
fn stages<E>(
    source: &bumpstop_sensors::sim::source::SimSource,
    run: &bumpstop_sensors::source::Run<E>,
) -> String {
    let s = |d: std::time::Duration| d.as_secs_f64();
    let t = run.times;
    let mut line = format!("where the time went: physics {:.2} s", s(source.physics));
    if let Some(r) = source.render_times() {
        line += &format!(
            ", rendering {:.2} s (on the eyes' threads together: scene {:.2}, draw {:.2}, read back {:.2}), encoding images {:.2} s",
            s(r.wall),
            s(r.scene),
            s(r.draw),
            s(r.read),
            s(source.encoding)
        );
    }
    let rest = t.producing.saturating_sub(
        source.physics
            + source
                .render_times()
                .map_or(std::time::Duration::ZERO, |r| {
                    r.scene + r.draw + r.read + source.encoding
                }),
    );
    line += &format!(
        ", the rest of the source {:.2} s, recording {:.2} s, bus {:.2} s, waiting for deadlines {:.2} s",
        s(rest),
        s(t.tapping),
        s(t.publishing),
        s(t.waiting)
    );
    line
}

/// The scenario of `--scenario`, with the flags that override it (`--duration-s`, `--gl`,
/// `--camera`).
#[cfg(feature = "render")]
fn scenario(args: &SimArgs) -> Result<bumpstop_models::Scenario> {
    let mut scenario = bumpstop_models::Scenario::load(&args.scenario)?;
    if let Some(d) = args.duration_s {
        scenario.duration_s = super::positive("--duration-s", d)?;
    }
    if let Some(gl) = args.gl {
        scenario.render.gl = gl.into();
    }
    if let Some(camera) = args.camera {
        scenario.camera.mode = camera.into();
    }
    Ok(scenario)
}

/// The scenario's simulation as a source of the bus's messages; a setting it refuses is
/// named by its flag.
#[cfg(feature = "render")]
fn source(
    args: &SimArgs,
    scenario: &bumpstop_models::Scenario,
    topics: &bumpstop_transport::topics::Topics,
) -> Result<bumpstop_sensors::sim::source::SimSource> {
    use bumpstop_sensors::sim::source::{SimSource, SourceError};
    SimSource::new(
        scenario,
        topics.clone(),
        args.camera_rate_hz,
        !args.no_images,
    )
    .map_err(|e| match e {
        SourceError::Setting { field, message } => {
            anyhow::anyhow!("--{}: {message}", field.replace('_', "-"))
        }
        e => e.into(),
    })
}

/// The files the run writes besides the bus: `--record`, then `--video` (which needs rendered
/// images).
#[cfg(feature = "render")]
fn outputs(
    args: &SimArgs,
    scenario: &bumpstop_models::Scenario,
) -> Result<(Option<BackgroundRecorder>, Option<SideBySide>)> {
    // The file is compressed and written on a thread of its own, beside the renderer's.
    let recorder = args
        .record
        .as_deref()
        .map(|p| {
            let r = bumpstop_transport::recording::Recorder::create_with(
                p,
                super::compression(args.compression),
            )?;
            BackgroundRecorder::start(r)
        })
        .transpose()?;
    let video = args
        .video
        .as_deref()
        .map(|path| {
            if args.no_images || scenario.camera.mode != bumpstop_models::CameraMode::Rendered {
                anyhow::bail!(
                    "--video {}: needs rendered images (not --no-images, not the projected camera)",
                    path.display()
                );
            }
            SideBySide::create(path, args.camera_rate_hz, scenario)
        })
        .transpose()?;
    Ok((recorder, video))
}

/// What a run leaves behind once finished: the end of stream it announced, the recording's
/// message count and the video with its pairs.
#[cfg(feature = "render")]
struct Written {
    published: Option<bumpstop_transport::bus::EndOfStream>,
    recorded: Option<u32>,
    video: Option<(std::path::PathBuf, u64)>,
}

/// Prints what went on the bus, the deadlines missed, and the files written.
#[cfg(feature = "render")]
fn report_outputs(
    out: &mut dyn Write,
    args: &SimArgs,
    topics: &bumpstop_transport::topics::Topics,
    pacer: &bumpstop_sensors::pacing::Pacer,
    written: Written,
) -> Result<()> {
    if let Some(end) = written.published {
        let n: u64 = end.published.values().sum();
        writeln!(
            out,
            "published {n} messages on {} keys under {}",
            end.published.len(),
            topics.everything()
        )?;
    }
    if let Some(line) = pacer.summary() {
        writeln!(out, "{line}")?;
    }
    if let (Some(n), Some(path)) = (written.recorded, &args.record) {
        writeln!(out, "wrote {}: {n} messages", path.display())?;
    }
    if let Some((path, frames)) = written.video {
        writeln!(
            out,
            "wrote {}: {frames} stereo pairs side by side at {} frames/s, the first at 0 s of sim time",
            path.display(),
            args.camera_rate_hz
        )?;
    }
    Ok(())
}

/// `--video`: the rendered eyes of each pair, side by side, written under a temporary name and
/// renamed into place once closed (a run that fails leaves no half-written video).
#[cfg(feature = "render")]
struct SideBySide {
    out: Option<bumpstop_sensors::real::camera::VideoOut>,
    partial: std::path::PathBuf,
    path: std::path::PathBuf,
    left: Option<(u64, Vec<u8>)>,
}

#[cfg(feature = "render")]
impl SideBySide {
    fn create(
        path: &std::path::Path,
        fps: f64,
        scenario: &bumpstop_models::Scenario,
    ) -> Result<Self> {
        let info = scenario.camera.camera_info(bumpstop_models::Eye::Left);
        // The container follows the extension: the temporary name keeps it.
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("video");
        let partial = path.with_file_name(format!(
            ".{name}.partial.{}",
            path.extension().and_then(|e| e.to_str()).unwrap_or("")
        ));
        let out = bumpstop_sensors::real::camera::VideoOut::create(
            &partial,
            fps,
            info.width,
            info.height,
        )
        .map_err(|e| anyhow::anyhow!("--video {}: {e}", path.display()))?;
        Ok(Self {
            out: Some(out),
            partial,
            path: path.to_path_buf(),
            left: None,
        })
    }

    /// Takes the run's messages; writes a frame once both eyes of a stamp are in.
    fn take(
        &mut self,
        topics: &bumpstop_transport::topics::Topics,
        m: &bumpstop_transport::messages::Encoded,
    ) -> Result<()> {
        use bumpstop_models::Eye;
        use bumpstop_transport::messages::{Image, decode};
        let eye = if m.topic == topics.image(Eye::Left) {
            Eye::Left
        } else if m.topic == topics.image(Eye::Right) {
            Eye::Right
        } else {
            return Ok(());
        };
        let image: Image = decode(&m.bytes)?;
        let stamp = image.header.stamp.nanoseconds();
        match (eye, self.left.take()) {
            (Eye::Left, _) => self.left = Some((stamp, image.data)),
            (Eye::Right, Some((t, left))) if t == stamp => self
                .out
                .as_mut()
                .expect("open until finished")
                .write_rgb(&left, &image.data)
                .map_err(|e| anyhow::anyhow!("--video {}: {e}", self.path.display()))?,
            (Eye::Right, _) => {
                anyhow::bail!("--video: a right eye at {stamp} ns without its left")
            }
        }
        Ok(())
    }

    fn finish(mut self) -> Result<(std::path::PathBuf, u64)> {
        let frames = self
            .out
            .take()
            .expect("open until finished")
            .finish()
            .map_err(|e| anyhow::anyhow!("--video {}: {e}", self.path.display()))?;
        std::fs::rename(&self.partial, &self.path)
            .map_err(|e| anyhow::anyhow!("--video {}: cannot write: {e}", self.path.display()))?;
        Ok((self.path.clone(), frames))
    }
}

#[cfg(feature = "render")]
impl Drop for SideBySide {
    fn drop(&mut self) {
        // Renamed on success; otherwise the partial file goes.
        let _ = std::fs::remove_file(&self.partial);
    }
}
