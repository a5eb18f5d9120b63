//! What a diagnosis says: the verdict's kind, the candidate parts with their statistics, the
//! load that explains a departure, the modal changes, both verdicts on one drive.

use super::*;

/// What a verdict says of the car.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VerdictKind {
    /// The car departs from the baseline by no more than chance, or a load explains it.
    Healthy,
    /// One part departs: the verdict names it and its degree.
    Fault,
    /// The record cannot tell (the verdict's `reason` says why).
    Unknown,
}

/// One single-part hypothesis as tested.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// The part tested.
    pub component: Component,
    /// Its corner.
    pub corner: Corner,
    /// The part's best ratio to the baseline's, and its 95 % interval.
    pub ratio: f64,
    /// The 95 % interval of `ratio`.
    pub ratio_interval: [f64; 2],
    /// Its likelihood-ratio statistic (χ² with one degree of freedom when nothing changed) and
    /// tail probability (not adjusted for the twelve tried).
    pub statistic: f64,
    /// The tail probability of `statistic`, not adjusted for the twelve tried.
    pub p_value: f64,
}

/// The whole departure from the baseline: d'Σ⁻¹d, χ² with `dof` degrees when nothing changed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Overall {
    /// d'Σ⁻¹d.
    pub statistic: f64,
    /// Its degrees of freedom: the rank of Σ.
    pub dof: usize,
    /// The χ² quantile at the false-alarm rate: a departure above it that no single part explains
    /// makes the verdict `unknown`.
    pub threshold: f64,
    /// The tail probability of `statistic`.
    pub p_value: f64,
}

/// A body mode against the baseline's (modal signature).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeChange {
    /// The mode's name (`bounce`, `pitch`, `roll`).
    pub label: String,
    /// The frequency ACS-SSI identifies on the drive, Hz.
    pub frequency_hz: f64,
    /// The baseline's frequency, Hz.
    pub baseline_frequency_hz: f64,
    /// The damping ratio ACS-SSI identifies on the drive.
    pub damping_ratio: f64,
    /// The baseline's damping ratio.
    pub baseline_damping_ratio: f64,
    /// MAC of the identified shape against the baseline's (the reference model's for the
    /// nominal baseline).
    pub mac: Option<f64>,
}

/// A point load on the body that explains the departure: its mass (added to the baseline's
/// car; a mass taken off is not tried — on the corner accelerations a boot load would then
/// look like a mass taken off the front), where it sits (as a scenario's `loads` say it:
/// behind the front axle; off the centreline, on either side — the model's body is left–right
/// symmetric in its mass, see [`bumpstop_models::load`]), each with its 95 % profile interval
/// over the grid tried, and its likelihood-ratio statistic (about χ² with three degrees of
/// freedom when nothing changed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadEstimate {
    /// The load's mass, kg.
    pub mass_kg: f64,
    /// Its 95 % interval, kg.
    pub mass_interval_kg: [f64; 2],
    /// Where it sits, behind the front axle, m.
    pub x_m: f64,
    /// Its 95 % interval, m.
    pub x_interval_m: [f64; 2],
    /// How far off the centreline it sits (either side), m.
    pub y_m: f64,
    /// Its 95 % interval, m.
    pub y_interval_m: [f64; 2],
    /// The likelihood-ratio statistic.
    pub statistic: f64,
    /// The tail probability of `statistic`.
    pub p_value: f64,
}

/// A verdict and what it rests on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// "model" (corner ratios) or "modal" (the paper's modal signature).
    pub method: &'static str,
    /// Healthy, fault or unknown.
    pub verdict: VerdictKind,
    /// The faulted part (faults only).
    pub component: Option<Component>,
    /// The corner, or a corner and its mirror twin ("RL/RR") where the evidence cannot tell them
    /// apart.
    pub corner: Option<String>,
    /// The faulted part's best ratio to the baseline's (faults only).
    pub ratio: Option<f64>,
    /// Its 95 % interval (faults only).
    pub ratio_interval: Option<[f64; 2]>,
    /// The largest single-part statistic, the threshold it is held to (the false-alarm rate
    /// shared over the parts tried) and its p-value (adjusted for them).
    pub statistic: Option<f64>,
    /// The threshold `statistic` is held to.
    pub threshold: Option<f64>,
    /// The p-value of `statistic`, adjusted for the parts tried.
    pub p_value: Option<f64>,
    /// Why the verdict is `unknown`, or how a load found explains the departure.
    pub reason: Option<String>,
    /// The false-alarm rate asked for ([`DiagnosisOptions::false_alarm`]).
    pub false_alarm_rate: f64,
    /// The whole departure from the baseline, where anything could be weighed.
    pub departure: Option<Overall>,
    /// Every hypothesis tested, strongest first.
    pub candidates: Vec<Candidate>,
    /// Modal signature: the body modes compared, and those left out (not found by ACS-SSI, or
    /// not in the baseline).
    pub modes: Vec<ModeChange>,
    /// The body modes left out, by name.
    pub missing_modes: Vec<String>,
    /// The load that explains the departure best, where one is significant (model-based only).
    pub load: Option<LoadEstimate>,
    /// Parts the record (or the baseline) does not determine, e.g. "tire FL": the fit held them
    /// at nominal, and they were not tested (model-based only).
    pub untested: Vec<String>,
}

impl Verdict {
    /// An `unknown` verdict of `method` for `reason`, resting on nothing tested.
    pub fn unknown(method: &'static str, options: &DiagnosisOptions, reason: String) -> Self {
        Self {
            method,
            verdict: VerdictKind::Unknown,
            component: None,
            corner: None,
            ratio: None,
            ratio_interval: None,
            statistic: None,
            threshold: None,
            p_value: None,
            reason: Some(reason),
            false_alarm_rate: options.false_alarm,
            departure: None,
            candidates: Vec::new(),
            modes: Vec::new(),
            missing_modes: Vec::new(),
            load: None,
            untested: Vec::new(),
        }
    }

    /// One line a person reads.
    pub fn describe(&self) -> String {
        let test = match (self.statistic, self.threshold, self.p_value) {
            (Some(s), Some(t), Some(p)) => {
                format!(" (statistic {s:.1}, threshold {t:.1}, p = {p:.2e})")
            }
            _ => String::new(),
        };
        match self.verdict {
            VerdictKind::Healthy => match &self.load {
                Some(l) => format!("healthy{test}, carrying {}", l.describe()),
                None => format!("healthy{test}"),
            },
            VerdictKind::Fault => format!(
                "fault: {} {} at {:.0} % of the baseline (95 % interval {:.0}–{:.0} %){test}",
                self.component.map_or("?", |c| c.name()),
                self.corner.as_deref().unwrap_or("?"),
                self.ratio.unwrap_or(f64::NAN) * 100.0,
                self.ratio_interval.map_or(f64::NAN, |i| i[0]) * 100.0,
                self.ratio_interval.map_or(f64::NAN, |i| i[1]) * 100.0,
            ),
            VerdictKind::Unknown => format!(
                "unknown: {}{test}",
                self.reason.as_deref().unwrap_or("no reason given")
            ),
        }
    }
}

impl LoadEstimate {
    /// "a load of about 80 kg (95 % interval 62–98 kg) 1.2 m behind the front axle (1.0–1.4 m),
    /// 0.4 m off the centreline (0.0–0.8 m)".
    pub fn describe(&self) -> String {
        format!(
            "a load of about {:.0} kg (95 % interval {:.0}–{:.0} kg) {:.1} m behind the front \
             axle ({:.1}–{:.1} m), {:.1} m off the centreline ({:.1}–{:.1} m)",
            self.mass_kg,
            self.mass_interval_kg[0],
            self.mass_interval_kg[1],
            self.x_m,
            self.x_interval_m[0],
            self.x_interval_m[1],
            self.y_m,
            self.y_interval_m[0],
            self.y_interval_m[1],
        )
    }
}

/// Both verdicts on one drive.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The record diagnosed.
    pub input: String,
    /// The baseline's source: `nominal` or `learnt`.
    pub baseline: String,
    /// The model-based verdict.
    pub model: Verdict,
    /// The modal-signature verdict.
    pub modal: Verdict,
    /// The drive's speed and what its fitted rear delay says of it; `None` where no window
    /// was identified.
    pub speed: Option<crate::speed::SpeedCheck>,
}

impl Diagnosis {
    /// The JSON form: the model-based verdict's fields at the top, the modal signature beside it.
    pub fn to_json(&self) -> serde_json::Value {
        let mut top = serde_json::to_value(&self.model).expect("a verdict serialises");
        if let Some(map) = top.as_object_mut() {
            map.insert("input".into(), self.input.clone().into());
            map.insert("baseline".into(), self.baseline.clone().into());
            map.insert(
                "modal_signature".into(),
                serde_json::to_value(&self.modal).expect("a verdict serialises"),
            );
            map.insert(
                "speed".into(),
                serde_json::to_value(&self.speed).expect("a speed serialises"),
            );
        }
        top
    }
}
