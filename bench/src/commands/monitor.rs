//! `bumpstop monitor`: run the monitor on a recording (`--input run.mcap`) or on the live bus,
//! write the displacement per method and frame (CSV), and — where the input carries the
//! simulator's truth (`<ns>/truth/camera_pose`) — compare each method with it.

use std::io::Write;
use std::path::Path;
use std::sync::Arc;

use anyhow::Result;
use bumpstop_transport::topics::Topics;

use crate::cli::{MonitorArgs, OnlineDiagnosisArgs};
use bumpstop_diagnosis::baseline::Baseline;
use bumpstop_diagnosis::change::{Alarm, Design, FALSE_ALARMS_PER_HOUR};
use bumpstop_diagnosis::drive::DriveSetup;
use bumpstop_diagnosis::online::Published;
use bumpstop_diagnosis::online::{OnlineSettings, Windowing};
use bumpstop_harness::monitor_node::{self, Delivered, NodeSetup};
use bumpstop_harness::truth::Report;
use bumpstop_harness::truth::{Truth, compare};
use bumpstop_monitor::Monitor;
use bumpstop_monitor::Sample;
use bumpstop_monitor::recording::{RecordingError, run_recordings};

fn write_csv(path: &Path, samples: &[Sample], truth: &mut Truth) -> Result<()> {
    let zero = samples.first().and_then(|s| truth.at(s.stamp_ns));
    let mut text = String::from(
        "time,truth_m,exact_m,vision_m,paper_m,markers,marker_lost,handover,imu_gap\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for s in samples {
        let t = truth.at(s.stamp_ns).zip(zero).map(|(z, z0)| z - z0);
        text += &format!(
            "{:.6},{},{},{},{},{},{},{},{}\n",
            s.stamp_ns as f64 * 1e-9,
            opt(t),
            opt(s.exact_m),
            opt(s.vision_m),
            opt(s.paper_m),
            s.markers,
            s.flags.marker_lost as u8,
            s.flags.handover as u8,
            s.flags.imu_gap as u8
        );
    }
    Ok(bumpstop_diagnosis::output::write_atomically(
        path,
        text.as_bytes(),
    )?)
}

/// A misfit of the calibration named with the folder it came from.
fn name_calibration(e: anyhow::Error, args: &MonitorArgs) -> anyhow::Error {
    match (
        &args.calibration,
        e.is::<bumpstop_monitor::CalibrationMisfit>(),
    ) {
        (Some(dir), true) => anyhow::anyhow!("--calibration {}: {e}", dir.display()),
        _ => e,
    }
}

pub fn run(args: &MonitorArgs, out: &mut dyn Write) -> Result<()> {
    if args.no_imu && args.marker_heights == crate::cli::MarkerHeightsArg::Unknown {
        anyhow::bail!(
            "--no-imu with --marker-heights unknown: without the IMU only level markers give the \
             tilt; use --marker-heights level"
        );
    }
    if args.view.foxglove.is_some() && !args.input.is_empty() {
        anyhow::bail!(
            "--foxglove with --input: the live view watches the live bus; to watch a recording, \
             run `bumpstop replay --foxglove FILE` and this monitor without --input"
        );
    }
    let online = online_settings(args)?;
    let calibration = args
        .calibration
        .as_deref()
        .map(bumpstop_transport::calibration_file::StereoCalibration::load)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--calibration: {e}"))?;
    let mut view = super::live_view::start(
        &args.view,
        &bumpstop_transport::topics::Topics::new(&args.bus.namespace),
        &super::live_view::default_car(),
        false,
    )?;
    let mut verdicts = Vec::new();
    let mut delivery = None;
    let (report, monitor) = match args.input.is_empty() {
        false => {
            let (samples, truth, monitor) = run_recordings(
                &args.input,
                &args.bus.namespace,
                args.options(),
                calibration.as_ref(),
            )
            .map_err(|e| match e {
                RecordingError::Misfit(m) => name_calibration(m.into(), args),
                e => e.into(),
            })?;
            if let Some(settings) = &online {
                let recorded =
                    bumpstop_diagnosis::replay::recorded(&args.input, &args.bus.namespace)?;
                verdicts = bumpstop_diagnosis::replay::replay(settings, &samples, &recorded);
            }
            let mut truth = Truth::from_messages(&truth);
            if let Some(csv) = &args.csv {
                write_csv(csv, &samples, &mut truth)?;
            }
            (compare(&samples, &mut truth, &monitor.counts), monitor)
        }
        true => {
            let setup = NodeSetup {
                bus: super::bus_config(&args.bus),
                namespace: args.bus.namespace.clone(),
                ros: args.ros.rmw_zenoh(),
                options: args.options(),
                calibration: calibration.as_ref(),
                online,
                keep_samples: args.csv.is_some(),
                view: view.as_mut(),
            };
            let run = monitor_node::run(setup, &super::interrupted)
                .map_err(|e| name_calibration(e, args))?;
            super::live_view::finish(view.take());
            verdicts = run.verdicts;
            if let (Some(csv), Some((samples, mut truth))) = (&args.csv, run.kept) {
                write_csv(csv, &samples, &mut truth)?;
            }
            delivery = Some(run.delivered);
            (run.report, run.monitor)
        }
    };
    for line in &monitor.log {
        eprintln!("monitor: refused {line}");
    }
    let from = match args.input.is_empty() {
        true => format!("on {}", Topics::new(&args.bus.namespace).diagnosis()),
        false => "over the recording".into(),
    };
    let outcome = Outcome {
        report,
        monitor: &monitor,
        delivery,
        diagnosis: match args.diagnosis.diagnose {
            true => Some(Diagnosis::new(verdicts, from, &args.diagnosis)?),
            false => None,
        },
    };
    if args.json {
        write_json(&outcome, out)
    } else {
        write_text(&outcome, out)
    }
}

/// What a run ends with, gathered once for the JSON and the text: the comparison with truth,
/// the monitor (its clock and mount estimates), the link's delivery on the bus and, with
/// `--diagnose`, the running diagnosis.
struct Outcome<'a> {
    report: Report,
    monitor: &'a Monitor,
    delivery: Option<Delivered>,
    diagnosis: Option<Diagnosis>,
}

/// The running diagnosis' verdicts, where they went, and the change detector over them; both
/// renderings of its block are here.
struct Diagnosis {
    verdicts: Vec<Published>,
    /// Where the verdicts went: `on <key>` (published), `over the recording` (replayed).
    from: String,
    /// The first alarm, as the last verdict carries it, and the detector's design.
    alarm: Option<Alarm>,
    design: Design,
}

impl Diagnosis {
    /// The verdicts, each carrying the change detector's alarm so far.
    fn new(verdicts: Vec<Published>, from: String, d: &OnlineDiagnosisArgs) -> Result<Self> {
        let alarm = match verdicts.last() {
            Some(v) => {
                let json: serde_json::Value = serde_json::from_str(&v.json)?;
                serde_json::from_value(json["alarm"].clone())?
            }
            None => None,
        };
        Ok(Self {
            verdicts,
            from,
            alarm,
            design: Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, d.window_s),
        })
    }

    /// The first alarm (`null` without one) and the detector's design, for the JSON.
    fn alarm_json(&self) -> Result<(serde_json::Value, serde_json::Value)> {
        Ok((
            serde_json::to_value(&self.alarm)?,
            serde_json::to_value(self.design)?,
        ))
    }

    /// The verdicts as published, for the JSON's `diagnosis` array.
    fn json(&self) -> Result<serde_json::Value> {
        let published: Vec<serde_json::Value> = self
            .verdicts
            .iter()
            .map(|v| serde_json::from_str(&v.json))
            .collect::<Result<_, _>>()?;
        Ok(published.into())
    }

    /// The verdicts' count and where they went, and the last one's summary, as text.
    fn write_text(&self, out: &mut dyn Write) -> Result<()> {
        writeln!(
            out,
            "diagnosis: {} verdicts {}",
            self.verdicts.len(),
            self.from
        )?;
        if let Some(last) = self.verdicts.last() {
            writeln!(
                out,
                "  last, to {:.1} s: {}",
                last.end_ns as f64 * 1e-9,
                last.summary
            )?;
        }
        match &self.alarm {
            Some(a) => writeln!(
                out,
                "  first alarm at {:.1} s: {} {} {} at {:.0} % (95 % interval {:.0}–{:.0} %)",
                a.time_s,
                a.component,
                a.corner,
                a.direction,
                a.ratio * 100.0,
                a.ratio_interval[0] * 100.0,
                a.ratio_interval[1] * 100.0
            )?,
            None => writeln!(
                out,
                "  no alarm (change detector designed for {} false alarms per hour)",
                self.design.false_alarms_per_hour
            )?,
        }
        Ok(())
    }
}

/// The run as JSON: the comparison with truth, the verdicts, the link, the clock and the mount.
fn write_json(o: &Outcome, out: &mut dyn Write) -> Result<()> {
    let (report, monitor) = (&o.report, o.monitor);
    let mut json = serde_json::to_value(report)?;
    if let (Some(d), Some(map)) = (&o.diagnosis, json.as_object_mut()) {
        map.insert("diagnosis".into(), d.json()?);
        let (alarm, design) = d.alarm_json()?;
        map.insert("first_alarm".into(), alarm);
        map.insert("change_detector".into(), design);
    }
    if let (Some(d), Some(map)) = (&o.delivery, json.as_object_mut()) {
        map.insert("bus".into(), serde_json::to_value(d)?);
    }
    if let Some(map) = json.as_object_mut() {
        map.insert(
            "clock_offset".into(),
            serde_json::to_value(monitor.clock_offset())?,
        );
        map.insert(
            "camera_mount".into(),
            serde_json::to_value(monitor.camera_mount())?,
        );
    }
    writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
    Ok(())
}

/// The run as text, one line per figure.
fn write_text(o: &Outcome, out: &mut dyn Write) -> Result<()> {
    let (report, monitor) = (&o.report, o.monitor);
    writeln!(
        out,
        "monitor: {} samples from {} stereo pairs ({} images, {} IMU samples; {} frames without partner, {} messages refused)",
        report.samples,
        report.counts.pairs,
        report.counts.images,
        report.counts.imu,
        report.counts.alone,
        report.counts.refused
    )?;
    if let Some(d) = &o.delivery {
        writeln!(
            out,
            "bus: {} messages received; lost {} ({} gaps), duplicated {}, late {}, without sequence numbers {}",
            d.received, d.lost, d.gaps, d.duplicated, d.reordered, d.unsequenced
        )?;
    }
    if let Some(c) = monitor.clock_offset() {
        writeln!(
            out,
            "camera clock against the IMU's: {:+.1} ± {:.1} ms ({})",
            c.estimate_ms,
            c.sd_ms,
            if c.applied {
                "applied"
            } else {
                "not significant: taken as 0"
            }
        )?;
    }
    if let Some(m) = monitor.camera_mount() {
        writeln!(
            out,
            "camera mount against the IMU: pitch {:+.3} ± {:.3} mrad, roll {:+.3} ± {:.3} mrad",
            m.pitch_mrad, m.pitch_sd_mrad, m.roll_mrad, m.roll_sd_mrad
        )?;
    }
    writeln!(
        out,
        "flags: marker lost {}, handover {}, IMU gap {}",
        report.flagged.marker_lost, report.flagged.handover, report.flagged.imu_gap
    )?;
    if let Some(t) = report.truth_peak_mm {
        writeln!(out, "truth peak {t:.2} mm")?;
        for (name, e) in [
            ("exact", report.exact),
            ("vision", report.vision),
            ("paper", report.paper),
        ] {
            if let Some(e) = e {
                writeln!(
                    out,
                    "{name:>6}: peak {:7.2} mm, peak error {:+6.2} mm, RMS error {:5.2} mm ({} samples)",
                    e.peak_mm, e.peak_error_mm, e.rms_error_mm, e.samples
                )?;
            }
        }
    }
    if let Some(d) = &o.diagnosis {
        d.write_text(out)?;
    }
    Ok(())
}

/// The running diagnosis' set-up from the flags, checked before anything starts.
fn online_settings(args: &MonitorArgs) -> Result<Option<Arc<OnlineSettings>>> {
    let d = &args.diagnosis;
    if !d.diagnose {
        return Ok(None);
    }
    let Some(method) = bumpstop_diagnosis::records::ZSource::from(d.diagnose_from).method() else {
        anyhow::bail!(
            "--diagnose-from truth: the running diagnosis reads the monitor's own output (exact, vision or paper)"
        );
    };
    let segment_s = bumpstop_modal::identify::IdentifyConfig::default().model_segment_s;
    if !(d.window_s.is_finite() && d.window_s >= segment_s) {
        anyhow::bail!(
            "--window-s: expected at least {segment_s} s (one road-model segment), got {}",
            d.window_s
        );
    }
    if !(d.every_s.is_finite() && d.every_s > 0.0) {
        anyhow::bail!("--every-s: expected seconds > 0, got {}", d.every_s);
    }
    let options = super::diagnose::options(d.false_alarm, d.max_dispersion)?;
    let baseline = Baseline::for_drive(d.baseline.as_deref(), &d.preset)?;
    let setup = DriveSetup {
        preset: d.preset.clone(),
        speed_kmh: d.speed_kmh,
        read: bumpstop_diagnosis::records::RecordRead {
            z_source: d.diagnose_from.into(),
            rate_hz: 100.0,
            namespace: args.bus.namespace.clone(),
            channels: Vec::new(),
        },
    };
    // A speed given fails here, not in the first window.
    if let Some(v) = d.speed_kmh {
        bumpstop_diagnosis::speed::DriveSpeed::given(v)
            .map_err(|e| anyhow::anyhow!("--speed-kmh: {e}"))?;
    }
    Ok(Some(Arc::new(OnlineSettings {
        windowing: Windowing {
            method,
            window_s: d.window_s,
            every_s: d.every_s,
        },
        setup,
        baseline,
        options,
    })))
}
