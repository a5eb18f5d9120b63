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
            if let Ok(imu) = decode::<Imu>(&m.data) {
                let w = imu.angular_velocity;
                if w.x.is_finite() && w.y.is_finite() {
                    rates.push((imu.header.stamp.nanoseconds(), w.y, w.x));
                }
            }
        }
    }
    rates.sort_by_key(|r| r.0);
    Ok(rates)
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
    let mut running = RunningDiagnosis::new(settings.windowing);
    let mut out = Vec::new();
    let mut next = 0;
    for s in samples {
        while next < rates.len() && rates[next].0 <= s.stamp_ns {
            let (t, pitch, roll) = rates[next];
            running.push_rates(t, pitch, roll);
            next += 1;
        }
        running.push_sample(s);
        ticks(&mut running, settings, &mut out);
    }
    for &(t, pitch, roll) in &rates[next..] {
        running.push_rates(t, pitch, roll);
    }
    ticks(&mut running, settings, &mut out);
    if let Some(w) = running.last() {
        out.push(diagnose_window(&w, settings));
    }
    let mut alarms = ChangeDetector::for_windowing(&settings.windowing);
    out.into_iter().map(|v| alarms.mark(v)).collect()
}

/// The verdicts of every tick the stream has passed.
fn ticks(running: &mut RunningDiagnosis, settings: &OnlineSettings, out: &mut Vec<Published>) {
    while let Some(tick) = running.tick() {
        out.push(match tick {
            Tick::Window(w) => diagnose_window(&w, settings),
            Tick::Collecting { end_ns, held_s } => collecting(settings, end_ns, held_s),
        });
    }
}
