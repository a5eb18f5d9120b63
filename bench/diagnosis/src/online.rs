//! The running diagnosis: the monitor's displacement and the IMU's gyro rates (and the car's
//! speed, where it publishes one) kept over a sliding window; every so often of sensor time the window is identified and diagnosed on a worker
//! thread, so the monitor never waits for it. Each verdict is the `diagnose` command's JSON
//! with the window it rests on.
//!
//! Until the window is full a verdict is `unknown` ("collecting"); at the end of the stream the
//! last window is diagnosed whatever its length. A worker behind its windows drops the oldest
//! one waiting and counts it (`windows_skipped`), so a slow machine gives fewer verdicts, never
//! a monitor that falls behind its sensors.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};

use crate::errors::Result;
use bumpstop_transport::messages::{Imu, decode};

use super::baseline::Baseline;
use super::drive::{Drive, DriveSetup, config, identify_input};
use super::speed::DriveSpeed;
use super::{Diagnosis, DiagnosisOptions, Verdict, diagnose};
use bumpstop_modal::identify::CorrelationStream;
use bumpstop_monitor::Sample;

/// The channels a window is identified on: the displacement and the gyro's rates.
pub const CHANNELS: [&str; 3] = bumpstop_models::channels::CAMERA_WITH_RATES;

/// How the stream is cut into windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Windowing {
    /// Which of the monitor's methods gives `z`: "exact", "vision" or "paper".
    pub method: &'static str,
    /// The window's length, s of sensor time (infinite: the whole stream).
    pub window_s: f64,
    /// Sensor time between windows, s (infinite: only the stream's last).
    pub every_s: f64,
}

impl Windowing {
    /// One window over the whole stream, cut at its end.
    pub fn whole(method: &'static str) -> Self {
        Self {
            method,
            window_s: f64::INFINITY,
            every_s: f64::INFINITY,
        }
    }
}

/// How the running diagnosis is set up.
#[derive(Debug, Clone)]
pub struct OnlineSettings {
    /// How the stream is cut into windows.
    pub windowing: Windowing,
    /// The drive; `setup.read.rate_hz` is the grid the window is resampled onto.
    pub setup: DriveSetup,
    /// The healthy car each window is diagnosed against.
    pub baseline: Baseline,
    /// What each diagnosis holds to.
    pub options: DiagnosisOptions,
}

/// A window of channels, cut from the stream and ready to identify.
#[derive(Debug, Clone)]
pub struct Window {
    /// The window's start, sensor-time stamp, ns.
    pub start_ns: u64,
    /// The window's end, sensor-time stamp, ns.
    pub end_ns: u64,
    /// z, pitch rate, roll rate: (stamp ns, value), sorted.
    pub series: [Vec<(u64, f64)>; 3],
    /// The car's speed over the window, (stamp ns, m/s), sorted (empty where none came).
    pub speed: Vec<(u64, f64)>,
    /// Windows dropped before this one because the worker was busy.
    pub skipped: u64,
    /// The stream's last window.
    pub last: bool,
}

/// What the stream is cut into windows from.
#[derive(Debug)]
pub struct RunningDiagnosis {
    windowing: Windowing,
    series: [VecDeque<(u64, f64)>; 3],
    speed: VecDeque<(u64, f64)>,
    /// Where both channels first had a sample, and the next tick after it.
    first_ns: Option<u64>,
    next_tick_ns: u64,
    /// The end of the last window diagnosed.
    last_end_ns: Option<u64>,
}

impl RunningDiagnosis {
    /// A running diagnosis that has received nothing yet.
    pub fn new(windowing: Windowing) -> Self {
        Self {
            windowing,
            series: Default::default(),
            speed: VecDeque::new(),
            first_ns: None,
            next_tick_ns: 0,
            last_end_ns: None,
        }
    }

    /// One monitor sample: its displacement by the chosen method, where it has one.
    pub fn push_sample(&mut self, s: &Sample) {
        let z = match self.windowing.method {
            "exact" => s.exact_m,
            "vision" => s.vision_m,
            _ => s.paper_m,
        };
        if let Some(z) = z.filter(|z| z.is_finite()) {
            push(&mut self.series[0], s.stamp_ns, z);
        }
    }

    /// One IMU message's bytes (already counted by the monitor; a malformed one is skipped).
    pub fn push_imu(&mut self, bytes: &[u8]) {
        let Ok(imu) = decode::<Imu>(bytes) else {
            return;
        };
        let w = imu.angular_velocity;
        self.push_rates(imu.header.stamp.nanoseconds(), w.y, w.x);
    }

    /// The gyro's pitch and roll rates at stamp `t_ns` (rad/s; a non-finite pair is skipped).
    pub fn push_rates(&mut self, t_ns: u64, pitch_rate: f64, roll_rate: f64) {
        if pitch_rate.is_finite() && roll_rate.is_finite() {
            push(&mut self.series[1], t_ns, pitch_rate);
            push(&mut self.series[2], t_ns, roll_rate);
        }
    }

    /// One `vehicle/twist` message's bytes (a malformed one is skipped).
    pub fn push_twist(&mut self, bytes: &[u8]) {
        if let Some((t, v)) = crate::speed::twist_speed(bytes) {
            self.push_speed(t, v);
        }
    }

    /// The car's forward speed at stamp `t_ns` (m/s; a non-finite one is skipped).
    pub fn push_speed(&mut self, t_ns: u64, speed_mps: f64) {
        if speed_mps.is_finite() {
            push(&mut self.speed, t_ns, speed_mps);
        }
    }

    /// The newest stamp every channel has reached.
    fn reached_ns(&self) -> Option<u64> {
        self.series
            .iter()
            .map(|s| s.back().map(|p| p.0))
            .min()
            .flatten()
    }

    /// What the stream gives at the next tick of sensor time, once every channel has passed it:
    /// a full window to diagnose, or how many seconds the window holds so far.
    pub fn tick(&mut self) -> Option<Tick> {
        let reached = self.reached_ns()?;
        let first = self.first()?;
        if reached < self.next_tick_ns {
            return None;
        }
        let end = self.next_tick_ns;
        self.next_tick_ns = self
            .next_tick_ns
            .saturating_add(seconds_ns(self.windowing.every_s));
        let window = seconds_ns(self.windowing.window_s);
        self.trim(end.saturating_sub(window));
        if end - first < window {
            return Some(Tick::Collecting {
                end_ns: end,
                held_s: (end - first) as f64 * 1e-9,
            });
        }
        Some(Tick::Window(self.cut(end - window, end, false)))
    }

    /// Where every channel has begun (once they all have).
    fn first(&mut self) -> Option<u64> {
        if self.first_ns.is_none() {
            let starts: Option<Vec<u64>> =
                self.series.iter().map(|s| s.front().map(|p| p.0)).collect();
            let f = starts?.into_iter().max()?;
            self.first_ns = Some(f);
            self.next_tick_ns = f.saturating_add(seconds_ns(self.windowing.every_s));
        }
        self.first_ns
    }

    /// The stream's last window, unless the last one diagnosed ends within a second of it.
    pub fn last(&mut self) -> Option<Window> {
        let end = self.reached_ns()?;
        let first = self.first()?;
        if self.last_end_ns.is_some_and(|e| end < e + 1_000_000_000) || end <= first {
            return None;
        }
        let start = end
            .saturating_sub(seconds_ns(self.windowing.window_s))
            .max(first);
        Some(self.cut(start, end, true))
    }

    fn cut(&mut self, start_ns: u64, end_ns: u64, last: bool) -> Window {
        self.last_end_ns = Some(end_ns);
        let copy = |s: &VecDeque<(u64, f64)>| -> Vec<(u64, f64)> {
            // The sample at or before the start and the one at or after the end bound the
            // interpolation.
            let from = s.partition_point(|p| p.0 <= start_ns).saturating_sub(1);
            let to = (s.partition_point(|p| p.0 < end_ns) + 1).min(s.len());
            s.range(from..to).copied().collect()
        };
        Window {
            start_ns,
            end_ns,
            series: [
                copy(&self.series[0]),
                copy(&self.series[1]),
                copy(&self.series[2]),
            ],
            speed: self
                .speed
                .iter()
                .filter(|p| p.0 >= start_ns && p.0 <= end_ns)
                .copied()
                .collect(),
            skipped: 0,
            last,
        }
    }

    /// Forgets what is older than a second before `start_ns`.
    fn trim(&mut self, start_ns: u64) {
        let keep = start_ns.saturating_sub(1_000_000_000);
        for s in self.series.iter_mut().chain([&mut self.speed]) {
            while s.len() > 2 && s[1].0 < keep {
                s.pop_front();
            }
        }
    }
}

/// What a tick of the running diagnosis gives.
#[derive(Debug)]
pub enum Tick {
    /// A full window to diagnose.
    Window(Window),
    /// The window still fills; the verdict is `unknown`.
    Collecting {
        /// The tick's sensor-time stamp, ns.
        end_ns: u64,
        /// Sensor time the window holds so far, s.
        held_s: f64,
    },
}

fn seconds_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// Appends a sample in stamp order: a stamp no newer than the last is dropped (a repeated or
/// reordered message).
fn push(series: &mut VecDeque<(u64, f64)>, t: u64, v: f64) {
    if series.back().is_none_or(|p| p.0 < t) {
        series.push_back((t, v));
    }
}

/// One running verdict: the JSON the bus carries and a line a person reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// The end of the window the verdict rests on, sensor-time stamp, ns.
    pub end_ns: u64,
    /// The verdict as the bus carries it: the `diagnose` command's JSON with its window.
    pub json: String,
    /// The model-based verdict in a line.
    pub summary: String,
}

/// A verdict as the bus carries it: the `diagnose` command's JSON, the window it rests on.
/// `took_s`: the worker's wall seconds on it (whether it keeps up with the step).
fn verdict_json(
    diagnosis: &Diagnosis,
    settings: &OnlineSettings,
    w: (u64, u64, u64),
    took_s: Option<f64>,
) -> Published {
    let (start_ns, end_ns, skipped) = w;
    let mut json = diagnosis.to_json();
    if let Some(map) = json.as_object_mut() {
        map.insert("took_s".into(), took_s.into());
        map.insert("stamp_ns".into(), end_ns.into());
        map.insert(
            "window".into(),
            serde_json::json!({
                "start_s": start_ns as f64 * 1e-9,
                "end_s": end_ns as f64 * 1e-9,
                "duration_s": (end_ns - start_ns) as f64 * 1e-9,
            }),
        );
        map.insert("windows_skipped".into(), skipped.into());
        map.insert("z_from".into(), settings.windowing.method.into());
        let speed = diagnosis
            .speed
            .as_ref()
            .map(|s| s.speed.kmh)
            .or(settings.setup.speed_kmh);
        map.insert("speed_kmh".into(), speed.into());
    }
    Published {
        end_ns,
        json: json.to_string(),
        summary: diagnosis.model.describe(),
    }
}

/// Both verdicts `unknown` for `reason`.
fn unknown(settings: &OnlineSettings, input: String, reason: String) -> Diagnosis {
    Diagnosis {
        input,
        baseline: settings.baseline.source.clone(),
        model: Verdict::unknown("model", &settings.options, reason.clone()),
        modal: Verdict::unknown("modal", &settings.options, reason),
        speed: None,
    }
}

fn window_name(start_ns: u64, end_ns: u64) -> String {
    format!(
        "bus window {:.1}–{:.1} s",
        start_ns as f64 * 1e-9,
        end_ns as f64 * 1e-9
    )
}

/// The verdict while the window fills.
pub fn collecting(settings: &OnlineSettings, end_ns: u64, held_s: f64) -> Published {
    let start_ns = end_ns - seconds_ns(held_s);
    let reason = format!(
        "collecting: the window holds {held_s:.1} s of the {:.1} s it needs",
        settings.windowing.window_s
    );
    let d = unknown(settings, window_name(start_ns, end_ns), reason);
    verdict_json(&d, settings, (start_ns, end_ns, 0), None)
}

/// Identifies and diagnoses one window; an identification that fails is an `unknown` verdict
/// with its reason, never an error.
pub fn diagnose_window(window: &Window, settings: &OnlineSettings) -> Published {
    let name = window_name(window.start_ns, window.end_ns);
    let started = std::time::Instant::now();
    let d = run_window(window, settings, &name)
        .unwrap_or_else(|e| unknown(settings, name.clone(), format!("{e:#}")));
    verdict_json(
        &d,
        settings,
        (window.start_ns, window.end_ns, window.skipped),
        Some(started.elapsed().as_secs_f64()),
    )
}

/// Identifies one window as a drive (`name` names it), its channels resampled onto
/// `setup.read.rate_hz`, at the speed given or else the one the window holds.
pub fn identify_window(window: &Window, setup: &DriveSetup, name: &str) -> Result<Drive> {
    let rate_hz = setup.read.rate_hz;
    let speed = match setup.speed_kmh {
        Some(v) => DriveSpeed::given(v)?,
        None => DriveSpeed::steady(
            &window.speed,
            (window.start_ns, window.end_ns),
            super::speed::SpeedSource::Key(
                bumpstop_transport::topics::Topics::new(&setup.read.namespace).twist(),
            ),
        )?,
    };
    let cfg = config(setup, speed.kmh)?;
    let names: Vec<String> = CHANNELS.iter().map(|c| c.to_string()).collect();
    let mut stream = CorrelationStream::new(&names, rate_hz, &cfg)?;
    let series: Vec<&[(u64, f64)]> = window.series.iter().map(Vec::as_slice).collect();
    crate::records::resample_series(
        &series,
        &CHANNELS,
        rate_hz,
        (window.start_ns, window.end_ns),
        &mut |row| Ok(stream.push(row)?),
    )?;
    let input = stream.finish()?;
    identify_input(&input, &PathBuf::from(name), setup, speed, &cfg)
}

fn run_window(window: &Window, settings: &OnlineSettings, name: &str) -> Result<Diagnosis> {
    let drive = identify_window(window, &settings.setup, name)?;
    diagnose(
        &drive,
        &settings.baseline,
        &settings.setup.preset,
        &settings.options,
    )
}

/// Diagnoses windows on its own thread, in order.
#[derive(Debug)]
pub struct Worker {
    windows: Option<SyncSender<Window>>,
    verdicts: Receiver<Published>,
    handle: Option<std::thread::JoinHandle<()>>,
    /// Windows dropped so far because the worker was busy.
    pub skipped: u64,
}

/// Windows that may wait for the worker.
const QUEUE: usize = 2;

impl Worker {
    /// Starts the worker's thread, which diagnoses each window handed over with `settings`.
    pub fn spawn(settings: Arc<OnlineSettings>) -> Self {
        let (windows, inbox) = std::sync::mpsc::sync_channel::<Window>(QUEUE);
        let (outbox, verdicts) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("diagnosis".into())
            .spawn(move || {
                for w in inbox {
                    if outbox.send(diagnose_window(&w, &settings)).is_err() {
                        break;
                    }
                }
            })
            .expect("a thread starts");
        Self {
            windows: Some(windows),
            verdicts,
            handle: Some(handle),
            skipped: 0,
        }
    }

    /// Hands a window over; a window that finds the queue full is dropped and counted, except
    /// the stream's last, which waits.
    pub fn submit(&mut self, mut window: Window) {
        let Some(tx) = &self.windows else {
            return;
        };
        window.skipped = self.skipped;
        if window.last {
            let _ = tx.send(window);
            return;
        }
        match tx.try_send(window) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.skipped += 1,
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    /// The verdicts finished so far.
    pub fn ready(&self) -> Vec<Published> {
        self.verdicts.try_iter().collect()
    }

    /// Waits for every window handed over; their verdicts.
    pub fn finish(mut self) -> Vec<Published> {
        self.windows = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        self.verdicts.try_iter().collect()
    }
}

/// The running diagnosis as a monitor drives it: the stream cut into windows, each diagnosed on
/// the worker, the verdicts handed back in order to publish.
#[derive(Debug)]
pub struct Online {
    settings: Arc<OnlineSettings>,
    running: RunningDiagnosis,
    worker: Worker,
}

impl Online {
    /// Starts the running diagnosis and its worker.
    pub fn start(settings: Arc<OnlineSettings>) -> Self {
        Self {
            running: RunningDiagnosis::new(settings.windowing),
            worker: Worker::spawn(settings.clone()),
            settings,
        }
    }

    /// One IMU message's bytes (a malformed one is skipped).
    pub fn push_imu(&mut self, bytes: &[u8]) {
        self.running.push_imu(bytes);
    }

    /// One `vehicle/twist` message's bytes (a malformed one is skipped).
    pub fn push_twist(&mut self, bytes: &[u8]) {
        self.running.push_twist(bytes);
    }

    /// The monitor's new samples; the verdicts ready to publish (while the window fills, and
    /// those the worker has finished).
    pub fn push_samples(&mut self, samples: &[Sample]) -> Vec<Published> {
        samples.iter().for_each(|s| self.running.push_sample(s));
        let mut out = Vec::new();
        while let Some(tick) = self.running.tick() {
            match tick {
                Tick::Window(w) => self.worker.submit(w),
                Tick::Collecting { end_ns, held_s } => {
                    out.push(collecting(&self.settings, end_ns, held_s))
                }
            }
        }
        out.extend(self.worker.ready());
        out
    }

    /// At the end of the stream: the last window diagnosed, every verdict still to come.
    pub fn finish(mut self, samples: &[Sample]) -> Vec<Published> {
        let mut out = self.push_samples(samples);
        if let Some(w) = self.running.last() {
            self.worker.submit(w);
        }
        out.extend(self.worker.finish());
        out
    }
}

#[cfg(test)]
pub(crate) mod tests;
