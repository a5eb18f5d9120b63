//! `bumpstop replay`: publish an MCAP recording on the bus as if it were live sensors — the same
//! keys, types, CDR bytes and sensor stamps — paced by the recording's log times (× `--rate`) or
//! as fast as the consumers take it (`--fast`, lossless). The file is streamed, so memory stays
//! bounded whatever its length.

use std::io::{BufReader, Write};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bumpstop_transport::bus::{Bus, Role};
use bumpstop_sensors::pacing::{Pacer, Pacing};
use bumpstop_transport::topics::Topics;

use crate::cli::ReplayArgs;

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
    let file = std::fs::File::open(&args.input).with_context(|| format!("{input}: cannot read"))?;
    let reader =
        bumpstop_transport::recording::message_reader(BufReader::with_capacity(1 << 20, file));
    let topics = Topics::new(&args.bus.namespace);
    let bus = Bus::open(&super::bus_config(&args.bus), Role::Source)?;
    let mut outlet = bus.outlet(&topics, "replay", pacing.lossless())?;
    // Every key is declared, and waited for, before the first message where the file lists its
    // channels; otherwise keys are declared as they come.
    if let Some(s) = bumpstop_transport::recording::summary(&args.input) {
        for c in s.channels.values() {
            if let Some(schema) = &c.schema {
                outlet.declare(&c.topic, &schema.name)?;
            }
        }
    }
    super::wait_for_subscribers(
        &outlet,
        args.wait_for_subscribers,
        args.wait_for_sinks,
        pacing.lossless(),
        "replay",
    )?;
    let mut pacer = Pacer::new(pacing, late);
    let bar =
        indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg}").expect("a valid template"),
    );
    let start = Instant::now();
    let (mut count, mut first_s, mut last_s) = (0u64, None, 0.0f64);
    let mut failure = None;
    let mut interrupted = false;
    for message in reader {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                failure = Some(anyhow::anyhow!(
                    "{input}: not a readable MCAP file after {count} messages: {e}"
                ));
                break;
            }
        };
        let Some(schema) = message.channel.schema.as_ref() else {
            failure = Some(anyhow::anyhow!(
                "{input}: channel {} has no schema; expected ROS 2 (ros2msg) schemas",
                message.channel.topic
            ));
            break;
        };
        if message.channel.message_encoding != "cdr" {
            failure = Some(anyhow::anyhow!(
                "{input}: channel {} is {:?}; expected cdr",
                message.channel.topic,
                message.channel.message_encoding
            ));
            break;
        }
        let t = message.log_time as f64 * 1e-9;
        first_s.get_or_insert(t);
        last_s = t;
        if let Some(span) = pacer.wait(t) {
            bar.println(format!("replay: {span}"));
        }
        outlet.publish_bytes(
            &message.channel.topic,
            &schema.name,
            message.data.into_owned(),
        )?;
        count += 1;
        if count % 64 == 0 {
            let sensor = last_s - first_s.unwrap_or(last_s);
            bar.set_message(format!(
                "{count} messages, sensor time {sensor:.2} s, {:.2}x real time",
                sensor / start.elapsed().as_secs_f64().max(1e-9)
            ));
        }
        if super::interrupted() {
            interrupted = true;
            break;
        }
    }
    if let Some(span) = pacer.finish() {
        bar.println(format!("replay: {span}"));
    }
    bar.finish_and_clear();
    // The consumers hear the end of the stream even when the file broke off.
    let end = super::finish_outlet(outlet, "replay")?;
    bus.close()?;
    if let Some(e) = failure {
        return Err(e);
    }
    let wall = start.elapsed().as_secs_f64();
    let sensor = last_s - first_s.unwrap_or(last_s);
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
