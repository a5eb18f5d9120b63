//! The monitor run over an MCAP recording, as it would run on the bus: every message fed in
//! order, the truth the recording carries kept aside.

use std::path::Path;

use anyhow::{Context, Result};
use bumpstop_sensors::topics::Topics;

use super::truth::Truth;
use super::{Monitor, MonitorOptions, Sample};

/// Runs the monitor over a recording; returns its samples, the truth it carried and its counts.
pub fn run_recording(
    path: &Path,
    namespace: &str,
    options: MonitorOptions,
) -> Result<(Vec<Sample>, Truth, Monitor)> {
    let input = path.display().to_string();
    let file = std::fs::File::open(path).with_context(|| format!("{input}: cannot read"))?;
    let topics = Topics::new(namespace);
    let mut monitor = Monitor::with_options(topics.clone(), options);
    let mut truth = Truth::default();
    let mut samples = Vec::new();
    for m in bumpstop_sensors::recording::message_reader(std::io::BufReader::with_capacity(
        1 << 20,
        file,
    )) {
        let m = m.map_err(|e| anyhow::anyhow!("{input}: not a readable MCAP file: {e}"))?;
        if m.channel.topic == topics.camera_pose() {
            truth.push(&m.data);
        } else {
            samples.extend(monitor.feed(&m.channel.topic, &m.data));
        }
    }
    samples.extend(monitor.finish());
    Ok((samples, truth, monitor))
}
