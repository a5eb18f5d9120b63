//! The running diagnosis over a recorded drive: the windows `monitor --diagnose` cuts from the
//! live stream, cut from the monitor's samples of a recording and the IMU's rates in it, and
//! each diagnosed in turn. None is skipped: a recording waits for its diagnosis, so a drive
//! replayed gives every verdict the live monitor would have given with time to spare.

use std::path::PathBuf;

use bumpstop_monitor::Sample;
use bumpstop_transport::messages::{Imu, decode};
use bumpstop_transport::topics::Topics;

use crate::change::ChangeDetector;
use crate::errors::{Context, Result, err};
use crate::online::{
    OnlineSettings, Published, RunningDiagnosis, Tick, collecting, diagnose_window,
};

/// The gyro's (stamp ns, pitch rate, roll rate) on `<namespace>/imu/data` of the recordings of
/// one drive, in stamp order; messages that do not decode or hold no finite rates are passed
/// over, as the live monitor passes them over.
pub fn imu_rates(paths: &[PathBuf], namespace: &str) -> Result<Vec<(u64, f64, f64)>> {
    let topic = Topics::new(namespace).imu();
    let mut rates = Vec::new();
    for path in paths {
        let file = path.display();
        let reader = std::fs::File::open(path).with_context(|| format!("{file}: cannot read"))?;
        for m in bumpstop_transport::recording::message_reader(std::io::BufReader::with_capacity(
            1 << 20,
            reader,
        )) {
            let m = m.map_err(|e| err!("{file}: not a readable MCAP file: {e}"))?;
            if m.channel.topic != topic {
                continue;
            }
            rates.extend(gyro_rates(&m.data));
        }
    }
    rates.sort_by_key(|r| r.0);
    Ok(rates)
}

/// The gyro's (stamp ns, pitch rate, roll rate) of one `imu/data` message; `None` where it
/// does not decode or holds no finite rates.
pub fn gyro_rates(bytes: &[u8]) -> Option<(u64, f64, f64)> {
    let imu = decode::<Imu>(bytes).ok()?;
    let w = imu.angular_velocity;
    (w.x.is_finite() && w.y.is_finite()).then(|| (imu.header.stamp.nanoseconds(), w.y, w.x))
}

/// Every running verdict over a drive: `samples` (the monitor's, in stamp order) and the
/// gyro's `rates` ([`imu_rates`]) fed in stamp order, a verdict at each tick of `settings`'
/// windowing (`unknown` while the first window fills) and one on the stream's last window,
/// each with the change detector's alarm so far ([`ChangeDetector::mark`]).
pub fn replay(
    settings: &OnlineSettings,
    samples: &[Sample],
    rates: &[(u64, f64, f64)],
) -> Vec<Published> {
    let mut out = Vec::new();
    replay_while(settings, samples, rates, &mut |v| {
        out.push(v.clone());
        true
    });
    out
}

/// [`replay`], each verdict handed to `take` as it comes, until `take` returns false: the
/// windows after that are never diagnosed.
pub fn replay_while(
    settings: &OnlineSettings,
    samples: &[Sample],
    rates: &[(u64, f64, f64)],
    take: &mut dyn FnMut(&Published) -> bool,
) {
    let mut running = RunningDiagnosis::new(settings.windowing);
    let mut alarms = ChangeDetector::for_windowing(&settings.windowing);
    let mut emit = |v: Published| take(&alarms.mark(v));
    let mut next = 0;
    for s in samples {
        while next < rates.len() && rates[next].0 <= s.stamp_ns {
            let (t, pitch, roll) = rates[next];
            running.push_rates(t, pitch, roll);
            next += 1;
        }
        running.push_sample(s);
        if !ticks(&mut running, settings, &mut emit) {
            return;
        }
    }
    for &(t, pitch, roll) in &rates[next..] {
        running.push_rates(t, pitch, roll);
    }
    if !ticks(&mut running, settings, &mut emit) {
        return;
    }
    if let Some(w) = running.last() {
        emit(diagnose_window(&w, settings));
    }
}

/// The verdicts of every tick the stream has passed, each handed to `emit` until it returns
/// false; whether every one was taken.
fn ticks(
    running: &mut RunningDiagnosis,
    settings: &OnlineSettings,
    emit: &mut dyn FnMut(Published) -> bool,
) -> bool {
    while let Some(tick) = running.tick() {
        let verdict = match tick {
            Tick::Window(w) => diagnose_window(&w, settings),
            Tick::Collecting { end_ns, held_s } => collecting(settings, end_ns, held_s),
        };
        if !emit(verdict) {
            return false;
        }
    }
    true
}
