//! A scenario closed-loop over a real bus: the simulator on its own thread (as a separate
//! process would be) publishing lock-step on a private Zenoh bus on loopback, the monitor in a
//! second session seeing only the bus messages. What else a harness needs from the stream — the
//! truth, the IMU's rates for a diagnosis — it taps from the same deliveries, and it may end
//! the drive early once it has what it needs.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use anyhow::Result;
use bumpstop_models::Scenario;
use bumpstop_sensors::sim::source::SimSource;
use bumpstop_transport::bus::{Bus, BusConfig, Received, Role};
use bumpstop_transport::topics::Topics;

use crate::injector::{BusFault, Injector};
use crate::live_view::LiveView;
use crate::sink::{Listening, Sink, Taken, listen};
use crate::truth::Truth;
use bumpstop_monitor::{Monitor, MonitorOptions, Sample};

/// Longest the monitor waits for the simulator's next message before calling it stuck.
pub const SILENCE: Duration = Duration::from_secs(60);

/// With a watch that may take its time ([`run_over_bus_until`]): the most messages the
/// simulator sends ahead of those the monitor's side has taken. It waits on its own side
/// rather than fill the bus's queues, which would stall Zenoh's transport; and it stops close
/// to where the watch ends the drive.
const IN_FLIGHT: u64 = 256;

/// What sees each sensor message after the monitor, with the samples it gave; `false` ends the
/// drive there.
pub type Watch<'a> = &'a mut dyn FnMut(&Received, &[Sample]) -> bool;

/// The monitor in the loop: the truth kept apart, every other message fed and then watched.
struct MonitorSink<'a> {
    topics: Topics,
    monitor: Monitor,
    truth: Truth,
    samples: Vec<Sample>,
    watch: Watch<'a>,
    stop: Arc<AtomicBool>,
    taken: Arc<AtomicU64>,
    view: Option<&'a mut LiveView>,
}

impl Sink for MonitorSink<'_> {
    fn message(&mut self, r: Received) -> Result<Taken> {
        self.taken.fetch_add(1, Ordering::Relaxed);
        if let Some(v) = self.view.as_deref_mut() {
            v.see(&r.topic, &r.bytes);
        }
        if r.topic == self.topics.camera_pose() {
            self.truth.push(&r.bytes);
        } else {
            let samples = self.monitor.feed(&r.topic, &r.bytes);
            if let Some(v) = self.view.as_deref_mut() {
                v.samples(&samples);
                v.frame_markers(&self.monitor.take_frame_markers());
            }
            if !(self.watch)(&r, &samples) {
                self.stop.store(true, Ordering::Relaxed);
            }
            self.samples.extend(samples);
        }
        Ok(Taken::Kept)
    }
}

/// Runs `s` through the bus into a monitor set up with `options`, under `namespace`; `tap` sees
/// each sensor message as it arrives. Returns every sample, the truth the bus carried, and the
/// monitor (its counts).
pub fn run_over_bus(
    s: &Scenario,
    namespace: &str,
    options: MonitorOptions,
    tap: &mut dyn FnMut(&Received),
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    run_over_bus_until(s, namespace, options, &mut |r, _| {
        tap(r);
        true
    })
}

/// [`run_over_bus`], `watch` seeing each sensor message after the monitor, with the samples it
/// gave: the first `false` stops the simulator there, and the run returns what came so far.
/// The watch may take its time (diagnose a window): the simulator waits for it, at most
/// [`IN_FLIGHT`] messages ahead.
pub fn run_over_bus_until(
    s: &Scenario,
    namespace: &str,
    options: MonitorOptions,
    watch: Watch<'_>,
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    let clean = Injector::new(BusFault::Clean, Topics::new(namespace));
    run_through(s, namespace, options, watch, clean, true, None)
}

/// [`run_over_bus`] shown live in `view`: every message the monitor receives, its samples and
/// the tips it found.
pub fn run_over_bus_viewed(
    s: &Scenario,
    namespace: &str,
    options: MonitorOptions,
    view: &mut LiveView,
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    let clean = Injector::new(BusFault::Clean, Topics::new(namespace));
    run_through(
        s,
        namespace,
        options,
        &mut |_, _| true,
        clean,
        true,
        Some(view),
    )
}

/// [`run_over_bus`] with the simulator's messages sent through `injector`'s fault.
pub fn run_over_bus_with(
    s: &Scenario,
    namespace: &str,
    options: MonitorOptions,
    tap: &mut dyn FnMut(&Received),
    injector: Injector,
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    let mut watch = |r: &Received, _: &[Sample]| {
        tap(r);
        true
    };
    run_through(s, namespace, options, &mut watch, injector, false, None)
}

/// The closed loop; with `gated`, the simulator stays within [`IN_FLIGHT`] messages of the
/// monitor's side.
fn run_through(
    s: &Scenario,
    namespace: &str,
    options: MonitorOptions,
    watch: Watch<'_>,
    mut injector: Injector,
    gated: bool,
    view: Option<&mut LiveView>,
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    let stop = Arc::new(AtomicBool::new(false));
    let taken = Arc::new(AtomicU64::new(0));
    let endpoint = bumpstop_transport::bus::free_loopback_endpoint()?;
    let topics = Topics::new(namespace);
    let session = Bus::open(
        &BusConfig {
            connect: vec![endpoint.clone()],
            ..Default::default()
        },
        Role::Sink,
    )?;
    let inlet = session.inlet(&topics, if gated { 2 * IN_FLIGHT as usize } else { 64 })?;
    let scenario = s.clone();
    let source_topics = topics.clone();
    let stopped = stop.clone();
    let received = taken.clone();
    // The simulator (MuJoCo and its GL context) lives on its own thread.
    let source = std::thread::spawn(move || -> Result<()> {
        let bus = Bus::open(
            &BusConfig {
                listen: vec![endpoint],
                ..Default::default()
            },
            Role::Source,
        )?;
        let mut sim = SimSource::new(&scenario, source_topics.clone(), 90.0, true)?;
        let mut outlet = bus.outlet(&source_topics, "sim", true)?;
        for (key, type_name) in sim.keys() {
            outlet.declare(&key, type_name)?;
        }
        outlet.wait_for_sinks(1, Duration::from_secs(30))?;
        outlet.wait_for_subscribers(Duration::from_secs(30))?;
        let (mut messages, mut sent) = (Vec::new(), 0_u64);
        while !stopped.load(Ordering::Relaxed) && sim.next_step(&mut messages)? {
            for m in messages.drain(..) {
                injector.publish(&mut outlet, m)?;
                sent += 1;
            }
            while gated
                && sent > received.load(Ordering::Relaxed) + IN_FLIGHT
                && !stopped.load(Ordering::Relaxed)
            {
                std::thread::sleep(Duration::from_micros(200));
            }
        }
        // A drive ended early has no end of stream: its sink has left.
        if !stopped.load(Ordering::Relaxed) {
            injector.flush(&mut outlet)?;
            outlet.finish()?;
        }
        bus.close()?;
        Ok(())
    });
    let mut monitor = Monitor::with_options(topics.clone(), options);
    if view.is_some() {
        monitor.keep_frame_markers();
    }
    let mut sink = MonitorSink {
        topics: topics.clone(),
        monitor,
        truth: Truth::default(),
        samples: Vec::new(),
        watch,
        stop: stop.clone(),
        taken,
        view,
    };
    let received = listen(
        &inlet,
        &mut sink,
        Listening {
            interrupted: &|| stop.load(Ordering::Relaxed),
            stop_after: None,
            sources: 1,
            silence: Some(SILENCE),
        },
    );
    // A sink that gave up (the simulator silent for SILENCE, a bus error) stops the simulator
    // too: it would otherwise wait at the gate for a monitor that no longer takes anything.
    if received.is_err() {
        stop.store(true, Ordering::Relaxed);
    }
    // A drive ended early: what the simulator sends while it notices is drained, not left to
    // stall its publisher.
    if stop.load(Ordering::Relaxed) {
        while !source.is_finished() {
            let _ = inlet.recv_timeout(Duration::from_millis(10));
        }
    }
    // The simulator's own error says more than the silence it caused.
    drop(inlet);
    source
        .join()
        .map_err(|_| anyhow::anyhow!("the simulator thread panicked"))??;
    received?;
    let MonitorSink {
        mut monitor,
        truth,
        mut samples,
        ..
    } = sink;
    samples.extend(monitor.finish());
    session.close()?;
    Ok((samples, truth, monitor))
}
