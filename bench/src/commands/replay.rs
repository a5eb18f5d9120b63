//! `bumpstop replay`: publish an MCAP recording on the bus as if it were live sensors — the same
//! keys, types, CDR bytes and sensor stamps — paced by the recording's log times (× `--rate`) or
//! as fast as the consumers take it (`--fast`, lossless). The file is streamed, so memory stays
//! bounded whatever its length.

use std::fs::File;
use std::io::{BufReader, Write};
use std::time::Duration;

use anyhow::{Context, Result};
use bumpstop_sensors::pacing::{Pacer, Pacing};
use bumpstop_sensors::source::{Ended, Source};
use bumpstop_transport::messages::{Encoded, Time};
use bumpstop_transport::recording::Messages;
use bumpstop_transport::topics::Topics;

use super::publishing::{Pace, Session, Wait, publish};
use crate::cli::ReplayArgs;

/// An MCAP recording as a source: each message on its channel's key, stamped with its log
/// time (what the replay is paced by).
struct Replay {
    input: String,
    reader: Messages<BufReader<File>>,
    keys: Vec<(String, String)>,
    /// Messages read so far.
    count: u64,
}

/// Why a recording could not be replayed to its end.
#[derive(Debug)]
struct ReplayError(String);

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReplayError {}

impl Source for Replay {
    type Error = ReplayError;

    fn keys(&self) -> Vec<(String, String)> {
        self.keys.clone()
    }

    fn next(&mut self, out: &mut Vec<Encoded>) -> Result<bool, ReplayError> {
        let Some(message) = self.reader.next() else {
            return Ok(false);
        };
        let (input, count) = (&self.input, self.count);
        let message = message.map_err(|e| {
            ReplayError(format!(
                "{input}: not a readable MCAP file after {count} messages: {e}"
            ))
        })?;
        let Some(schema) = message.channel.schema.as_ref() else {
            return Err(ReplayError(format!(
                "{input}: channel {} has no schema; expected ROS 2 (ros2msg) schemas",
                message.channel.topic
            )));
        };
        if message.channel.message_encoding != "cdr" {
            return Err(ReplayError(format!(
                "{input}: channel {} is {:?}; expected cdr",
                message.channel.topic, message.channel.message_encoding
            )));
        }
        out.push(Encoded {
            topic: message.channel.topic.clone(),
            type_name: schema.name.clone(),
            stamp: Time::from_nanoseconds(message.log_time),
            bytes: message.data.into_owned(),
        });
        self.count += 1;
        Ok(true)
    }
}

impl Replay {
    /// Opens the recording at `path` (`input`, as messages name it) for streaming.
    fn open(path: &std::path::Path, input: &str) -> Result<Self> {
        let file = File::open(path).with_context(|| format!("{input}: cannot read"))?;
        // Every key is declared, and waited for, before the first message where the file lists
        // its channels; otherwise keys are declared as they come.
        let keys = bumpstop_transport::recording::summary(path)
            .map(|s| {
                s.channels
                    .values()
                    .filter_map(|c| Some((c.topic.clone(), c.schema.as_ref()?.name.clone())))
                    .collect()
            })
            .unwrap_or_default();
        Ok(Self {
            input: input.to_string(),
            reader: bumpstop_transport::recording::message_reader(BufReader::with_capacity(
                1 << 20,
                file,
            )),
            keys,
            count: 0,
        })
    }
}

pub fn run(args: &ReplayArgs, out: &mut dyn Write) -> Result<()> {
    let input = args.input.display().to_string();
    let pacing = if args.fast {
        Pacing::Lockstep
    } else {
        Pacing::Realtime {
            rate: super::positive("--rate", args.rate)?,
        }
    };
    let late = Duration::from_secs_f64(super::positive("--late-ms", args.late_ms)? * 1e-3);
    let topics = Topics::new(&args.bus.namespace);
    let mut view =
        super::live_view::start(&args.view, &topics, &super::live_view::default_car(), false)?;
    let mut source = Replay::open(&args.input, &input)?;
    let wait = Wait {
        subscribers: args.wait_for_subscribers,
        sinks: args.wait_for_sinks,
        lossless: pacing.lossless(),
    };
    let mut session = Session::open(
        &args.bus,
        &topics,
        "replay",
        pacing.lossless(),
        source.keys(),
        wait,
    )?;
    let mut pacer = Pacer::new(pacing, late);
    let bar =
        indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg}").expect("a valid template"),
    );
    let mut run = publish(
        &mut source,
        Some(&mut session),
        Pace {
            pacer: &mut pacer,
            duration: None,
            tap: &mut |m| {
                if let Some(v) = view.as_mut() {
                    v.see(&m.topic, &m.bytes);
                }
                Ok(())
            },
            missed: &mut |span| bar.println(format!("replay: {span}")),
        },
        &mut |_, run| {
            if run.messages % 64 == 0 && run.messages > 0 {
                let sensor = run.span_s();
                bar.set_message(format!(
                    "{} messages, sensor time {sensor:.2} s, {:.2}x real time",
                    run.messages,
                    sensor / run.wall.as_secs_f64().max(1e-9)
                ));
            }
        },
    )?;
    bar.finish_and_clear();
    super::live_view::finish(view);
    // The consumers hear the end of the stream even when the file broke off.
    let end = session.close(run.failure.take())?;
    let count = run.messages;
    let interrupted = run.ended == Ended::Interrupted;
    let wall = run.wall.as_secs_f64();
    let sensor = run.span_s();
    writeln!(
        out,
        "{}replayed {input}: {count} messages on {} keys, {sensor:.2} s of sensor time in {wall:.2} s ({:.2}x real time, {})",
        if interrupted { "interrupted: " } else { "" },
        end.published.len(),
        sensor / wall.max(1e-9),
        if args.fast {
            "fast, lossless".to_string()
        } else {
            format!("rate {}", args.rate)
        }
    )?;
    if let Some(line) = pacer.summary() {
        writeln!(out, "{line}")?;
    }
    Ok(())
}
