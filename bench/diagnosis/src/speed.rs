//! The drive's speed: given (`--speed-kmh`), or the one the car published on
//! `<ns>/vehicle/twist` (`twist.linear.x`) over the record — an MCAP recording, or a window of
//! the bus. The road passes assume one speed, so a record whose speed moves more than
//! [`MAX_SPEED_CHANGE`] about its mean, or whose speed covers too little of it, is refused with
//! the range it held.

use std::path::Path;

use serde::Serialize;

use crate::errors::{Context, Result, bail, err};
use bumpstop_transport::messages::{TwistStamped, decode};
use bumpstop_transport::topics::Topics;

/// Largest departure of a record's speed from its mean (its 1st and 99th percentiles, as a
/// share of the mean) that is taken as one speed.
pub const MAX_SPEED_CHANGE: f64 = 0.03;

/// Share of the record the speed's samples must span.
pub const MIN_SPEED_COVERAGE: f64 = 0.9;

/// Where a drive's speed came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SpeedFrom {
    /// Given by whoever asked (`--speed-kmh`).
    Given,
    /// Read from the record's `vehicle/twist`.
    Recorded,
}

/// Where in a record its speed was read: a bus key, or a CSV record's
/// [`crate::records::SPEED_COLUMN`]. Written as the key, or as "column `speed_mps`"; shown in
/// prose in backticks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SpeedSource {
    /// A key of the recording or the bus (`<ns>/vehicle/twist`).
    Key(String),
    /// A CSV record's speed column.
    Column,
}

impl SpeedSource {
    /// The source as JSON carries it.
    pub fn name(&self) -> String {
        match self {
            Self::Key(k) => k.clone(),
            Self::Column => format!("column `{}`", crate::records::SPEED_COLUMN),
        }
    }
}

impl std::fmt::Display for SpeedSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Key(k) => write!(f, "`{k}`"),
            Self::Column => f.write_str(&self.name()),
        }
    }
}

impl Serialize for SpeedSource {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

/// The speed a drive is identified at.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveSpeed {
    /// The speed, km/h (the recorded samples' mean).
    pub kmh: f64,
    /// Where it came from.
    pub from: SpeedFrom,
    /// Where in the record it was read, where recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub topic: Option<SpeedSource>,
    /// The recorded speed's 1st and 99th percentiles, km/h.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range_kmh: Option<[f64; 2]>,
}

impl DriveSpeed {
    /// A speed given, km/h (> 0).
    pub fn given(kmh: f64) -> Result<Self> {
        if !(kmh.is_finite() && kmh > 0.0) {
            bail!("speed_kmh: expected a speed > 0, got {kmh}");
        }
        Ok(Self {
            kmh,
            from: SpeedFrom::Given,
            topic: None,
            range_kmh: None,
        })
    }

    /// The one speed of `samples` ((stamp ns, m/s), any order) over `span` (first and last
    /// stamp of the record, ns), read from `topic`: their mean, unless they span less than
    /// [`MIN_SPEED_COVERAGE`] of it, or move more than [`MAX_SPEED_CHANGE`] about the mean.
    pub fn steady(samples: &[(u64, f64)], span: (u64, u64), topic: SpeedSource) -> Result<Self> {
        let record_s = span.1.saturating_sub(span.0) as f64 * 1e-9;
        let inside: Vec<(u64, f64)> = samples
            .iter()
            .filter(|s| s.0 >= span.0 && s.0 <= span.1)
            .copied()
            .collect();
        if inside.len() < 2 {
            bail!(
                "{topic}: {} speed samples in the record's {record_s:.1} s; give the speed \
                 (--speed-kmh)",
                inside.len()
            );
        }
        let (first, last) = inside
            .iter()
            .fold((u64::MAX, 0), |(a, b), s| (a.min(s.0), b.max(s.0)));
        let mut v: Vec<f64> = inside.iter().map(|s| s.1).collect();
        let covered_s = (last - first) as f64 * 1e-9;
        if covered_s < MIN_SPEED_COVERAGE * record_s {
            bail!(
                "{topic}: the speed covers {covered_s:.1} s of the record's {record_s:.1} s \
                 (expected at least {:.0} %); give the speed (--speed-kmh)",
                MIN_SPEED_COVERAGE * 100.0
            );
        }
        v.sort_by(f64::total_cmp);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        let (lo, hi) = (at(0.01), at(0.99));
        let kmh = |mps: f64| mps * 3.6;
        if mean.is_nan() || mean <= 0.0 {
            bail!(
                "{topic}: the car does not move forward (mean speed {:.2} km/h); the road \
                 passes need a drive",
                kmh(mean)
            );
        }
        if hi > mean * (1.0 + MAX_SPEED_CHANGE) || lo < mean * (1.0 - MAX_SPEED_CHANGE) {
            bail!(
                "{topic}: the speed changes from {:.1} to {:.1} km/h in the record (more than \
                 ±{:.0} % about its mean {:.1} km/h), and the road passes assume one speed: cut \
                 the record to a steady stretch, or give the speed to assume (--speed-kmh)",
                kmh(lo),
                kmh(hi),
                MAX_SPEED_CHANGE * 100.0,
                kmh(mean)
            );
        }
        Ok(Self {
            kmh: kmh(mean),
            from: SpeedFrom::Recorded,
            topic: Some(topic),
            range_kmh: Some([kmh(lo), kmh(hi)]),
        })
    }

    /// The speed recorded in the MCAP file at `path` under `namespace`: steady over the span of
    /// its IMU messages (the record's channels come from them); `None` where it holds none.
    pub fn recorded(path: &Path, namespace: &str) -> Result<Option<Self>> {
        let topics = Topics::new(namespace);
        let (twist, imu) = (topics.twist(), topics.imu());
        let file = path.display();
        let reader = std::fs::File::open(path).with_context(|| format!("{file}: cannot read"))?;
        let mut samples = Vec::new();
        let mut span = (u64::MAX, 0u64);
        for m in bumpstop_transport::recording::message_reader(std::io::BufReader::with_capacity(
            1 << 20,
            reader,
        )) {
            let m = m.map_err(|e| err!("{file}: not a readable MCAP file: {e}"))?;
            if m.channel.topic == twist {
                if let Some(s) = twist_speed(&m.data) {
                    samples.push(s);
                }
            } else if m.channel.topic == imu
                && let Some(t) = bumpstop_transport::messages::header_stamp(&m.data)
            {
                let t = t.nanoseconds();
                span = (span.0.min(t), span.1.max(t));
            }
        }
        if samples.is_empty() {
            return Ok(None);
        }
        if span.0 >= span.1 {
            bail!("{file}: no IMU messages on `{imu}` to take the speed over");
        }
        Self::steady(&samples, span, SpeedSource::Key(twist))
            .map(Some)
            .map_err(|e| err!("{file}: {e}"))
    }

    /// The speed in a line: its value and where it came from.
    pub fn describe(&self) -> String {
        match (&self.topic, self.range_kmh) {
            (Some(topic), Some([lo, hi])) => format!(
                "speed {:.2} km/h, recorded on {topic} ({lo:.2}–{hi:.2} km/h)",
                self.kmh
            ),
            _ => format!("speed {:.2} km/h, given", self.kmh),
        }
    }

    /// The speed in a record: an MCAP recording's `vehicle/twist` ([`Self::recorded`]), or a
    /// CSV record's [`crate::records::SPEED_COLUMN`]; `None` where it holds none.
    pub fn in_record(path: &Path, namespace: &str) -> Result<Option<Self>> {
        if crate::records::is_mcap(path) {
            return Self::recorded(path, namespace);
        }
        crate::records::csv_speeds(path)?
            .map(|(samples, span)| {
                Self::steady(&samples, span, SpeedSource::Column)
                    .map_err(|e| err!("{}: {e}", path.display()))
            })
            .transpose()
    }

    /// The speed of a record: given, else the one it holds ([`Self::in_record`]).
    pub fn of_record(path: &Path, given_kmh: Option<f64>, namespace: &str) -> Result<Self> {
        if let Some(v) = given_kmh {
            return Self::given(v);
        }
        Self::in_record(path, namespace)?.ok_or_else(|| {
            if crate::records::is_mcap(path) {
                err!(
                    "{}: no speed recorded on `{}`; give the speed (--speed-kmh)",
                    path.display(),
                    Topics::new(namespace).twist()
                )
            } else {
                err!(
                    "{}: no `{}` column (the car's speed, m/s); give the speed (--speed-kmh)",
                    path.display(),
                    crate::records::SPEED_COLUMN
                )
            }
        })
    }
}

/// A drive's speed beside the one its road-model fit's rear delay implies (wheelbase / delay).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpeedCheck {
    /// The speed the drive was identified at.
    #[serde(flatten)]
    pub speed: DriveSpeed,
    /// The speed the fitted delay implies, km/h, where the delay was fitted.
    pub fitted_kmh: Option<f64>,
    /// Its standard error, km/h.
    pub fitted_std_kmh: Option<f64>,
    /// Whether the two are more than
    /// [`bumpstop_modal::road_model::SPEED_DISAGREEMENT`] apart (or the delay ended on the
    /// edge of its range): the speed is wrong, or it changed during the record.
    pub disagrees: bool,
}

impl SpeedCheck {
    /// The check of `drive`'s speed against its road-model fit.
    pub fn of(drive: &crate::drive::Drive) -> Self {
        let delay = drive.model().and_then(|m| m.fitted_delay.as_ref());
        Self {
            speed: drive.speed.clone(),
            fitted_kmh: delay.map(|d| d.speed_mps * 3.6),
            fitted_std_kmh: delay.map(|d| d.speed_std_mps * 3.6),
            disagrees: delay.is_some_and(|d| d.speed_disagrees || d.at_limit),
        }
    }

    /// The check in a line: the speed, where it came from, and what the delay says.
    pub fn describe(&self) -> String {
        let s = &self.speed;
        let mut line = s.describe();
        if let (Some(f), Some(sd)) = (self.fitted_kmh, self.fitted_std_kmh) {
            line += &format!("; the rear delay implies {f:.2} ± {sd:.2} km/h");
            if self.disagrees {
                line += &format!(
                    " ({:+.1} %: the speed is wrong, or it changed during the record)",
                    (f / s.kmh - 1.0) * 100.0
                );
            }
        }
        line
    }
}

/// The (stamp ns, forward speed m/s) of one `vehicle/twist` message; `None` where it does not
/// decode or its speed is not finite.
pub fn twist_speed(bytes: &[u8]) -> Option<(u64, f64)> {
    let m = decode::<TwistStamped>(bytes).ok()?;
    let v = m.twist.linear.x;
    v.is_finite().then(|| (m.header.stamp.nanoseconds(), v))
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn key() -> SpeedSource {
        SpeedSource::Key("ns/vehicle/twist".into())
    }

    fn series(speed: impl Fn(f64) -> f64, seconds: u64) -> Vec<(u64, f64)> {
        (0..seconds * 10)
            .map(|k| (k * S / 10, speed(k as f64 / 10.0)))
            .collect()
    }

    #[test]
    fn a_steady_speed_is_its_mean_with_the_range_it_held() {
        let s = series(|t| 5.0 + 0.05 * (t * 3.0).sin(), 120);
        let d = DriveSpeed::steady(&s, (0, 120 * S), key()).unwrap();
        assert!((d.kmh - 18.0).abs() < 0.01, "{d:?}");
        assert_eq!(d.from, SpeedFrom::Recorded);
        let [lo, hi] = d.range_kmh.unwrap();
        assert!(lo < 18.0 && hi > 18.0 && hi - lo < 0.4, "{lo} {hi}");
    }

    #[test]
    fn a_speed_that_changes_in_the_record_is_refused_naming_its_range() {
        // 18 to 21.6 km/h over two minutes.
        let s = series(|t| 5.0 + t / 120.0, 120);
        let e = DriveSpeed::steady(&s, (0, 120 * S), key())
            .unwrap_err()
            .to_string();
        assert!(e.contains("`ns/vehicle/twist`"), "{e}");
        assert!(e.contains("changes from 18.0 to 21.6 km/h"), "{e}");
        assert!(e.contains("--speed-kmh"), "{e}");
        // The same drive's first 20 s held one speed (17.9–18.3 km/h, within 3 %).
        let d = DriveSpeed::steady(&s, (0, 20 * S), key()).unwrap();
        assert!((d.kmh - 18.3).abs() < 0.05, "{d:?}");
    }

    /// A recording of `seconds` of IMU at 100 Hz, and the car's speed at 10 Hz as `speed(t)`
    /// where `speed` is given.
    fn recording(
        name: &str,
        seconds: u64,
        speed: Option<&dyn Fn(f64) -> f64>,
    ) -> std::path::PathBuf {
        use bumpstop_transport::messages::{Header, Imu, Time, Twist, Vector3};
        let path =
            std::env::temp_dir().join(format!("bumpstop-speed-{}-{name}.mcap", std::process::id()));
        let mut rec = bumpstop_transport::recording::Recorder::create(&path).unwrap();
        for k in 0..seconds * 100 {
            let stamp = Time::from_nanoseconds(k * S / 100);
            let header = |frame: &str| Header {
                stamp,
                frame_id: frame.into(),
            };
            rec.write("ns/imu/data", stamp, &Imu::level(header("imu")))
                .unwrap();
            if let (Some(v), true) = (speed, k % 10 == 0) {
                let twist = TwistStamped {
                    header: header("base_link"),
                    twist: Twist {
                        linear: Vector3 {
                            x: v(k as f64 / 100.0),
                            y: 0.0,
                            z: 0.0,
                        },
                        angular: Vector3::default(),
                    },
                };
                rec.write("ns/vehicle/twist", stamp, &twist).unwrap();
            }
        }
        rec.finish().unwrap();
        path
    }

    #[test]
    fn a_recording_gives_its_speed_refuses_a_changing_one_and_says_when_it_has_none() {
        let steady = recording("steady", 30, Some(&|_| 20.0 / 3.6));
        let d = DriveSpeed::of_record(&steady, None, "ns").unwrap();
        assert!((d.kmh - 20.0).abs() < 1e-9, "{d:?}");
        assert_eq!(d.topic, Some(key()));
        // A speed given overrides the recording's.
        assert_eq!(
            DriveSpeed::of_record(&steady, Some(25.0), "ns")
                .unwrap()
                .kmh,
            25.0
        );
        // Braking from 20 to 15 km/h.
        let braking = recording("braking", 30, Some(&|t| (20.0 - t / 6.0) / 3.6));
        let e = DriveSpeed::of_record(&braking, None, "ns")
            .unwrap_err()
            .to_string();
        assert!(e.contains("changes from 15.1 to 19.9 km/h"), "{e}");
        assert!(e.contains(&braking.display().to_string()), "{e}");
        let none = recording("none", 5, None);
        assert_eq!(DriveSpeed::recorded(&none, "ns").unwrap(), None);
        let e = DriveSpeed::of_record(&none, None, "ns")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no speed recorded on `ns/vehicle/twist`"), "{e}");
        for p in [steady, braking, none] {
            std::fs::remove_file(p).unwrap();
        }
    }

    #[test]
    fn a_speed_over_part_of_the_record_or_standing_still_is_refused() {
        let s = series(|_| 5.0, 60);
        let e = DriveSpeed::steady(&s, (0, 120 * S), key())
            .unwrap_err()
            .to_string();
        assert!(e.contains("covers 59.9 s of the record's 120.0 s"), "{e}");
        let still = series(|_| 0.0, 120);
        let e = DriveSpeed::steady(&still, (0, 120 * S), key())
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not move forward"), "{e}");
        let e = DriveSpeed::steady(&[], (0, S), key())
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 speed samples"), "{e}");
        assert!(DriveSpeed::given(-3.0).is_err());
        assert!(DriveSpeed::given(f64::NAN).is_err());
    }
}
