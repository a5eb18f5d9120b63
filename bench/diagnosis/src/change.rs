//! The change detector behind the running verdict's alarm: a one-sided CUSUM per part over the
//! windows' standardised departures, so evidence accumulates across windows instead of each
//! window being judged alone. It watches losses: springs break, dampers lose oil, tires lose
//! pressure.
//!
//! Each window's verdict tests each part (spring, damper, tire at each corner) against the
//! baseline: a ratio, its interval and a χ² statistic with one degree of freedom. Its signed
//! square root `z = sign(ln ratio)·√χ²` is N(0, 1) for a part that has not changed. For each
//! part, `S ← max(0, S + w·(−z − k))` gathers its loss; the first sum over `h` raises the
//! alarm, naming that part. A part reading above its baseline is no alarm: on a healthy car the
//! fit reads a damper several percent high for minutes on some stretches of road.
//!
//! The sums move only on windows the single-part model fits: the car healthy, or one part
//! changed. A window whose departure a load on the body explains (a passenger got in), or that
//! neither one part nor a load explains (the verdict `unknown`: several parts changed), leaves
//! them as they are — a passenger getting in reads as several parts softening at once.
//!
//! Windows overlap (a `window_s` window every `every_s`), so neighbouring `z` share data; each
//! is weighed by `w = every_s / window_s`, which makes a window's worth of updates count as one
//! independent observation. The design figures are then those of a CUSUM over independent
//! windows (Siegmund's approximation of the average run length). The healthy-driving campaign
//! (`bumpstop detection`) measures how far real windows depart from those assumptions.

use serde::Serialize;

use crate::online::{Published, Windowing};

/// The reference value `k`: half the shift, in standard deviations of one window, that the
/// detector is tuned to find fastest. The smallest loss it must find, a tire 10 % soft, is
/// about 4 standard deviations of a 60 s window; a `k` that high also keeps the fit's small
/// biases on some roads (up to about 1.4 standard deviations for one part over a whole healthy
/// drive) from adding up to an alarm.
pub const REFERENCE_SIGMA: f64 = 1.5;

/// The design false-alarm rate: false alarms per hour of healthy driving.
pub const FALSE_ALARMS_PER_HOUR: f64 = 0.1;

/// Parts watched: three components at four corners, each for a loss.
const SUMS: f64 = 12.0;

/// A detector's constants and what they promise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Design {
    /// Reference value `k`, standard deviations of one window.
    pub reference_sigma: f64,
    /// Threshold `h` on each sum.
    pub threshold: f64,
    /// Length of the windows the verdicts rest on, s.
    pub window_s: f64,
    /// Design false alarms per hour of healthy driving (all parts together).
    pub false_alarms_per_hour: f64,
}

impl Design {
    /// The threshold that gives `per_hour` false alarms per hour over windows of `window_s`.
    pub fn for_false_alarms(per_hour: f64, window_s: f64) -> Self {
        let k = REFERENCE_SIGMA;
        // Windows per hour × sums / ARL₀ = per_hour; ARL₀ grows with h, so bisect.
        let wanted = SUMS * 3600.0 / window_s / per_hour;
        let (mut lo, mut hi) = (0.0_f64, 100.0_f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if run_length_windows(k, mid, 0.0) < wanted {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Self {
            reference_sigma: k,
            threshold: hi,
            window_s,
            false_alarms_per_hour: per_hour,
        }
    }

    /// The expected time from a change to the alarm, s, for a change of `shift_sigma` standard
    /// deviations of one window (once the windows hold only the changed car).
    pub fn expected_delay_s(&self, shift_sigma: f64) -> f64 {
        run_length_windows(self.reference_sigma, self.threshold, shift_sigma.abs()) * self.window_s
    }
}

/// Siegmund's approximation of a one-sided CUSUM's average run length, in independent windows,
/// for N(μ, 1) observations, reference `k` and threshold `h`.
fn run_length_windows(k: f64, h: f64, mu: f64) -> f64 {
    let b = h + 1.166;
    let d = mu - k;
    if d.abs() < 1e-9 {
        return b * b;
    }
    ((-2.0 * d * b).exp() + 2.0 * d * b - 1.0) / (2.0 * d * d)
}

/// The alarm: the first part whose sum crossed the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Alarm {
    /// Sensor time from the drive's start to the end of the window that raised it, s.
    pub time_s: f64,
    /// The part's component (`spring`, `damper`, `tire`).
    pub component: String,
    /// Its corner (`FL`, `FR`, `RL`, `RR`).
    pub corner: String,
    /// Its ratio to the baseline in that window, and the ratio's 95 % interval.
    pub ratio: f64,
    /// The 95 % interval of `ratio`.
    pub ratio_interval: [f64; 2],
    /// The sum that crossed.
    pub statistic: f64,
    /// `loss`: the ratio below the baseline's.
    pub direction: String,
}

/// One part's test in one window, as the detector reads it from the verdict's candidates.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct PartTest {
    /// `spring`, `damper` or `tire`.
    pub component: String,
    /// `FL`, `FR`, `RL` or `RR`.
    pub corner: String,
    /// The part's ratio to the baseline in the window.
    pub ratio: f64,
    /// Its 95 % interval.
    pub ratio_interval: [f64; 2],
    /// Its χ² statistic (one degree of freedom) against the baseline.
    pub statistic: f64,
}

/// A window's tests of every part: what the detector takes from one verdict.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct WindowTests {
    /// The window's start and end, s of sensor time.
    pub start_s: f64,
    /// The window's end, s of sensor time.
    pub end_s: f64,
    /// The parts tested.
    pub parts: Vec<PartTest>,
    /// Whether a load on the body explains the window's departure (the verdict's `load`): then
    /// the window is no evidence against any part.
    #[serde(default)]
    pub load: bool,
    /// Whether neither one part nor a load explains it (the verdict `unknown`: several parts
    /// changed, or a record the model does not fit): then it is no evidence for one part
    /// either.
    #[serde(default)]
    pub unexplained: bool,
}

impl WindowTests {
    /// The tests of a running verdict's JSON; `None` for one that tested nothing (while the
    /// window fills, or refused).
    pub fn of(verdict: &serde_json::Value) -> Option<Self> {
        let window = &verdict["window"];
        let (Some(end_s), Some(candidates)) =
            (window["end_s"].as_f64(), verdict["candidates"].as_array())
        else {
            return None;
        };
        let parts = candidates
            .iter()
            .filter_map(|c| {
                let interval = &c["ratio_interval"];
                Some(PartTest {
                    component: c["component"].as_str()?.to_string(),
                    corner: c["corner"].as_str()?.to_string(),
                    ratio: c["ratio"].as_f64()?,
                    ratio_interval: [
                        interval[0].as_f64().unwrap_or(f64::NAN),
                        interval[1].as_f64().unwrap_or(f64::NAN),
                    ],
                    statistic: c["statistic"].as_f64()?,
                })
            })
            .collect::<Vec<_>>();
        if parts.is_empty() {
            return None;
        }
        Some(Self {
            start_s: window["start_s"].as_f64().unwrap_or(end_s),
            end_s,
            parts,
            load: verdict["load"].is_object(),
            unexplained: verdict["verdict"] == "unknown",
        })
    }
}

/// The detector as verdicts come.
#[derive(Debug, Clone)]
pub struct ChangeDetector {
    design: Design,
    weight: f64,
    /// Per part (component, corner): its loss sum.
    sums: Vec<((String, String), f64)>,
    start_s: Option<f64>,
    alarm: Option<Alarm>,
}

impl ChangeDetector {
    /// A detector with `design`, for verdicts every `every_s`.
    pub fn new(design: Design, every_s: f64) -> Self {
        Self {
            design,
            weight: (every_s / design.window_s).min(1.0),
            sums: Vec::new(),
            start_s: None,
            alarm: None,
        }
    }

    /// The detector for the running verdict's windowing, at the design false-alarm rate
    /// [`FALSE_ALARMS_PER_HOUR`].
    pub fn for_windowing(windowing: &Windowing) -> Self {
        Self::new(
            Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, windowing.window_s),
            windowing.every_s,
        )
    }

    /// `verdict` pushed through the detector, with the alarm so far (`null` before the first)
    /// under `"alarm"` in its JSON: what goes out on the bus.
    pub fn mark(&mut self, verdict: Published) -> Published {
        let Ok(mut json) = serde_json::from_str::<serde_json::Value>(&verdict.json) else {
            return verdict;
        };
        self.push(&json);
        if let Some(map) = json.as_object_mut() {
            map.insert(
                "alarm".into(),
                serde_json::to_value(self.first_alarm()).unwrap_or_default(),
            );
        }
        Published {
            json: json.to_string(),
            ..verdict
        }
    }

    /// One running verdict (its JSON, as published). Verdicts without tested parts (while the
    /// window fills, or refused) leave the sums as they are. Returns the alarm when this
    /// verdict raised it.
    pub fn push(&mut self, verdict: &serde_json::Value) -> Option<&Alarm> {
        if let Some(start) = verdict["window"]["start_s"].as_f64() {
            self.start_s = Some(self.start_s.map_or(start, |s: f64| s.min(start)));
        }
        let tests = WindowTests::of(verdict)?;
        self.push_tests(&tests)
    }

    /// One window's tests ([`WindowTests`]), as [`Self::push`] takes them from a verdict; a
    /// window a load explains, or that neither one part nor a load explains, leaves the sums as
    /// they are.
    pub fn push_tests(&mut self, tests: &WindowTests) -> Option<&Alarm> {
        self.start_s = Some(self.start_s.map_or(tests.start_s, |s| s.min(tests.start_s)));
        if tests.load || tests.unexplained {
            return None;
        }
        let (k, w, h) = (
            self.design.reference_sigma,
            self.weight,
            self.design.threshold,
        );
        let mut crossed: Option<(f64, &PartTest)> = None;
        for c in &tests.parts {
            if !(c.ratio > 0.0 && c.statistic.is_finite()) {
                continue;
            }
            let z = c.ratio.ln().signum() * c.statistic.max(0.0).sqrt();
            let key = (c.component.clone(), c.corner.clone());
            let i = match self.sums.iter().position(|(p, _)| *p == key) {
                Some(i) => i,
                None => {
                    self.sums.push((key, 0.0));
                    self.sums.len() - 1
                }
            };
            let s = &mut self.sums[i].1;
            *s = (*s + w * (-z - k)).max(0.0);
            if *s > h && crossed.is_none_or(|(best, _)| *s > best) {
                crossed = Some((*s, c));
            }
        }
        if self.alarm.is_some() {
            return None;
        }
        let (statistic, c) = crossed?;
        self.alarm = Some(Alarm {
            time_s: tests.end_s - self.start_s.unwrap_or(0.0),
            component: c.component.clone(),
            corner: c.corner.clone(),
            ratio: c.ratio,
            ratio_interval: c.ratio_interval,
            statistic,
            direction: "loss".into(),
        });
        self.alarm.as_ref()
    }

    /// The largest sum over the parts now, and its part: how near the detector is to an alarm.
    pub fn largest(&self) -> Option<(f64, &(String, String))> {
        self.sums
            .iter()
            .map(|(part, s)| (*s, part))
            .max_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// The first alarm raised, if any.
    pub fn first_alarm(&self) -> Option<&Alarm> {
        self.alarm.as_ref()
    }

    /// The detector's constants.
    pub fn design(&self) -> &Design {
        &self.design
    }
}

#[cfg(test)]
mod tests;
