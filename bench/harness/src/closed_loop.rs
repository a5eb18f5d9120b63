//! A scenario closed-loop over a real bus: the simulator on its own thread (as a separate
//! process would be) publishing lock-step on a private Zenoh bus on loopback, the monitor in a
//! second session seeing only the bus messages. What else a harness needs from the stream — the
//! truth, the IMU's rates for a diagnosis — it taps from the same deliveries.

use std::time::Duration;

use anyhow::Result;
use bumpstop_models::Scenario;
use bumpstop_transport::bus::{Bus, BusConfig, Delivery, Received, Role};
use bumpstop_sensors::sim::source::SimSource;
use bumpstop_transport::topics::Topics;

use super::bus_faults::{BusFault, Injector};
use crate::truth::Truth;
use bumpstop_monitor::{Monitor, MonitorOptions, Sample};

/// Longest the monitor waits for the simulator's next message before calling it stuck.
pub const SILENCE: Duration = Duration::from_secs(60);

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
    let sink = Bus::open(
        &BusConfig {
            connect: vec![endpoint.clone()],
            ..Default::default()
        },
        Role::Sink,
    )?;
    let inlet = sink.inlet(&topics, 64)?;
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
    let mut monitor = Monitor::with_options(topics.clone(), options);
    let mut truth = Truth::default();
    let mut samples = Vec::new();
    let received = (|| -> Result<()> {
        loop {
            match inlet.recv_timeout(SILENCE)? {
                Some(Delivery::Message(r)) if r.topic == topics.camera_pose() => {
                    truth.push(&r.bytes)
                }
                Some(Delivery::Message(r)) => {
                    tap(&r);
                    samples.extend(monitor.feed(&r.topic, &r.bytes));
                }
                Some(Delivery::End(_)) => return Ok(()),
                Some(Delivery::BadControl { .. }) => {}
                None => anyhow::bail!("the simulator sent nothing for {} s", SILENCE.as_secs()),
            }
        }
    })();
    // The simulator's own error says more than the silence it caused.
    drop(inlet);
    source
        .join()
        .map_err(|_| anyhow::anyhow!("the simulator thread panicked"))??;
    received?;
    samples.extend(monitor.finish());
    sink.close()?;
    Ok((samples, truth, monitor))
}
