//! `bumpstop record`: subscribe to everything under the namespace and write it to MCAP with the
//! ROS 2 schemas. Each message is checked before it is written — its type from the sample's
//! encoding or, failing that, from its key; its bytes decode as that type; an image's size agrees
//! with its header — and one that fails is dropped, counted and logged. Delivery is tallied per
//! key (sequence gaps, reordering, and what the source's end-of-stream says it sent).

use std::collections::BTreeMap;
use std::io::Write;
use std::time::Duration;

use anyhow::Result;
use bumpstop_harness::sink::{Listened, Listening, Sink, Taken, listen};
use bumpstop_transport::bus::{Bus, EndOfStream, Received, Role};
use bumpstop_transport::recording::Recorder;
use bumpstop_transport::topics::Topics;
use serde::Serialize;

use crate::cli::RecordArgs;
use bumpstop_harness::latency::LatencyMs;

/// Drop reasons are logged in full for the first few per key, then only counted.
const LOGGED_DROPS_PER_KEY: u64 = 5;

#[derive(Debug, Serialize)]
struct KeySummary {
    #[serde(flatten)]
    tally: bumpstop_transport::bus::KeyTally,
    lost: u64,
}

#[derive(Debug, Serialize)]
struct Summary {
    file: String,
    messages: u32,
    received: u64,
    dropped: u64,
    lost: u64,
    gaps: u64,
    reordered: u64,
    duplicated: u64,
    /// Received without a sequence number (e.g. through a ROS 2 bridge).
    unsequenced: u64,
    stopped_by: &'static str,
    sources: Vec<EndOfStream>,
    latency_ms: Option<LatencyMs>,
    keys: BTreeMap<String, KeySummary>,
}

impl Summary {
    /// The summary of a run that wrote `messages` to `file`.
    fn new(file: String, messages: u32, listened: Listened) -> Self {
        let Listened {
            stopped,
            tally,
            ends,
            lost,
            latency,
        } = listened;
        Summary {
            file,
            messages,
            received: tally.total_received(),
            dropped: tally.total_dropped(),
            lost: lost.values().sum(),
            gaps: tally.total_gaps(),
            reordered: tally.total_reordered(),
            duplicated: tally.total_duplicated(),
            unsequenced: tally.total_unsequenced(),
            stopped_by: stopped.name(),
            sources: ends,
            latency_ms: LatencyMs::of_histogram(&latency),
            keys: tally
                .keys
                .iter()
                .map(|(k, t)| {
                    (
                        k.clone(),
                        KeySummary {
                            tally: t.clone(),
                            lost: lost.get(k).copied().unwrap_or(0),
                        },
                    )
                })
                .collect(),
        }
    }
}

/// Writes each message that passes its checks; refuses, counts and logs the others.
struct RecordSink<'a> {
    recorder: &'a mut Recorder,
    /// Messages refused per key.
    drops: BTreeMap<String, u64>,
}

impl Sink for RecordSink<'_> {
    fn message(&mut self, r: Received) -> Result<Taken> {
        match r.checked() {
            Ok((type_name, stamp)) => {
                self.recorder
                    .write_raw(&r.topic, type_name, stamp, &r.bytes)?;
                Ok(Taken::Kept)
            }
            Err(why) => {
                let n = self.drops.entry(r.topic.clone()).or_default();
                *n += 1;
                if *n <= LOGGED_DROPS_PER_KEY {
                    eprintln!("record: dropped a message on {}: {why}", r.topic);
                }
                if *n == LOGGED_DROPS_PER_KEY {
                    eprintln!("record: further drops on {} are only counted", r.topic);
                }
                Ok(Taken::Dropped)
            }
        }
    }

    fn bad_control(&mut self, topic: &str, message: &str) {
        eprintln!("record: ignored a message on {topic}: {message}");
    }
}

pub fn run(args: &RecordArgs, out: &mut dyn Write) -> Result<()> {
    let stop_after = args
        .stop_after_s
        .map(|s| super::positive("--stop-after-s", s).map(Duration::from_secs_f64))
        .transpose()?;
    if args.sources == 0 && stop_after.is_none() {
        // Only Ctrl-C ends it; say so.
        eprintln!("record: --sources 0: recording until Ctrl-C");
    }
    let topics = Topics::new(&args.bus.namespace);
    // The session may wait for its source; a file that cannot be written is said before that.
    let mut recorder = Recorder::create_with(&args.output, super::compression(args.compression))?;
    super::interrupted();
    let bus = Bus::open(&super::bus_config(&args.bus), Role::Sink)?;
    let inlet = bus.inlet_from(&topics, args.ros.rmw_zenoh(), args.queue)?;
    super::interrupted();
    let mut sink = RecordSink {
        recorder: &mut recorder,
        drops: BTreeMap::new(),
    };
    let listened = listen(
        &inlet,
        &mut sink,
        Listening {
            interrupted: &super::interrupted,
            stop_after,
            sources: args.sources,
            silence: None,
        },
    )?;
    drop(inlet);
    // The file is finished before the session is closed: whatever the session's teardown
    // does, everything received is on disk under its own name.
    let messages = recorder.finish()?;
    if let Err(e) = bus.close() {
        eprintln!(
            "record: {} is complete; closing the bus failed: {e}",
            args.output.display()
        );
    }
    let summary = Summary::new(args.output.display().to_string(), messages, listened);
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&summary)?)?;
        return Ok(());
    }
    write_text(out, &summary)
}

/// Prints the summary as text: the totals, the latency and a line per key.
fn write_text(out: &mut dyn Write, s: &Summary) -> Result<()> {
    writeln!(
        out,
        "wrote {}: {} messages (stopped by {}); dropped {}, lost {}, gaps {}, reordered {}, duplicated {}, without sequence numbers {}",
        s.file,
        s.messages,
        s.stopped_by,
        s.dropped,
        s.lost,
        s.gaps,
        s.reordered,
        s.duplicated,
        s.unsequenced
    )?;
    if let Some(l) = s.latency_ms {
        writeln!(
            out,
            "latency: median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            l.median, l.p99, l.max
        )?;
    }
    writeln!(
        out,
        "{:<40} {:>9} {:>8} {:>6} {:>6} {:>9}",
        "key", "received", "dropped", "lost", "gaps", "reordered"
    )?;
    for (k, key) in &s.keys {
        writeln!(
            out,
            "{:<40} {:>9} {:>8} {:>6} {:>6} {:>9}",
            k, key.tally.received, key.tally.dropped, key.lost, key.tally.gaps, key.tally.reordered
        )?;
    }
    Ok(())
}
