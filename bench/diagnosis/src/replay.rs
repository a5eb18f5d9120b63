//! The running diagnosis over a recorded drive: the windows `monitor --diagnose` cuts from the
//! live stream, cut from the monitor's samples of a recording and the IMU's rates in it, and
//! each diagnosed in turn. None is skipped: a recording waits for its diagnosis, so a drive
//! replayed gives every verdict the live monitor would have given with time to spare.

use std::collections::VecDeque;
use std::path::PathBuf;

use bumpstop_monitor::Sample;
use bumpstop_transport::messages::{Imu, decode};
use bumpstop_transport::topics::Topics;

use crate::change::ChangeDetector;
use crate::errors::{Context, Result, err};
use crate::online::{
    OnlineSettings, Published, RunningDiagnosis, Tick, collecting, diagnose_window,
};

/// What the running diagnosis reads of a drive's recordings besides the monitor's samples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recorded {
    /// The gyro's (stamp ns, pitch rate, roll rate) on `<ns>/imu/data`, in stamp order.
    pub rates: Vec<(u64, f64, f64)>,
    /// The car's (stamp ns, forward speed m/s) on `<ns>/vehicle/twist`, in stamp order.
    pub speeds: Vec<(u64, f64)>,
}

/// The gyro's rates and the car's speed in the recordings of one drive; messages that do not
/// decode or hold no finite values are passed over, as the live monitor passes them over.
pub fn recorded(paths: &[PathBuf], namespace: &str) -> Result<Recorded> {
    let topics = Topics::new(namespace);
    let (topic, twist) = (topics.imu(), topics.twist());
    let (mut rates, mut speeds) = (Vec::new(), Vec::new());
    for path in paths {
        let file = path.display();
        let reader = std::fs::File::open(path).with_context(|| format!("{file}: cannot read"))?;
        for m in bumpstop_transport::recording::message_reader(std::io::BufReader::with_capacity(
            1 << 20,
            reader,
        )) {
            let m = m.map_err(|e| err!("{file}: not a readable MCAP file: {e}"))?;
            if m.channel.topic == topic {
                rates.extend(gyro_rates(&m.data));
            } else if m.channel.topic == twist {
                speeds.extend(crate::speed::twist_speed(&m.data));
            }
        }
    }
    rates.sort_by_key(|r| r.0);
    speeds.sort_by_key(|r| r.0);
    Ok(Recorded { rates, speeds })
}

/// The gyro's (stamp ns, pitch rate, roll rate) of one `imu/data` message; `None` where it
/// does not decode or holds no finite rates.
pub fn gyro_rates(bytes: &[u8]) -> Option<(u64, f64, f64)> {
    let imu = decode::<Imu>(bytes).ok()?;
    let w = imu.angular_velocity;
    (w.x.is_finite() && w.y.is_finite()).then(|| (imu.header.stamp.nanoseconds(), w.y, w.x))
}

/// Every running verdict over a drive: `samples` (the monitor's, in stamp order) and the
/// gyro's rates and the car's speed ([`recorded`]) fed in stamp order, a verdict at each tick of `settings`'
/// windowing (`unknown` while the first window fills) and one on the stream's last window,
/// each with the change detector's alarm so far ([`ChangeDetector::mark`]).
pub fn replay(
    settings: &OnlineSettings,
    samples: &[Sample],
    recorded: &Recorded,
) -> Vec<Published> {
    let mut stream = Replay::new(settings);
    for &(t, v) in &recorded.speeds {
        stream.push_speed(t, v);
    }
    let mut out = Vec::new();
    for &r in &recorded.rates {
        out.extend(stream.push_rate(r));
    }
    for s in samples {
        out.extend(stream.push_sample(*s));
    }
    out.extend(stream.finish());
    out
}

/// The running diagnosis of [`replay`] fed as a drive streams in, so that whoever feeds it can
/// stop the drive once it has the verdicts it needs. Samples and rates may come in any
/// interleaving (each in stamp order): a sample goes in once a later rate shows that every
/// rate up to its stamp is in, the order [`replay`] feeds a whole recording in, so the
/// verdicts are the same.
#[derive(Debug)]
pub struct Replay<'a> {
    settings: &'a OnlineSettings,
    running: RunningDiagnosis,
    alarms: ChangeDetector,
    samples: VecDeque<Sample>,
    rates: VecDeque<(u64, f64, f64)>,
    newest_rate_ns: Option<u64>,
    skip_before_ns: u64,
}

impl<'a> Replay<'a> {
    /// An empty stream diagnosed with `settings`.
    pub fn new(settings: &'a OnlineSettings) -> Self {
        Self {
            settings,
            running: RunningDiagnosis::new(settings.windowing),
            alarms: ChangeDetector::for_windowing(&settings.windowing),
            samples: VecDeque::new(),
            rates: VecDeque::new(),
            newest_rate_ns: None,
            skip_before_ns: 0,
        }
    }

    /// From now on, windows that end before `end_ns` pass without a diagnosis or a verdict
    /// (for a caller that needs only a later one).
    pub fn skip_before(&mut self, end_ns: u64) {
        self.skip_before_ns = end_ns;
    }

    /// One of the gyro's (stamp ns, pitch rate, roll rate); the verdicts it lets through.
    pub fn push_rate(&mut self, rate: (u64, f64, f64)) -> Vec<Published> {
        self.newest_rate_ns = Some(self.newest_rate_ns.map_or(rate.0, |t| t.max(rate.0)));
        self.rates.push_back(rate);
        self.feed(false)
    }

    /// One of the car's (stamp ns, forward speed m/s), in stamp order: held for the windows it
    /// falls in, ahead of the samples if it comes early.
    pub fn push_speed(&mut self, t_ns: u64, speed_mps: f64) {
        self.running.push_speed(t_ns, speed_mps);
    }

    /// One of the monitor's samples; the verdicts it lets through.
    pub fn push_sample(&mut self, sample: Sample) -> Vec<Published> {
        self.samples.push_back(sample);
        self.feed(false)
    }

    /// At the end of the stream: the verdicts of what is held, and one on the last window.
    pub fn finish(&mut self) -> Vec<Published> {
        let mut out = self.feed(true);
        while let Some((t, pitch, roll)) = self.rates.pop_front() {
            self.running.push_rates(t, pitch, roll);
        }
        self.ticks(&mut out);
        if let Some(w) = self.running.last() {
            out.push(self.alarms.mark(diagnose_window(&w, self.settings)));
        }
        out
    }

    /// Passes on every held sample whose rates are all in (`all`: every held sample).
    fn feed(&mut self, all: bool) -> Vec<Published> {
        let mut out = Vec::new();
        while let Some(s) = self.samples.front() {
            let stamp = s.stamp_ns;
            if !all && self.newest_rate_ns.is_none_or(|t| t <= stamp) {
                break;
            }
            while let Some(&(t, pitch, roll)) = self.rates.front().filter(|r| r.0 <= stamp) {
                self.running.push_rates(t, pitch, roll);
                self.rates.pop_front();
            }
            if let Some(s) = self.samples.pop_front() {
                self.running.push_sample(&s);
            }
            self.ticks(&mut out);
        }
        out
    }

    /// The verdicts of every tick the stream has passed.
    fn ticks(&mut self, out: &mut Vec<Published>) {
        while let Some(tick) = self.running.tick() {
            let verdict = match tick {
                Tick::Window(w) if w.end_ns < self.skip_before_ns => continue,
                Tick::Window(w) => diagnose_window(&w, self.settings),
                Tick::Collecting { end_ns, held_s } => collecting(self.settings, end_ns, held_s),
            };
            out.push(self.alarms.mark(verdict));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::online::tests::{sample, settings};

    /// The verdicts without their timing.
    fn untimed(verdicts: Vec<Published>) -> Vec<serde_json::Value> {
        verdicts
            .into_iter()
            .map(|v| {
                let mut json: serde_json::Value = serde_json::from_str(&v.json).unwrap();
                json.as_object_mut().unwrap().remove("took_s");
                json
            })
            .collect()
    }

    /// Streamed live, the rates arriving late, the verdicts are those of the whole recording
    /// replayed.
    #[test]
    fn a_stream_gives_the_verdicts_of_its_recording() {
        let settings = settings(40.0, 20.0);
        let samples: Vec<Sample> = (0..41 * 30).map(|k| sample(k as f64 / 30.0)).collect();
        let rates: Vec<(u64, f64, f64)> = (0..41 * 100)
            .map(|k| {
                let t = k as f64 / 100.0;
                (
                    (t * 1e9) as u64,
                    (3.0 * t).cos() * 0.01,
                    (5.0 * t).cos() * 0.01,
                )
            })
            .collect();
        let recorded = Recorded {
            rates: rates.clone(),
            speeds: Vec::new(),
        };
        let whole = untimed(replay(&settings, &samples, &recorded));
        assert_eq!(whole.len(), 2, "collecting at 20 s, then the last window");
        assert!(
            whole[1]["window"]["duration_s"].as_f64() > Some(39.0),
            "{}",
            whole[1]
        );
        // Live: each rate arriving 50 ms after its stamp, the samples held until it does.
        let mut stream = Replay::new(&settings);
        let (mut live, mut next) = (Vec::new(), 0);
        for s in &samples {
            while next < rates.len() && rates[next].0 + 50_000_000 <= s.stamp_ns {
                live.extend(stream.push_rate(rates[next]));
                next += 1;
            }
            live.extend(stream.push_sample(*s));
        }
        for &r in &rates[next..] {
            live.extend(stream.push_rate(r));
        }
        live.extend(stream.finish());
        assert_eq!(untimed(live), whole);
    }
}
