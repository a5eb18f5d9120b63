//! How a source paces its messages against the wall clock.
//!
//! - `lockstep`: as fast as the slowest consumer allows, nothing lost (the bus blocks the source
//!   while a consumer is behind);
//! - `realtime`: a message is due when the wall clock reaches its sensor stamp (× 1/rate since the
//!   first message); a source that is late reports the deadline it missed; consumers never slow it
//!   down, so a message that cannot be queued is dropped, like a live sensor's;
//! - `fast`: no waiting and no back-pressure (for recording straight to a file).

use std::time::{Duration, Instant};

/// The pacing of a source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// As fast as the slowest consumer allows; the bus blocks the source, nothing is lost.
    Lockstep,
    /// Wall-clock pacing at `rate` × real time.
    Realtime {
        /// Speed relative to real time (1 = real time, 2 = twice as fast).
        rate: f64,
    },
    /// No waiting and no back-pressure.
    Fast,
}

impl Pacing {
    /// Whether the bus may block the source rather than drop a message.
    pub fn lossless(&self) -> bool {
        matches!(self, Pacing::Lockstep)
    }

    /// The pacing's name: `lockstep`, `realtime` or `fast`.
    pub fn name(&self) -> &'static str {
        match self {
            Pacing::Lockstep => "lockstep",
            Pacing::Realtime { .. } => "realtime",
            Pacing::Fast => "fast",
        }
    }
}

/// A run of consecutive missed deadlines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissedSpan {
    /// Sensor time of the span's first late message (s).
    pub first_s: f64,
    /// Sensor time of its last late message (s).
    pub last_s: f64,
    /// Late messages in the span.
    pub messages: u64,
    /// Greatest lateness in the span, past the deadline.
    pub worst: Duration,
}

impl std::fmt::Display for MissedSpan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "missed deadlines from sensor time {:.4} s to {:.4} s: {} messages, up to {:.1} ms late",
            self.first_s,
            self.last_s,
            self.messages,
            self.worst.as_secs_f64() * 1e3
        )
    }
}

/// Waits for each message's deadline and keeps account of those missed.
#[derive(Debug)]
pub struct Pacer {
    pacing: Pacing,
    /// Wall clock and sensor time of the first message.
    origin: Option<(Instant, f64)>,
    tolerance: Duration,
    open: Option<MissedSpan>,
    /// Messages that missed their deadline, and the worst lateness.
    pub missed: u64,
    /// Greatest lateness over the run, past the deadline.
    pub worst: Duration,
}

impl Pacer {
    /// A message later than `tolerance` past its deadline has missed it.
    pub fn new(pacing: Pacing, tolerance: Duration) -> Self {
        Self {
            pacing,
            origin: None,
            tolerance,
            open: None,
            missed: 0,
            worst: Duration::ZERO,
        }
    }

    /// Waits until the message stamped `sensor_time_s` is due. Returns a span of missed
    /// deadlines when it closes (this message is on time again after late ones), so that the
    /// caller reports each span once.
    pub fn wait(&mut self, sensor_time_s: f64) -> Option<MissedSpan> {
        let Pacing::Realtime { rate } = self.pacing else {
            return None;
        };
        let now = Instant::now();
        let (wall0, t0) = *self.origin.get_or_insert((now, sensor_time_s));
        let due = wall0 + Duration::from_secs_f64(((sensor_time_s - t0) / rate).max(0.0));
        if now <= due {
            std::thread::sleep(due - now);
            return self.open.take();
        }
        let late = now - due;
        if late <= self.tolerance {
            return self.open.take();
        }
        self.missed += 1;
        self.worst = self.worst.max(late);
        let span = self.open.get_or_insert(MissedSpan {
            first_s: sensor_time_s,
            last_s: sensor_time_s,
            messages: 0,
            worst: Duration::ZERO,
        });
        span.last_s = sensor_time_s;
        span.messages += 1;
        span.worst = span.worst.max(late);
        None
    }

    /// One line on the deadlines missed over the run, if any were.
    pub fn summary(&self) -> Option<String> {
        (self.missed > 0).then(|| {
            format!(
                "missed {} deadlines (worst {:.1} ms late)",
                self.missed,
                self.worst.as_secs_f64() * 1e3
            )
        })
    }

    /// The span still open at the end of the run, if any.
    pub fn finish(&mut self) -> Option<MissedSpan> {
        self.open.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realtime_waits_for_the_stamp_and_reports_late_spans_once() {
        let mut p = Pacer::new(Pacing::Realtime { rate: 1.0 }, Duration::from_millis(2));
        let start = Instant::now();
        assert_eq!(p.wait(10.0), None, "the first message sets the origin");
        assert_eq!(p.wait(10.02), None);
        assert!(start.elapsed() >= Duration::from_millis(20));
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(p.wait(10.03), None, "late, span open");
        assert_eq!(p.wait(10.031), None);
        let span = p.wait(10.2).expect("on time again: the span closes");
        assert_eq!(span.messages, 2);
        assert_eq!((span.first_s, span.last_s), (10.03, 10.031));
        assert!(span.worst >= Duration::from_millis(15), "{span}");
        assert_eq!(p.missed, 2);
        assert!(p.summary().unwrap().starts_with("missed 2 deadlines"));
        assert_eq!(p.finish(), None);
    }

    #[test]
    fn lockstep_and_fast_never_wait() {
        for pacing in [Pacing::Lockstep, Pacing::Fast] {
            let mut p = Pacer::new(pacing, Duration::ZERO);
            let start = Instant::now();
            p.wait(0.0);
            p.wait(100.0);
            assert!(start.elapsed() < Duration::from_millis(50));
        }
        assert!(Pacing::Lockstep.lossless() && !Pacing::Fast.lossless());
    }
}
