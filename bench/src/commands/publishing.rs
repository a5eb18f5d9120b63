//! A source's time on the bus, shared by `camera`, `imu`, `replay` and `sim`: open a session,
//! declare the keys, wait for subscribers, publish the source, announce the end of stream and
//! close the session.

use std::time::Duration;

use anyhow::Result;
use bumpstop_sensors::pacing::{MissedSpan, Pacer};
use bumpstop_sensors::source::{Publishing, Run, Source, Tap};
use bumpstop_transport::bus::{Bus, BusError, EndOfStream, Outlet, Role};
use bumpstop_transport::topics::Topics;

use crate::cli::BusArgs;

/// When the first message may go: `--wait-for-subscribers`, `--wait-for-sinks`, and whether
/// the run is lossless (which waits 1 s for subscribers by default).
#[derive(Debug, Clone, Copy)]
pub struct Wait {
    /// `--wait-for-subscribers`, in seconds.
    pub subscribers: Option<f64>,
    /// `--wait-for-sinks`.
    pub sinks: usize,
    /// Whether the run is lossless.
    pub lossless: bool,
}

/// A source's open session on the bus and its outlet; `who` names the source on the bus and in
/// its notes on stderr.
#[derive(Debug)]
pub struct Session {
    // Before `bus`: the outlet goes first when a failed run drops both.
    outlet: Outlet,
    bus: Bus,
    who: &'static str,
}

/// A session whose end of stream is announced, still to be closed (a caller may finish its
/// files in between).
#[derive(Debug)]
pub struct Finished {
    /// What the end of stream announced.
    pub end: EndOfStream,
    bus: Bus,
}

impl Session {
    /// Opens the bus as source `who` (`lossless`: the bus blocks it rather than drop a message),
    /// declares `keys` and waits for subscribers as `wait` says.
    pub fn open(
        args: &BusArgs,
        topics: &Topics,
        who: &'static str,
        lossless: bool,
        keys: Vec<(String, String)>,
        wait: Wait,
    ) -> Result<Self> {
        let bus = Bus::open(&super::bus_config(args), Role::Source)?;
        let mut outlet = bus.outlet(topics, who, lossless)?;
        for (key, type_name) in keys {
            outlet.declare(&key, &type_name)?;
        }
        wait_for_subscribers(&outlet, wait, who)?;
        Ok(Self { outlet, bus, who })
    }

    /// Announces the end of stream; sinks that did not acknowledge it are named on stderr.
    pub fn finish(self) -> Result<Finished> {
        let finished = self.outlet.finish()?;
        if !finished.unacknowledged.is_empty() {
            eprintln!(
                "{}: no acknowledgement of the end of stream after {} s from sinks {}; they may miss the last messages",
                self.who,
                Outlet::ACK_TIMEOUT.as_secs(),
                finished.unacknowledged.join(", ")
            );
        }
        Ok(Finished {
            end: finished.end,
            bus: self.bus,
        })
    }

    /// Announces the end of stream and closes the session, then fails with the source's
    /// `failure` if it had one: the sinks hear the end even of a run that broke off.
    pub fn close<E>(self, failure: Option<E>) -> Result<EndOfStream>
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        let end = self.finish()?.close()?;
        match failure {
            Some(e) => Err(e.into()),
            None => Ok(end),
        }
    }
}

impl Finished {
    /// Closes the session, flushing what is queued.
    pub fn close(self) -> Result<EndOfStream> {
        self.bus.close()?;
        Ok(self.end)
    }
}

/// How a run is paced and when it stops, besides Ctrl-C: [`Publishing`] less the outlet and
/// the interrupt, which [`publish`] fills in.
pub struct Pace<'a> {
    /// Paces the messages against the wall clock.
    pub pacer: &'a mut Pacer,
    /// Wall-clock limit of the run.
    pub duration: Option<Duration>,
    /// Each message before it is published (a recorder, a video writer).
    pub tap: Tap<'a>,
    /// Each span of missed deadlines, once it closes.
    pub missed: &'a mut dyn FnMut(MissedSpan),
}

impl std::fmt::Debug for Pace<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pace")
            .field("pacer", &self.pacer)
            .field("duration", &self.duration)
            .finish_non_exhaustive()
    }
}

/// Publishes `source` on `session` (none: to the tap only) until it ends, Ctrl-C or the
/// duration; `progress` hears the source after every batch.
pub fn publish<S: Source>(
    source: &mut S,
    session: Option<&mut Session>,
    pace: Pace<'_>,
    progress: &mut dyn FnMut(&S, &Run<S::Error>),
) -> Result<Run<S::Error>> {
    let Pace {
        pacer,
        duration,
        tap,
        missed,
    } = pace;
    let to = Publishing {
        outlet: session.map(|s| &mut s.outlet),
        pacer,
        interrupted: &super::interrupted,
        duration,
        tap,
        missed,
    };
    Ok(bumpstop_sensors::source::publish(source, to, progress)?)
}

/// Waits for subscribers as `--wait-for-subscribers` says (default 1 s for lossless pacing, no
/// wait otherwise); a source with nobody listening still runs, with a note on stderr.
fn wait_for_subscribers(outlet: &Outlet, wait: Wait, who: &str) -> Result<()> {
    let sinks = wait.sinks;
    let seconds = match wait.subscribers {
        Some(0.0) if sinks == 0 => return Ok(()),
        Some(0.0) => anyhow::bail!(
            "--wait-for-sinks {sinks} with --wait-for-subscribers 0: nothing would be waited for; give the wait in seconds"
        ),
        Some(s) => super::positive("--wait-for-subscribers", s)?,
        None if sinks > 0 => 30.0,
        None if wait.lossless => 1.0,
        None => return Ok(()),
    };
    let timeout = Duration::from_secs_f64(seconds);
    let start = std::time::Instant::now();
    if sinks > 0 {
        // Those sinks first: the subscribers they bring count for the keys too.
        outlet.wait_for_sinks(sinks, timeout)?;
    }
    match outlet.wait_for_subscribers(timeout.saturating_sub(start.elapsed())) {
        Err(BusError::NoSubscriber { keys, .. }) => {
            eprintln!(
                "{who}: no subscriber on {} after {seconds} s; publishing anyway",
                keys.join(", ")
            );
            Ok(())
        }
        r => Ok(r?),
    }
}
