//! Suspension faults (paper §3.2, §4.1): a component of one corner scaled by a ratio. Tire
//! pressure maps to tire stiffness linearly, nominal pressure ↦ 100 % (250 kPa: 200 → 80 %,
//! 150 → 60 %).

use serde::{Deserialize, Serialize};

use crate::{Corner, CornerParams, ModelError, VehicleParams};

/// Largest ratio accepted: a stiffer part than nominal is allowed (a replaced spring), up to 150 %.
pub const MAX_RATIO: f64 = 1.5;

/// The component a fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Component {
    /// The suspension spring (scales its stiffness).
    Spring,
    /// The damper (scales its damping coefficient).
    Damper,
    /// The tire (scales its vertical stiffness).
    Tire,
}

impl Component {
    /// The lower-case name used in scenarios and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Component::Spring => "spring",
            Component::Damper => "damper",
            Component::Tire => "tire",
        }
    }
}

/// One fault: `component` of `corner` at `ratio` × nominal, reached as `onset` says.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fault {
    /// The component that is scaled.
    pub component: Component,
    /// The corner it belongs to.
    pub corner: Corner,
    /// Factor on the nominal value once the fault has developed, in (0, [`MAX_RATIO`]].
    pub ratio: f64,
    /// When the fault begins and how long it takes to develop; present from the start when
    /// [`Onset::is_immediate`].
    #[serde(skip_serializing_if = "Onset::is_immediate")]
    pub onset: Onset,
}

/// A fault's course in time: the part is healthy until `start_s`, then changes linearly to the
/// fault's ratio over `ramp_s` (a step when 0). Tire pressure maps to stiffness linearly, so a
/// tire's pressure falls linearly too.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Onset {
    /// Time the part starts to change, s from the drive's start.
    pub start_s: f64,
    /// Time it takes to reach the fault's size, s.
    pub ramp_s: f64,
}

impl Onset {
    /// Present from the first instant at full size: today's faults.
    pub fn is_immediate(&self) -> bool {
        self.start_s == 0.0 && self.ramp_s == 0.0
    }

    /// How much of the fault has developed at `t_s`: 0 before the start, 1 once the ramp is
    /// over.
    pub fn developed(&self, t_s: f64) -> f64 {
        if t_s < self.start_s {
            0.0
        } else if self.ramp_s <= 0.0 {
            1.0
        } else {
            ((t_s - self.start_s) / self.ramp_s).min(1.0)
        }
    }
}

/// Parts change in steps of this length: the simulator and the reference model update a
/// developing fault's part together, at the same instants, so they stay equal at every step.
pub const PART_HOLD_S: f64 = 0.01;

/// A fault as written in a scenario: a ratio, or (for tires) a pressure in kPa.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// The component that is scaled.
    pub component: Component,
    /// The corner it belongs to.
    pub corner: Corner,
    /// Factor on the nominal value; give exactly one of this or `pressure_kpa`.
    pub ratio: Option<f64>,
    /// Tire pressure, kPa, converted to a ratio of the nominal pressure; tire faults only.
    pub pressure_kpa: Option<f64>,
    /// Time the part starts to change, s (default 0: from the start).
    #[serde(default)]
    pub start_s: f64,
    /// Time it takes to reach its size after `start_s`, s (default 0: a step).
    #[serde(default)]
    pub ramp_s: f64,
}

impl Fault {
    /// Checks a fault, `origin`/`key` name where it came from in messages.
    pub fn new(
        component: Component,
        corner: Corner,
        ratio: f64,
        origin: &str,
        key: &str,
    ) -> Result<Self, ModelError> {
        if !(ratio.is_finite() && ratio > 0.0 && ratio <= MAX_RATIO) {
            return Err(ModelError::invalid(
                origin,
                key,
                format!("expected a ratio in (0, {MAX_RATIO}], got {ratio}"),
            ));
        }
        Ok(Self {
            component,
            corner,
            ratio,
            onset: Onset::default(),
        })
    }

    /// The ratio in effect at `t_s`: 1 before the onset, then linear to [`Fault::ratio`].
    pub fn ratio_at(&self, t_s: f64) -> f64 {
        1.0 + (self.ratio - 1.0) * self.onset.developed(t_s)
    }

    /// The part as it is at `t_s`, as a fault present from the start.
    pub fn at(&self, t_s: f64) -> Self {
        Self {
            ratio: self.ratio_at(t_s),
            onset: Onset::default(),
            ..*self
        }
    }

    /// Parses the form `COMPONENT:CORNER:RATIO`, e.g. `spring:RR:0.6`, or `tire:RR:150kPa` for a
    /// tire pressure; `origin` (a flag, a file's key) names the text in messages.
    pub fn parse(text: &str, vehicle: &VehicleParams, origin: &str) -> Result<Self, ModelError> {
        let bad = |m: String| ModelError::invalid(origin, text, m);
        let parts: Vec<&str> = text.split(':').collect();
        let [component, corner, value] = parts[..] else {
            return Err(bad(
                "expected COMPONENT:CORNER:RATIO, e.g. spring:RR:0.6 or tire:RR:150kPa".into(),
            ));
        };
        let component = match component.to_ascii_lowercase().as_str() {
            "spring" => Component::Spring,
            "damper" => Component::Damper,
            "tire" | "tyre" => Component::Tire,
            other => {
                return Err(bad(format!(
                    "unknown component `{other}`, expected spring, damper or tire"
                )));
            }
        };
        let corner = Corner::parse(corner).ok_or_else(|| {
            bad(format!(
                "unknown corner `{corner}`, expected FL, FR, RL or RR"
            ))
        })?;
        let lower = value.to_ascii_lowercase();
        let ratio = if let Some(kpa) = lower.strip_suffix("kpa") {
            if component != Component::Tire {
                return Err(bad("a pressure in kPa applies to tire faults only".into()));
            }
            let kpa: f64 = kpa
                .trim()
                .parse()
                .map_err(|_| bad(format!("expected a pressure in kPa, got `{value}`")))?;
            kpa / vehicle.tire_pressure_nominal_kpa
        } else {
            value.parse().map_err(|_| {
                bad(format!(
                    "expected a ratio in (0, {MAX_RATIO}], got `{value}`"
                ))
            })?
        };
        Self::new(component, corner, ratio, origin, text)
    }

    /// Resolves a scenario entry (`key` is its path, e.g. `faults[0]`).
    pub fn from_spec(
        spec: &FaultSpec,
        vehicle: &VehicleParams,
        origin: &str,
        key: &str,
    ) -> Result<Self, ModelError> {
        let ratio = match (spec.ratio, spec.pressure_kpa) {
            (Some(r), None) => r,
            (None, Some(p)) if spec.component == Component::Tire => {
                p / vehicle.tire_pressure_nominal_kpa
            }
            (None, Some(_)) => {
                return Err(ModelError::invalid(
                    origin,
                    &format!("{key}.pressure_kpa"),
                    "expected `ratio`: pressure applies to tire faults only",
                ));
            }
            _ => {
                return Err(ModelError::invalid(
                    origin,
                    key,
                    "expected exactly one of `ratio` or `pressure_kpa`",
                ));
            }
        };
        let field = if spec.ratio.is_some() {
            "ratio"
        } else {
            "pressure_kpa"
        };
        let mut fault = Self::new(
            spec.component,
            spec.corner,
            ratio,
            origin,
            &format!("{key}.{field}"),
        )?;
        for (name, v) in [("start_s", spec.start_s), ("ramp_s", spec.ramp_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ModelError::invalid(
                    origin,
                    &format!("{key}.{name}"),
                    format!("expected seconds >= 0, got {v}"),
                ));
            }
        }
        fault.onset = Onset {
            start_s: spec.start_s,
            ramp_s: spec.ramp_s,
        };
        Ok(fault)
    }

    /// The short form accepted by [`Fault::parse`].
    pub fn label(&self) -> String {
        format!("{}:{}:{}", self.component.name(), self.corner, self.ratio)
    }

    fn apply(&self, c: &mut CornerParams) {
        match self.component {
            Component::Spring => c.spring_n_per_m *= self.ratio,
            Component::Damper => c.damper_n_s_per_m *= self.ratio,
            Component::Tire => c.tire_n_per_m *= self.ratio,
        }
    }
}

/// Each part's ratio to nominal by corner (FL, FR, RL, RR): which parts a car has.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PartRatios {
    /// Suspension springs.
    pub spring: [f64; 4],
    /// Dampers.
    pub damper: [f64; 4],
    /// Tires (stiffness; pressure in the same ratio).
    pub tire: [f64; 4],
}

impl PartRatios {
    /// The ratios of `corners` to `vehicle`'s healthy corners.
    pub fn of(vehicle: &VehicleParams, corners: &[CornerParams; 4]) -> Self {
        let healthy = vehicle.corners();
        let ratio =
            |f: fn(&CornerParams) -> f64| std::array::from_fn(|i| f(&corners[i]) / f(&healthy[i]));
        Self {
            spring: ratio(|c| c.spring_n_per_m),
            damper: ratio(|c| c.damper_n_s_per_m),
            tire: ratio(|c| c.tire_n_per_m),
        }
    }
}

/// Applies faults to the healthy corners; several faults on one part multiply.
pub fn faulted_corners(vehicle: &VehicleParams, faults: &[Fault]) -> [CornerParams; 4] {
    let mut corners = vehicle.corners();
    for f in faults {
        f.apply(&mut corners[f.corner.index()]);
    }
    corners
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v() -> VehicleParams {
        VehicleParams::preset("default").unwrap()
    }

    #[test]
    fn parses_ratio_and_pressure_forms() {
        let f = Fault::parse("spring:RR:0.6", &v(), "fault").unwrap();
        assert_eq!(
            (f.component, f.corner, f.ratio),
            (Component::Spring, Corner::RR, 0.6)
        );
        let t = Fault::parse("tire:rl:200kPa", &v(), "fault").unwrap();
        assert_eq!((t.component, t.corner), (Component::Tire, Corner::RL));
        assert!((t.ratio - 0.8).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_fault_text_with_a_reason() {
        for (text, needle) in [
            ("spring:RR:0", "(0, 1.5]"),
            ("spring:RR:1.6", "(0, 1.5]"),
            ("spring:RR:nan", "(0, 1.5]"),
            ("axle:RR:0.5", "unknown component"),
            ("spring:XX:0.5", "unknown corner"),
            ("spring:RR", "COMPONENT:CORNER:RATIO"),
            ("damper:RR:150kPa", "tire faults only"),
        ] {
            let e = Fault::parse(text, &v(), "fault").unwrap_err().to_string();
            assert!(
                e.starts_with("fault: ") && e.contains(needle),
                "{text}: {e}"
            );
        }
    }

    #[test]
    fn faults_scale_only_their_corner() {
        let faults = [
            Fault::parse("damper:FR:0.5", &v(), "fault").unwrap(),
            Fault::parse("tire:FR:0.8", &v(), "fault").unwrap(),
        ];
        let c = faulted_corners(&v(), &faults);
        let h = v().corners();
        assert_eq!(c[1].damper_n_s_per_m, h[1].damper_n_s_per_m * 0.5);
        assert_eq!(c[1].tire_n_per_m, h[1].tire_n_per_m * 0.8);
        assert_eq!(c[0], h[0]);
        assert_eq!(c[3], h[3]);
    }

    #[test]
    fn a_fault_is_healthy_before_its_start_then_ramps_linearly_to_its_size() {
        let mut f = Fault::parse("tire:RR:0.6", &v(), "fault").unwrap();
        assert_eq!(f.ratio_at(0.0), 0.6, "present from the start by default");
        f.onset = Onset {
            start_s: 60.0,
            ramp_s: 300.0,
        };
        assert_eq!(f.ratio_at(59.9), 1.0);
        assert_eq!(f.ratio_at(60.0), 1.0);
        assert!((f.ratio_at(210.0) - 0.8).abs() < 1e-12);
        assert_eq!(f.ratio_at(360.0), 0.6);
        assert_eq!(f.ratio_at(1e6), 0.6);
        assert_eq!(f.at(210.0).onset, Onset::default());
        f.onset.ramp_s = 0.0;
        assert_eq!((f.ratio_at(59.9), f.ratio_at(60.0)), (1.0, 0.6), "a step");
    }
}
