//! One lifecycle for every source, simulated or real: it says which keys it publishes, then
//! gives its messages batch by batch until it has no more; [`publish`] paces them against the
//! wall clock, hands each to the taps (a recording, a video) and to the bus, and stops at the
//! end of the source, on an interrupt or after a wall-clock duration. Opening the bus, waiting
//! for subscribers and announcing the end of stream stay with the caller, who owns the outlet.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use bumpstop_transport::bus::{BusError, Outlet};
use bumpstop_transport::messages::Encoded;

use crate::pacing::{MissedSpan, Pacer};

/// A producer of the bus's messages.
pub trait Source {
    /// Why the source could not go on (its run ends, and the outlet still announces the end).
    type Error: std::error::Error + Send + Sync + 'static;

    /// The keys and payload types it publishes, declared before the first message.
    fn keys(&self) -> Vec<(String, String)>;

    /// Appends its next messages to `out`, each stamped with its sensor time; `false` once it
    /// has no more. A batch may be empty (a device that sent nothing yet).
    fn next(&mut self, out: &mut Vec<Encoded>) -> Result<bool, Self::Error>;

    /// Appends what it still holds when the run ends (a reading half assembled).
    fn finish(&mut self, _out: &mut Vec<Encoded>) {}
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// The source had no more.
    Exhausted,
    /// The caller's interrupt said so.
    Interrupted,
    /// The wall-clock duration was reached.
    Duration,
    /// The source failed ([`Run::failure`]).
    Failed,
}

/// What a run published.
#[derive(Debug)]
pub struct Run<E> {
    /// Why the run stopped.
    pub ended: Ended,
    /// Messages published (handed to the tap and, with an outlet, to the bus).
    pub messages: u64,
    /// Sensor time of the first and the last message, s.
    pub first_s: Option<f64>,
    /// Sensor time of the last message (s; 0 before the first).
    pub last_s: f64,
    /// Wall time the run took.
    pub wall: Duration,
    /// The source's error, when it [`Ended::Failed`].
    pub failure: Option<E>,
    /// Where the run's wall time went.
    pub times: RunTimes,
    /// Messages that missed their deadline (real-time pacing), by key.
    pub late: BTreeMap<String, u64>,
}

/// Where a run's wall time went, stage by stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunTimes {
    /// In the source, making its messages.
    pub producing: Duration,
    /// Waiting for the messages' deadlines (real-time pacing).
    pub waiting: Duration,
    /// In the taps: recording, video.
    pub tapping: Duration,
    /// Handing the messages to the bus (lock-step pacing: also waiting for a consumer).
    pub publishing: Duration,
}

impl<E> Run<E> {
    /// Sensor time covered, s.
    pub fn span_s(&self) -> f64 {
        self.last_s - self.first_s.unwrap_or(self.last_s)
    }
}

/// Why [`publish`] could not go on: the bus or a tap failed (the source's own failure is a
/// [`Run::failure`], not an error).
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// Publishing on the bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The tap (a recorder, a video writer) failed.
    #[error(transparent)]
    Tap(TapError),
}

/// What a tap may fail with.
pub type TapError = Box<dyn std::error::Error + Send + Sync>;

/// Sees each message before it is published (a recorder, a video writer).
pub type Tap<'a> = &'a mut dyn FnMut(&Encoded) -> Result<(), TapError>;

/// Where a run's messages go and when it stops.
pub struct Publishing<'a> {
    /// The bus; none for a run that only records.
    pub outlet: Option<&'a mut Outlet>,
    /// Paces the messages against the wall clock and counts missed deadlines.
    pub pacer: &'a mut Pacer,
    /// Asked after every batch; `true` stops the run.
    pub interrupted: &'a dyn Fn() -> bool,
    /// Wall-clock limit of the run.
    pub duration: Option<Duration>,
    /// Each message before it is published (a recorder, a video writer).
    pub tap: Tap<'a>,
    /// Each span of missed deadlines, once it closes.
    pub missed: &'a mut dyn FnMut(MissedSpan),
}

impl std::fmt::Debug for Publishing<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publishing")
            .field("pacer", &self.pacer)
            .field("duration", &self.duration)
            .finish_non_exhaustive()
    }
}

/// Declares `source`'s keys on `outlet`.
pub fn declare(source: &impl Source, outlet: &mut Outlet) -> Result<(), BusError> {
    for (key, type_name) in source.keys() {
        outlet.declare(&key, &type_name)?;
    }
    Ok(())
}

/// Runs `source` to its end (or the interrupt, or the duration): each message waits for its
/// stamp's deadline, goes to the tap and then to the bus. `progress` hears the source after
/// every batch.
pub fn publish<S: Source>(
    source: &mut S,
    to: Publishing,
    progress: &mut dyn FnMut(&S, &Run<S::Error>),
) -> Result<Run<S::Error>, PublishError> {
    let Publishing {
        mut outlet,
        pacer,
        interrupted,
        duration,
        tap,
        missed,
    } = to;
    let start = Instant::now();
    let mut run = Run {
        ended: Ended::Exhausted,
        messages: 0,
        first_s: None,
        last_s: 0.0,
        wall: Duration::ZERO,
        failure: None,
        times: RunTimes::default(),
        late: BTreeMap::new(),
    };
    let mut batch = Vec::new();
    let mut send =
        |batch: &mut Vec<Encoded>, run: &mut Run<S::Error>| -> Result<(), PublishError> {
            for m in batch.drain(..) {
                let t = m.stamp.seconds();
                run.first_s.get_or_insert(t);
                run.last_s = t;
                let (missed_before, waited) = (pacer.missed, Instant::now());
                if let Some(span) = pacer.wait(t) {
                    missed(span);
                }
                if pacer.missed > missed_before {
                    *run.late.entry(m.topic.clone()).or_default() += 1;
                }
                let tapped = Instant::now();
                run.times.waiting += tapped - waited;
                tap(&m).map_err(PublishError::Tap)?;
                let published = Instant::now();
                run.times.tapping += published - tapped;
                if let Some(o) = outlet.as_deref_mut() {
                    o.publish(m)?;
                }
                run.times.publishing += published.elapsed();
                run.messages += 1;
            }
            Ok(())
        };
    loop {
        if interrupted() {
            run.ended = Ended::Interrupted;
            break;
        }
        if duration.is_some_and(|d| start.elapsed() >= d) {
            run.ended = Ended::Duration;
            break;
        }
        let produced = Instant::now();
        let next = source.next(&mut batch);
        run.times.producing += produced.elapsed();
        match next {
            Ok(more) => {
                send(&mut batch, &mut run)?;
                run.wall = start.elapsed();
                progress(source, &run);
                if !more {
                    break;
                }
            }
            Err(e) => {
                run.ended = Ended::Failed;
                run.failure = Some(e);
                break;
            }
        }
    }
    source.finish(&mut batch);
    send(&mut batch, &mut run)?;
    if let Some(span) = pacer.finish() {
        missed(span);
    }
    run.wall = start.elapsed();
    Ok(run)
}
