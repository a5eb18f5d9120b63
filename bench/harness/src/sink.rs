//! One lifecycle for every sink on the bus: receive until the sources have ended their streams
//! (or an interrupt, or a wall-clock limit, or a silence that means the sources are gone),
//! tallying each key's delivery against its sequence numbers and the sources' end-of-stream
//! counts, and the delivery latency. What a message means is the [`Sink`]'s.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::Result;
use bumpstop_transport::bus::{Delivery, EndOfStream, Inlet, Received, Tally};

use crate::latency::Histogram;

/// What became of a message a sink was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Taken {
    /// Used: counted as received.
    Kept,
    /// Refused (it failed the sink's checks): counted as dropped.
    Dropped,
}

/// A consumer of the bus's messages.
pub trait Sink {
    /// A message arrived.
    fn message(&mut self, received: Received) -> Result<Taken>;

    /// Before each wait for a delivery: work that needs no message (publishing what is ready).
    fn idle(&mut self) -> Result<()> {
        Ok(())
    }

    /// A source's end of stream arrived.
    fn end(&mut self, _end: &EndOfStream) -> Result<()> {
        Ok(())
    }

    /// A sample on the end-of-stream key that is not one.
    fn bad_control(&mut self, _topic: &str, _message: &str) {}
}

/// When a run stops.
#[derive(Clone, Copy)]
pub struct Listening<'a> {
    /// Asked before every wait; `true` stops the run.
    pub interrupted: &'a dyn Fn() -> bool,
    /// Wall-clock limit of the run.
    pub stop_after: Option<Duration>,
    /// The ends of stream that end the run (0: only the interrupt or the limit do).
    pub sources: usize,
    /// Nothing delivered for this long is an error: the sources are gone.
    pub silence: Option<Duration>,
}

impl std::fmt::Debug for Listening<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Listening")
            .field("stop_after", &self.stop_after)
            .field("sources", &self.sources)
            .field("silence", &self.silence)
            .finish_non_exhaustive()
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stopped {
    /// The interrupt was asked.
    Interrupt,
    /// The wall-clock limit passed.
    Time,
    /// The sources it waited for ended their streams.
    EndOfStream,
}

impl Stopped {
    /// The reason in words, for reports.
    pub fn name(self) -> &'static str {
        match self {
            Stopped::Interrupt => "interrupt",
            Stopped::Time => "time",
            Stopped::EndOfStream => "end of stream",
        }
    }
}

/// What a run received.
#[derive(Debug)]
pub struct Listened {
    /// Why it stopped.
    pub stopped: Stopped,
    /// Delivery counts per key of the messages given to the sink (kept and dropped).
    pub tally: Tally,
    /// The sources' ends of stream, in arrival order.
    pub ends: Vec<EndOfStream>,
    /// Per key, the messages the ends of stream announced that never arrived.
    pub lost: BTreeMap<String, u64>,
    /// From a source's send to the receipt, every kept message that carries its send time, ns.
    pub latency: Histogram,
}

impl Listened {
    /// Messages lost: against the ends of stream where they came, else the sequence gaps.
    pub fn total_lost(&self) -> u64 {
        if self.ends.is_empty() {
            self.tally.keys.values().map(|k| k.missing).sum()
        } else {
            self.lost.values().sum()
        }
    }
}

/// How long one wait for a delivery lasts before the sink idles and the stops are asked again.
const POLL: Duration = Duration::from_millis(50);

/// Receives from `inlet` into `sink` until one of `how`'s stops.
pub fn listen(inlet: &Inlet, sink: &mut dyn Sink, how: Listening) -> Result<Listened> {
    let start = Instant::now();
    let mut run = Listened {
        stopped: Stopped::EndOfStream,
        tally: Tally::default(),
        ends: Vec::new(),
        lost: BTreeMap::new(),
        latency: Histogram::new(),
    };
    let mut last_delivery = Instant::now();
    run.stopped = loop {
        if (how.interrupted)() {
            break Stopped::Interrupt;
        }
        if how.stop_after.is_some_and(|d| start.elapsed() >= d) {
            break Stopped::Time;
        }
        sink.idle()?;
        let Some(delivery) = inlet.recv_timeout(POLL)? else {
            if let Some(s) = how.silence
                && last_delivery.elapsed() >= s
            {
                anyhow::bail!("the sources sent nothing for {} s", s.as_secs());
            }
            continue;
        };
        last_delivery = Instant::now();
        match delivery {
            Delivery::Message(r) => {
                let (topic, sequence, latency) = (r.topic.clone(), r.sequence, r.latency());
                match sink.message(r)? {
                    Taken::Kept => {
                        run.tally.receive(&topic, sequence);
                        if let Some(l) = latency {
                            run.latency.add(l.as_nanos() as u64);
                        }
                    }
                    Taken::Dropped => run.tally.drop(&topic),
                }
            }
            Delivery::End(end) => {
                for (k, n) in run.tally.lost(&end) {
                    *run.lost.entry(k).or_default() += n;
                }
                sink.end(&end)?;
                run.ends.push(end);
                if how.sources > 0 && run.ends.len() >= how.sources {
                    break Stopped::EndOfStream;
                }
            }
            Delivery::BadControl { topic, message } => sink.bad_control(&topic, &message),
        }
    };
    Ok(run)
}
