//! The monitor as a node on the live bus: it subscribes to a namespace's sensors, publishes
//! the displacement per method, each frame's quality and the running verdict, compares the
//! samples with the simulator's truth where the bus carries it, and accounts for what the link
//! delivered (loss against the sources' end of stream, gaps, duplicates, latency).

use std::sync::Arc;

use anyhow::Result;
use bumpstop_diagnosis::change::ChangeDetector;
use bumpstop_diagnosis::online::{Online, OnlineSettings, Published};
use bumpstop_models::Eye;
use bumpstop_monitor::{Monitor, MonitorOptions, Sample};
use bumpstop_transport::bus::{Bus, BusConfig, Outlet, Received, Role, wall_ns};
use bumpstop_transport::calibration_file::StereoCalibration;
use bumpstop_transport::messages::{
    Encoded, Header, Point, PointStamped, RosMessage, StringMessage, Time, header_stamp,
};
use bumpstop_transport::ros2::RmwZenoh;
use bumpstop_transport::topics::Topics;

use crate::latency::Histogram;
use crate::live_view::LiveView;
use crate::sink::{Listening, Sink, Taken, listen};
use crate::truth::{Report, Truth};

/// What the monitor's deliveries on the bus said of the link (sensor keys and truth): messages
/// received, lost against the source's end of stream (or, before it, the sequence gaps),
/// repeated and late; and how long they took.
#[derive(Debug, Default, serde::Serialize)]
pub struct Delivered {
    /// Messages received.
    pub received: u64,
    /// Messages lost: against the sources' end of stream; before it, those the sequence gaps
    /// skipped.
    pub lost: u64,
    /// Jumps forward in the sequence.
    pub gaps: u64,
    /// Messages received again under the sequence number just received.
    pub duplicated: u64,
    /// Messages older than one already received.
    pub reordered: u64,
    /// Received without a sequence number (e.g. through a ROS 2 bridge): not counted for loss.
    pub unsequenced: u64,
    /// Delivery and output latencies, ms.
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
    /// The bus to open, as a sink.
    pub bus: BusConfig,
    /// The namespace whose sensors it reads and under which it publishes.
    pub namespace: String,
    /// Read a ROS 2 graph on rmw_zenoh in this domain as the bench's own keys.
    pub ros: Option<RmwZenoh>,
    /// The monitor's options.
    pub options: MonitorOptions,
    /// A fixed stereo calibration instead of the camera info on the bus.
    pub calibration: Option<&'a StereoCalibration>,
    /// The running verdict, published on `<ns>/monitor/diagnosis`.
    pub online: Option<Arc<OnlineSettings>>,
    /// Keep every sample and the truth for the caller (a CSV); otherwise each sample is compared
    /// with truth and dropped, so that memory stays flat however long the run.
    pub keep_samples: bool,
    /// A live view shown what the node receives and gives.
    pub view: Option<&'a mut LiveView>,
}

/// A monitor run on the live bus.
#[derive(Debug)]
pub struct NodeRun {
    /// The samples against the truth on the bus (no errors where it carried none).
    pub report: Report,
    /// The monitor after its run: its counts and estimates.
    pub monitor: Monitor,
    /// What the link delivered.
    pub delivered: Delivered,
    /// The running verdicts, as published.
    pub verdicts: Vec<Published>,
    /// The samples and truth, when [`NodeSetup::keep_samples`] asked for them.
    pub kept: Option<(Vec<Sample>, Truth)>,
}

/// The monitor as a [`Sink`]: what it has yet to publish, and where it goes.
struct Node<'a> {
    topics: Topics,
    monitor: Monitor,
    truth: Truth,
    comparison: crate::truth::Comparison,
    keep: bool,
    kept: Vec<Sample>,
    camera_keys: Vec<String>,
    frames_sent: FramesSent,
    /// From a frame's send to its displacement's publication, ns.
    output: Histogram,
    /// Samples not yet published.
    fresh: Vec<Sample>,
    /// The output goes back on the bus, per method; consumers never slow the monitor down.
    outlet: Outlet,
    online: Option<Online>,
    /// The change detector the verdicts pass through before they go out.
    alarms: Option<ChangeDetector>,
    diagnosis_key: String,
    verdicts: Vec<Published>,
    view: Option<&'a mut LiveView>,
    /// Sensor time the view is next shown the clock offset, ns.
    next_offset_ns: u64,
}

impl Node<'_> {
    /// Every frame's quality, with or without a displacement, and each method's displacement.
    fn publish(&mut self) -> Result<()> {
        for s in &self.fresh {
            let stamp = Time::from_nanoseconds(s.stamp_ns);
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
            self.outlet
                .publish(Encoded::new(self.topics.quality(), stamp, &quality))?;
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
                    self.outlet.publish(Encoded::new(
                        self.topics.displacement(method),
                        stamp,
                        &msg,
                    ))?;
                }
            }
        }
        Ok(())
    }

    /// A running verdict on the bus (never dropped) and in the run's list.
    fn post(&mut self, v: Published) -> Result<()> {
        let v = match &mut self.alarms {
            Some(detector) => detector.mark(v),
            None => v,
        };
        if let Some(view) = self.view.as_deref_mut() {
            view.verdict(&v.json);
        }
        let msg = StringMessage {
            data: v.json.clone(),
        };
        self.outlet.publish(Encoded::new(
            self.diagnosis_key.clone(),
            Time::from_nanoseconds(v.end_ns),
            &msg,
        ))?;
        self.verdicts.push(v);
        Ok(())
    }

    /// Publishes the fresh samples, hands them to the running diagnosis (also without new
    /// samples: the worker's verdicts as they finish) and to the comparison with truth.
    fn settle(&mut self, finished: bool) -> Result<()> {
        self.publish()?;
        self.show();
        let now = wall_ns();
        for s in &self.fresh {
            if let Some(sent) = self.frames_sent.out(s.stamp_ns) {
                self.output.add(now.saturating_sub(sent));
            }
        }
        let verdicts = match (self.online.as_mut(), finished) {
            (Some(o), false) => o.push_samples(&self.fresh),
            (Some(_), true) => {
                let o = self.online.take().expect("checked");
                o.finish(&self.fresh)
            }
            (None, _) => Vec::new(),
        };
        for v in verdicts {
            self.post(v)?;
        }
        for s in self.fresh.drain(..) {
            self.comparison.push(s, &mut self.truth);
            if self.keep {
                self.kept.push(s);
            }
        }
        Ok(())
    }
}

impl Node<'_> {
    /// The fresh samples, the frames' tips and, once a second of sensor time, the clock
    /// offset, to the live view.
    fn show(&mut self) {
        let Some(view) = self.view.as_deref_mut() else {
            return;
        };
        view.samples(&self.fresh);
        view.frame_markers(&self.monitor.take_frame_markers());
        if let (Some(last), Some(offset)) = (self.fresh.last(), self.monitor.clock_offset())
            && last.stamp_ns >= self.next_offset_ns
        {
            self.next_offset_ns = last.stamp_ns + 1_000_000_000;
            view.clock_offset(last.stamp_ns, &offset);
        }
    }
}

impl Sink for Node<'_> {
    fn idle(&mut self) -> Result<()> {
        self.settle(false)
    }

    fn message(&mut self, r: Received) -> Result<Taken> {
        if let Some(view) = self.view.as_deref_mut() {
            view.see(&r.topic, &r.bytes);
        }
        if r.topic == self.topics.camera_pose() {
            self.truth.push(&r.bytes);
            return Ok(Taken::Kept);
        }
        if let Some(online) = self.online.as_mut() {
            if r.topic == self.topics.imu() {
                online.push_imu(&r.bytes);
            } else if r.topic == self.topics.twist() {
                online.push_twist(&r.bytes);
            }
        }
        if let (true, Some(sent), Some(stamp)) = (
            self.camera_keys.contains(&r.topic),
            r.sent_wall_ns,
            header_stamp(&r.bytes),
        ) {
            self.frames_sent.sent(stamp.nanoseconds(), sent);
        }
        let samples = self.monitor.feed(&r.topic, &r.bytes);
        self.fresh.extend(samples);
        if let Some(misfit) = &self.monitor.misfit {
            return Err(bumpstop_monitor::CalibrationMisfit(misfit.clone()).into());
        }
        Ok(Taken::Kept)
    }
}

/// Runs the monitor on the live bus until a source ends its stream or `interrupted` says so:
/// it publishes each frame's quality, the displacement per method and the running verdicts,
/// compares the samples with the simulator's truth where it is on the bus, and tallies what the
/// link delivered. `interrupted` is asked once before the loop (to install a handler) and then
/// every 50 ms.
pub fn run(setup: NodeSetup, interrupted: &dyn Fn() -> bool) -> Result<NodeRun> {
    let topics = Topics::new(&setup.namespace);
    let bus = Bus::open(&setup.bus, Role::Sink)?;
    // Images wait in a short queue: a monitor behind its camera pushes back on a lock-step
    // source rather than losing frames.
    let inlet = bus.inlet_from(&topics, setup.ros, 64)?;
    interrupted();
    let mut monitor = Monitor::with_options(topics.clone(), setup.options);
    if setup.view.is_some() {
        monitor.keep_frame_markers();
    }
    if let Some(c) = setup.calibration {
        monitor.fix_calibration(c.left.clone(), c.right.clone())?;
    }
    let mut outlet = bus.outlet(&topics, "monitor", false)?;
    // Verdicts are few and none may be lost.
    let diagnosis_key = topics.diagnosis();
    let alarms = setup
        .online
        .as_ref()
        .map(|s| ChangeDetector::for_windowing(&s.windowing));
    let online = setup.online.map(Online::start);
    if online.is_some() {
        outlet.declare_lossless(&diagnosis_key, StringMessage::TYPE)?;
    }
    let mut node = Node {
        camera_keys: [Eye::Left, Eye::Right]
            .into_iter()
            .flat_map(|e| [topics.image(e), topics.markers(e)])
            .collect(),
        topics,
        monitor,
        truth: Truth::default(),
        comparison: crate::truth::Comparison::new(setup.keep_samples),
        keep: setup.keep_samples,
        kept: Vec::new(),
        frames_sent: FramesSent::default(),
        output: Histogram::new(),
        fresh: Vec::new(),
        outlet,
        online,
        alarms,
        diagnosis_key,
        verdicts: Vec::new(),
        view: setup.view,
        next_offset_ns: 0,
    };
    let listened = listen(
        &inlet,
        &mut node,
        Listening {
            interrupted,
            stop_after: None,
            sources: 1,
            silence: None,
        },
    )?;
    let tally = &listened.tally;
    let delivered = Delivered {
        received: tally.total_received(),
        lost: listened.total_lost(),
        gaps: tally.total_gaps(),
        duplicated: tally.total_duplicated(),
        reordered: tally.total_reordered(),
        unsequenced: tally.total_unsequenced(),
        latency_ms: Latencies {
            delivery: listened.latency.percentiles(),
            output: None,
        },
    };
    let tail = node.monitor.finish();
    node.fresh.extend(tail);
    node.settle(true)?;
    drop(inlet);
    let Node {
        monitor,
        mut truth,
        comparison,
        keep,
        kept,
        outlet,
        output,
        verdicts,
        ..
    } = node;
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
                output: output.percentiles(),
                ..delivered.latency_ms
            },
            ..delivered
        },
        kept: keep.then_some((kept, truth)),
    })
}
