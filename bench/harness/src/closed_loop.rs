//! A scenario closed-loop over a real bus: the simulator on its own thread (as a separate
//! process would be) publishing lock-step on a private Zenoh bus on loopback, the monitor in a
//! second session seeing only the bus messages. What else a harness needs from the stream — the
//! truth, the IMU's rates for a diagnosis — it taps from the same deliveries.

use std::time::Duration;

use anyhow::Result;
use bumpstop_models::Scenario;
use bumpstop_sensors::sim::source::SimSource;
use bumpstop_transport::bus::{Bus, BusConfig, Received, Role};
use bumpstop_transport::topics::Topics;

use crate::injector::{BusFault, Injector};
use crate::sink::{Listening, Sink, Taken, listen};
use crate::truth::Truth;
use bumpstop_monitor::{Monitor, MonitorOptions, Sample};

/// Longest the monitor waits for the simulator's next message before calling it stuck.
pub const SILENCE: Duration = Duration::from_secs(60);

/// The monitor in the loop: the truth kept apart, every other message tapped and fed.
struct MonitorSink<'a> {
    topics: Topics,
    monitor: Monitor,
    truth: Truth,
    samples: Vec<Sample>,
    tap: &'a mut dyn FnMut(&Received),
}

impl Sink for MonitorSink<'_> {
    fn message(&mut self, r: Received) -> Result<Taken> {
        if r.topic == self.topics.camera_pose() {
            self.truth.push(&r.bytes);
        } else {
            (self.tap)(&r);
            let samples = self.monitor.feed(&r.topic, &r.bytes);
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
    let clean = Injector::new(BusFault::Clean, Topics::new(namespace));
    run_over_bus_with(s, namespace, options, tap, clean)
}

/// [`run_over_bus`] with the simulator's messages sent through `injector`'s fault.
pub fn run_over_bus_with(
    s: &Scenario,
    namespace: &str,
    options: MonitorOptions,
    tap: &mut dyn FnMut(&Received),
    mut injector: Injector,
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    let endpoint = bumpstop_transport::bus::free_loopback_endpoint()?;
    let topics = Topics::new(namespace);
    let session = Bus::open(
        &BusConfig {
            connect: vec![endpoint.clone()],
            ..Default::default()
        },
        Role::Sink,
    )?;
    let inlet = session.inlet(&topics, 64)?;
    let scenario = s.clone();
    let source_topics = topics.clone();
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
        let mut messages = Vec::new();
        while sim.next_step(&mut messages)? {
            for m in messages.drain(..) {
                injector.publish(&mut outlet, m)?;
            }
        }
        injector.flush(&mut outlet)?;
        outlet.finish()?;
        bus.close()?;
        Ok(())
    });
    let mut sink = MonitorSink {
        topics: topics.clone(),
        monitor: Monitor::with_options(topics.clone(), options),
        truth: Truth::default(),
        samples: Vec::new(),
        tap,
    };
    let received = listen(
        &inlet,
        &mut sink,
        Listening {
            interrupted: &|| false,
            stop_after: None,
            sources: 1,
            silence: Some(SILENCE),
        },
    );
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
