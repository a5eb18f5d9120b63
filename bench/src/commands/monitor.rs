//! `bumpstop monitor`: run the monitor on a recording (`--input run.mcap`) or on the live bus,
//! write the displacement per method and frame (CSV), and — where the input carries the
//! simulator's truth (`<ns>/truth/camera_pose`) — compare each method with it.

use std::io::Write;
use std::path::Path;
use std::sync::Arc;

use anyhow::Result;
use bumpstop_models::Eye;
use bumpstop_transport::bus::Outlet;
use bumpstop_transport::messages::{Encoded, RosMessage, StringMessage, Time};
use bumpstop_transport::topics::Topics;

use crate::cli::MonitorArgs;
use bumpstop_diagnosis::baseline::Baseline;
use bumpstop_diagnosis::drive::DriveSetup;
use bumpstop_diagnosis::online::{Online, OnlineSettings, Published, Windowing};
use bumpstop_monitor::recording::{RecordingError, run_recordings};
use bumpstop_harness::truth::{Truth, compare};
use bumpstop_monitor::{Monitor, Sample};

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
    bumpstop_diagnosis::output::write_atomically(path, text.as_bytes())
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
    let online = online_settings(args)?;
    let calibration = args
        .calibration
        .as_deref()
        .map(bumpstop_transport::calibration_file::StereoCalibration::load)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--calibration: {e}"))?;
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
            let mut truth = Truth::from_messages(&truth);
            if let Some(csv) = &args.csv {
                write_csv(csv, &samples, &mut truth)?;
            }
            (compare(&samples, &mut truth, &monitor.counts), monitor)
        }
        true => {
            let run = run_bus(args, online, calibration.as_ref(), &mut verdicts)
                .map_err(|e| name_calibration(e, args))?;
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
    if args.json {
        let mut json = serde_json::to_value(&report)?;
        if args.diagnosis.diagnose
            && let Some(map) = json.as_object_mut()
        {
            let published: Vec<serde_json::Value> = verdicts
                .iter()
                .map(|v| serde_json::from_str(&v.json))
                .collect::<Result<_, _>>()?;
            map.insert("diagnosis".into(), published.into());
        }
        if let (Some(d), Some(map)) = (&delivery, json.as_object_mut()) {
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
        return Ok(());
    }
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
    if let Some(d) = &delivery {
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
    if args.diagnosis.diagnose {
        let topics = Topics::new(&args.bus.namespace);
        writeln!(
            out,
            "diagnosis: {} verdicts on {}",
            verdicts.len(),
            topics.diagnosis()
        )?;
        if let Some(last) = verdicts.last() {
            writeln!(
                out,
                "  last, to {:.1} s: {}",
                last.end_ns as f64 * 1e-9,
                last.summary
            )?;
        }
    }
    Ok(())
}

/// The running diagnosis' set-up from the flags, checked before anything starts.
fn online_settings(args: &MonitorArgs) -> Result<Option<Arc<OnlineSettings>>> {
    let d = &args.diagnosis;
    if !d.diagnose {
        return Ok(None);
    }
    if !args.input.is_empty() {
        anyhow::bail!(
            "--diagnose runs on the live bus; for a recording use `bumpstop diagnose --input`"
        );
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
        speed_kmh: d.speed_kmh.unwrap_or(f64::NAN),
        read: bumpstop_diagnosis::records::RecordRead {
            z_source: d.diagnose_from.into(),
            rate_hz: 100.0,
            namespace: args.bus.namespace.clone(),
            channels: Vec::new(),
        },
    };
    // The speed fails here, not in the first window.
    bumpstop_diagnosis::drive::config(&setup)?;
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

/// What the monitor's deliveries on the bus said of the link (sensor keys and truth): messages
/// received, lost against the source's end of stream (or, before it, the sequence gaps),
/// repeated and late; and how long they took.
#[derive(Debug, Default, serde::Serialize)]
struct Delivered {
    received: u64,
    lost: u64,
    gaps: u64,
    duplicated: u64,
    reordered: u64,
    /// Received without a sequence number (e.g. through a ROS 2 bridge): not counted for loss.
    unsequenced: u64,
    latency_ms: Latencies,
}

/// Latencies on one machine's wall clock, ms.
#[derive(Debug, Default, serde::Serialize)]
struct Latencies {
    /// From a source's send to the monitor's receipt, every message that carries its send time.
    delivery: Option<bumpstop_harness::latency::Percentiles>,
    /// From the send of a stereo pair's later eye to the publication of its displacement: the
    /// bus, the pairing, the wait for the IMU to pass the frame and the monitor's work.
    output: Option<bumpstop_harness::latency::Percentiles>,
}

/// When each camera frame's messages were sent, by stamp, until its displacement comes out.
#[derive(Default)]
struct FramesSent(std::collections::BTreeMap<u64, u64>);

impl FramesSent {
    /// Frames remembered at most (a minute at 90 Hz: frames that never pair are forgotten).
    const LIMIT: usize = 5_400;

    fn sent(&mut self, stamp_ns: u64, sent_wall_ns: u64) {
        let e = self.0.entry(stamp_ns).or_insert(sent_wall_ns);
        *e = (*e).max(sent_wall_ns);
        while self.0.len() > Self::LIMIT {
            self.0.pop_first();
        }
    }

    /// The latest send of the frame at `stamp_ns` (eyes within the pairing's 1 ms), forgetting
    /// it and everything before.
    fn out(&mut self, stamp_ns: u64) -> Option<u64> {
        let sent = self
            .0
            .range(stamp_ns.saturating_sub(1_000_000)..=stamp_ns + 1_000_000)
            .map(|(_, &w)| w)
            .max();
        while self
            .0
            .first_key_value()
            .is_some_and(|(&k, _)| k <= stamp_ns + 1_000_000)
        {
            self.0.pop_first();
        }
        sent
    }
}

/// A monitor run on the live bus.
struct BusRun {
    report: bumpstop_harness::truth::Report,
    monitor: Monitor,
    delivered: Delivered,
    /// The samples and truth, kept whole for a CSV (otherwise each sample is compared with
    /// truth and dropped, so that memory stays flat however long the run).
    kept: Option<(Vec<Sample>, Truth)>,
}

/// The monitor on the live bus, until a source ends its stream (or Ctrl-C).
fn run_bus(
    args: &MonitorArgs,
    online: Option<Arc<OnlineSettings>>,
    calibration: Option<&bumpstop_transport::calibration_file::StereoCalibration>,
    verdicts: &mut Vec<Published>,
) -> Result<BusRun> {
    let mut tally = bumpstop_transport::bus::Tally::default();
    let mut end = None;
    use bumpstop_transport::bus::{Bus, Delivery, Role};
    let topics = Topics::new(&args.bus.namespace);
    let bus = Bus::open(&super::bus_config(&args.bus), Role::Sink)?;
    // Images wait in a short queue: a monitor behind its camera pushes back on a lock-step
    // source rather than losing frames.
    let inlet = bus.inlet_from(&topics, args.ros.rmw_zenoh(), 64)?;
    super::interrupted();
    let mut monitor = Monitor::with_options(topics.clone(), args.options());
    if let Some(c) = calibration {
        monitor.fix_calibration(c.left.clone(), c.right.clone())?;
    }
    let mut truth = Truth::default();
    let keep = args.csv.is_some();
    let mut comparison = bumpstop_harness::truth::Comparison::new(keep);
    let mut kept: Vec<Sample> = Vec::new();
    let camera_keys: Vec<String> = [Eye::Left, Eye::Right]
        .into_iter()
        .flat_map(|e| [topics.image(e), topics.markers(e)])
        .collect();
    let (mut delivery, mut output) = (
        bumpstop_harness::latency::Histogram::new(),
        bumpstop_harness::latency::Histogram::new(),
    );
    let mut frames_sent = FramesSent::default();
    // Samples not yet published.
    let mut fresh: Vec<Sample> = Vec::new();
    // The output goes back on the bus, per method; consumers never slow the monitor down.
    let mut outlet = bus.outlet(&topics, "monitor", false)?;
    // Verdicts are few and none may be lost.
    let diagnosis_key = topics.diagnosis();
    let mut online = online.map(Online::start);
    if online.is_some() {
        outlet.declare_lossless(&diagnosis_key, StringMessage::TYPE)?;
    }
    let mut post = |v: Published, outlet: &mut Outlet| -> Result<()> {
        let msg = StringMessage {
            data: v.json.clone(),
        };
        outlet.publish(Encoded::new(
            diagnosis_key.clone(),
            Time::from_nanoseconds(v.end_ns),
            &msg,
        ))?;
        verdicts.push(v);
        Ok(())
    };
    let publish = |samples: &[Sample], outlet: &mut Outlet| -> Result<()> {
        use bumpstop_transport::messages::{Header, Point, PointStamped};
        for s in samples {
            let stamp = Time::from_nanoseconds(s.stamp_ns);
            // Every frame's quality, with or without a displacement.
            let quality = StringMessage {
                data: serde_json::json!({
                    "stamp_ns": s.stamp_ns,
                    "markers": s.markers,
                    "marker_lost": s.flags.marker_lost,
                    "handover": s.flags.handover,
                    "imu_gap": s.flags.imu_gap,
                })
                .to_string(),
            };
            outlet.publish(Encoded::new(topics.quality(), stamp, &quality))?;
            for (method, value) in [
                ("exact", s.exact_m),
                ("vision", s.vision_m),
                ("paper", s.paper_m),
            ] {
                if let Some(z) = value {
                    let msg = PointStamped {
                        header: Header {
                            stamp,
                            frame_id: "rig".into(),
                        },
                        point: Point { x: 0.0, y: 0.0, z },
                    };
                    outlet.publish(Encoded::new(topics.displacement(method), stamp, &msg))?;
                }
            }
        }
        Ok(())
    };
    // Publishes the fresh samples, hands them to the running diagnosis (also without new
    // samples: the worker's verdicts as they finish) and to the comparison with truth.
    let mut settle = |fresh: &mut Vec<Sample>,
                      finished: bool,
                      outlet: &mut Outlet,
                      online: &mut Option<Online>,
                      truth: &mut Truth,
                      frames_sent: &mut FramesSent|
     -> Result<()> {
        publish(fresh, outlet)?;
        let now = bumpstop_transport::bus::wall_ns();
        for s in fresh.iter() {
            if let Some(sent) = frames_sent.out(s.stamp_ns) {
                output.add(now.saturating_sub(sent));
            }
        }
        match (online.as_mut(), finished) {
            (Some(o), false) => {
                for v in o.push_samples(fresh) {
                    post(v, outlet)?;
                }
            }
            (Some(_), true) => {
                let o = online.take().expect("checked");
                for v in o.finish(fresh) {
                    post(v, outlet)?;
                }
            }
            (None, _) => {}
        }
        for s in fresh.drain(..) {
            comparison.push(s, truth);
            if keep {
                kept.push(s);
            }
        }
        Ok(())
    };
    loop {
        if super::interrupted() {
            break;
        }
        settle(
            &mut fresh,
            false,
            &mut outlet,
            &mut online,
            &mut truth,
            &mut frames_sent,
        )?;
        match inlet.recv_timeout(std::time::Duration::from_millis(50))? {
            Some(Delivery::Message(r)) => {
                tally.receive(&r.topic, r.sequence);
                if let Some(l) = r.latency() {
                    delivery.add(l.as_nanos() as u64);
                }
                if r.topic == topics.camera_pose() {
                    truth.push(&r.bytes);
                } else {
                    if r.topic == topics.imu()
                        && let Some(online) = online.as_mut()
                    {
                        online.push_imu(&r.bytes);
                    }
                    if let (true, Some(sent), Some(stamp)) = (
                        camera_keys.contains(&r.topic),
                        r.sent_wall_ns,
                        bumpstop_transport::messages::header_stamp(&r.bytes),
                    ) {
                        frames_sent.sent(stamp.nanoseconds(), sent);
                    }
                    fresh.extend(monitor.feed(&r.topic, &r.bytes));
                    if let Some(misfit) = &monitor.misfit {
                        return Err(bumpstop_monitor::CalibrationMisfit(misfit.clone()).into());
                    }
                }
            }
            Some(Delivery::End(e)) => {
                end = Some(e);
                break;
            }
            Some(Delivery::BadControl { .. }) | None => {}
        }
    }
    let delivered = Delivered {
        received: tally.total_received(),
        lost: match &end {
            Some(e) => tally.lost(e).values().sum(),
            None => tally.keys.values().map(|k| k.missing).sum(),
        },
        gaps: tally.total_gaps(),
        duplicated: tally.total_duplicated(),
        reordered: tally.total_reordered(),
        unsequenced: tally.total_unsequenced(),
        latency_ms: Latencies::default(),
    };
    fresh.extend(monitor.finish());
    settle(
        &mut fresh,
        true,
        &mut outlet,
        &mut online,
        &mut truth,
        &mut frames_sent,
    )?;
    drop(inlet);
    // The monitor's own end of stream: a recorder waiting for it (`record --sources 2`) gets
    // the last samples, which come after the sensors' end.
    outlet.finish()?;
    bus.close()?;
    let report = comparison.finish(&mut truth, &monitor.counts);
    Ok(BusRun {
        report,
        monitor,
        delivered: Delivered {
            latency_ms: Latencies {
                delivery: delivery.percentiles(),
                output: output.percentiles(),
            },
            ..delivered
        },
        kept: keep.then_some((kept, truth)),
    })
}
