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

/// One fault: `component` of `corner` at `ratio` × nominal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fault {
    /// The component that is scaled.
    pub component: Component,
    /// The corner it belongs to.
    pub corner: Corner,
    /// Factor on the nominal value, in (0, [`MAX_RATIO`]].
    pub ratio: f64,
}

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
        })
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
        Self::new(
            spec.component,
            spec.corner,
            ratio,
            origin,
            &format!("{key}.{field}"),
        )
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
}
