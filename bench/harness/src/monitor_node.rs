//! The monitor as a node on the live bus: it subscribes to a namespace's sensors, publishes
//! the displacement per method, each frame's quality and the running verdict, compares the
//! samples with the simulator's truth where the bus carries it, and accounts for what the link
//! delivered (loss against the sources' end of stream, gaps, duplicates, latency).

use std::sync::Arc;

use anyhow::Result;
use bumpstop_diagnosis::online::{Online, OnlineSettings, Published};
use bumpstop_models::Eye;
use bumpstop_monitor::{Monitor, MonitorOptions, Sample};
use bumpstop_transport::bus::{Bus, BusConfig, Delivery, Outlet, Role, Tally, wall_ns};
use bumpstop_transport::calibration_file::StereoCalibration;
use bumpstop_transport::messages::{Encoded, RosMessage, StringMessage, Time};
use bumpstop_transport::ros2::RmwZenoh;
use bumpstop_transport::topics::Topics;

use crate::truth::{Report, Truth};

/// What the monitor's deliveries on the bus said of the link (sensor keys and truth): messages
/// received, lost against the source's end of stream (or, before it, the sequence gaps),
/// repeated and late; and how long they took.
#[derive(Debug, Default, serde::Serialize)]
pub struct Delivered {
    pub received: u64,
    pub lost: u64,
    pub gaps: u64,
    pub duplicated: u64,
    pub reordered: u64,
    /// Received without a sequence number (e.g. through a ROS 2 bridge): not counted for loss.
    pub unsequenced: u64,
    pub latency_ms: Latencies,
}

/// Latencies on one machine's wall clock, ms.
#[derive(Debug, Default, serde::Serialize)]
pub struct Latencies {
    /// From a source's send to the monitor's receipt, every message that carries its send time.
    pub delivery: Option<crate::latency::Percentiles>,
    /// From the send of a stereo pair's later eye to the publication of its displacement: the
    /// bus, the pairing, the wait for the IMU to pass the frame and the monitor's work.
    pub output: Option<crate::latency::Percentiles>,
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

/// Where and how the node runs.
#[derive(Debug)]
pub struct NodeSetup<'a> {
    pub bus: BusConfig,
    pub namespace: String,
    /// Read a ROS 2 graph on rmw_zenoh in this domain as the bench's own keys.
    pub ros: Option<RmwZenoh>,
    pub options: MonitorOptions,
    /// A fixed stereo calibration instead of the camera info on the bus.
    pub calibration: Option<&'a StereoCalibration>,
    /// The running verdict, published on `<ns>/monitor/diagnosis`.
    pub online: Option<Arc<OnlineSettings>>,
    /// Keep every sample and the truth for the caller (a CSV); otherwise each sample is compared
    /// with truth and dropped, so that memory stays flat however long the run.
    pub keep_samples: bool,
}

/// A monitor run on the live bus.
#[derive(Debug)]
pub struct NodeRun {
    pub report: Report,
    pub monitor: Monitor,
    pub delivered: Delivered,
    /// The running verdicts, as published.
    pub verdicts: Vec<Published>,
    /// The samples and truth, when [`NodeSetup::keep_samples`] asked for them.
    pub kept: Option<(Vec<Sample>, Truth)>,
}

/// Runs the monitor on the live bus until a source ends its stream or `interrupted` says so:
/// it publishes each frame's quality, the displacement per method and the running verdicts,
/// compares the samples with the simulator's truth where it is on the bus, and tallies what the
/// link delivered. `interrupted` is asked once before the loop (to install a handler) and then
/// every 50 ms.
pub fn run(setup: NodeSetup, interrupted: &dyn Fn() -> bool) -> Result<NodeRun> {
    let mut verdicts = Vec::new();
    let mut tally = Tally::default();
    let mut end = None;
    let topics = Topics::new(&setup.namespace);
    let bus = Bus::open(&setup.bus, Role::Sink)?;
    // Images wait in a short queue: a monitor behind its camera pushes back on a lock-step
    // source rather than losing frames.
    let inlet = bus.inlet_from(&topics, setup.ros, 64)?;
    interrupted();
    let mut monitor = Monitor::with_options(topics.clone(), setup.options);
    if let Some(c) = setup.calibration {
        monitor.fix_calibration(c.left.clone(), c.right.clone())?;
    }
    let mut truth = Truth::default();
    let keep = setup.keep_samples;
    let mut comparison = crate::truth::Comparison::new(keep);
    let mut kept: Vec<Sample> = Vec::new();
    let camera_keys: Vec<String> = [Eye::Left, Eye::Right]
        .into_iter()
        .flat_map(|e| [topics.image(e), topics.markers(e)])
        .collect();
    let (mut delivery, mut output) = (
        crate::latency::Histogram::new(),
        crate::latency::Histogram::new(),
    );
    let mut frames_sent = FramesSent::default();
    // Samples not yet published.
    let mut fresh: Vec<Sample> = Vec::new();
    // The output goes back on the bus, per method; consumers never slow the monitor down.
    let mut outlet = bus.outlet(&topics, "monitor", false)?;
    // Verdicts are few and none may be lost.
    let diagnosis_key = topics.diagnosis();
    let mut online = setup.online.map(Online::start);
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
        let now = wall_ns();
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
        if interrupted() {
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
    Ok(NodeRun {
        report,
        monitor,
        verdicts,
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
