//! Fault sweeps (the paper's Figs. 14, 16 and 17): one part of one corner scaled over a range of
//! ratios, the body modes' frequency, damping ratio and shape change (1 − MAC against the healthy
//! car's) from the reference model, exactly; and the paper's qualitative findings checked
//! against those exact answers.

use bumpstop_models::{Component, Corner, Fault, FullCar, Mode, ModeLabel, VehicleParams};
use serde::Serialize;

use bumpstop_diagnosis::baseline::BODY_MODES;
use bumpstop_modal::ssi::mac;

/// One body mode at one ratio.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweptMode {
    /// The mode.
    pub label: ModeLabel,
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio, a fraction of critical.
    pub damping_ratio: f64,
    /// 1 − MAC of the shape (all seven degrees of freedom) against the healthy car's.
    pub shape_change: f64,
}

/// The body modes at one ratio.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    /// The part's scale against the healthy value (1: healthy).
    pub ratio: f64,
    /// The body modes found at this ratio.
    pub modes: Vec<SweptMode>,
}

fn body(modes: &[Mode], label: ModeLabel) -> Option<&Mode> {
    modes.iter().find(|m| m.label == label)
}

/// The reference model's body modes with `component` at `corner` scaled to each of `ratios`.
pub fn exact_sweep(
    vehicle: &VehicleParams,
    component: Component,
    corner: Corner,
    ratios: &[f64],
) -> Result<Vec<SweepPoint>, bumpstop_models::ModelError> {
    let healthy = FullCar::new(vehicle, &[]).modes();
    ratios
        .iter()
        .map(|&ratio| {
            let fault = Fault::new(component, corner, ratio, "sweep", "ratios")?;
            let modes = FullCar::new(vehicle, &[fault])
                .try_modes()
                .unwrap_or_default();
            let swept = BODY_MODES
                .iter()
                .filter_map(|&label| {
                    let (m, h) = (body(&modes, label)?, body(&healthy, label)?);
                    Some(SweptMode {
                        label,
                        frequency_hz: m.frequency_hz,
                        damping_ratio: m.damping_ratio,
                        shape_change: 1.0 - mac(&m.shape, &h.shape),
                    })
                })
                .collect();
            Ok(SweepPoint {
                ratio,
                modes: swept,
            })
        })
        .collect()
}

/// One of the paper's findings, checked on the reference model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    /// Where the paper says it.
    pub section: &'static str,
    /// The claim, in words.
    pub claim: &'static str,
    /// Whether the reference model agrees with it.
    pub agrees: bool,
    /// The figures that decide it.
    pub evidence: String,
}

/// The paper's qualitative findings (§3.2, §4.3.4) on the right-rear corner, each checked
/// between the healthy car and the part at 60 % (the paper's largest fault).
pub fn paper_findings(
    vehicle: &VehicleParams,
) -> Result<Vec<Finding>, bumpstop_models::ModelError> {
    let shifts = Shifts::on_right_rear(vehicle)?;
    let mut out = Vec::new();
    out.extend(fault_type_findings(&shifts));
    out.extend(spring_findings(&shifts));
    out.extend(damper_findings(&shifts));
    out.push(tire_finding(&shifts));
    out.push(shape_finding(&shifts));
    Ok(out)
}

/// Each part's relative shifts of the body modes (bounce, pitch, roll) between the healthy
/// car and the part at 60 % on the right-rear corner: frequency, damping ratio (both as
/// relative changes) and 1 − MAC of the shape.
struct Shifts {
    /// The parts, in the order the findings list them.
    parts: [Component; 3],
    /// Each part's shifts, mode by mode (`None` where a mode is missing).
    by_part: Vec<(Component, [Option<ModeShift>; 3])>,
}

/// One body mode's shift: relative frequency change, relative damping-ratio change, 1 − MAC.
type ModeShift = (f64, f64, f64);

impl Shifts {
    /// Sweeps spring, damper and tire at the right-rear corner from 1 to 0.6.
    fn on_right_rear(vehicle: &VehicleParams) -> Result<Self, bumpstop_models::ModelError> {
        let at = |component: Component| -> Result<(Vec<SweptMode>, Vec<SweptMode>), _> {
            let s = exact_sweep(vehicle, component, Corner::RR, &[1.0, 0.6])?;
            Ok::<_, bumpstop_models::ModelError>((s[0].modes.clone(), s[1].modes.clone()))
        };
        let find = |ms: &[SweptMode], l: ModeLabel| ms.iter().find(|m| m.label == l).copied();
        let parts = [Component::Spring, Component::Damper, Component::Tire];
        let mut by_part = Vec::new();
        for c in parts {
            let (h, f) = at(c)?;
            let d = |l: ModeLabel| -> Option<ModeShift> {
                let (a, b) = (find(&h, l)?, find(&f, l)?);
                Some((
                    b.frequency_hz / a.frequency_hz - 1.0,
                    b.damping_ratio / a.damping_ratio - 1.0,
                    b.shape_change,
                ))
            };
            by_part.push((c, BODY_MODES.map(d)));
        }
        Ok(Self { parts, by_part })
    }

    /// Part `c`'s shifts of body mode `k` (NaN where the mode is missing).
    fn get(&self, c: Component, k: usize) -> ModeShift {
        self.by_part
            .iter()
            .find(|(p, _)| *p == c)
            .and_then(|(_, s)| s[k])
            .unwrap_or((f64::NAN, f64::NAN, f64::NAN))
    }

    /// One quantity (0 frequency, 1 damping ratio) of one part's shifts, mode by mode, in words.
    fn modes3(&self, c: Component, q: usize) -> String {
        let v = |k| {
            let s = self.get(c, k);
            if q == 0 { s.0 } else { s.1 }
        };
        format!(
            "bounce {}, pitch {}, roll {}",
            pct(v(0)),
            pct(v(1)),
            pct(v(2))
        )
    }
}

/// A relative change as a signed percentage.
fn pct(v: f64) -> String {
    format!("{:+.1} %", v * 100.0)
}

/// §4.3.4: what all three fault types do to the frequencies, and which one the damping ratio
/// is most sensitive to.
fn fault_type_findings(shifts: &Shifts) -> [Finding; 2] {
    let parts = shifts.parts;
    let get = |c, k| shifts.get(c, k);
    // "Decreases in spring stiffness, damper damping and tire pressure all lead to a decrease in
    // the natural frequency of the bounce and pitch modes."
    let lowers: Vec<String> = parts
        .iter()
        .map(|&c| {
            format!(
                "{}: bounce {}, pitch {}",
                c.name(),
                pct(get(c, 0).0),
                pct(get(c, 1).0)
            )
        })
        .collect();
    let lower = Finding {
        section: "§4.3.4",
        claim: "all three fault types lower the bounce and pitch natural frequencies",
        agrees: parts
            .iter()
            .all(|&c| get(c, 0).0 < -1e-6 && get(c, 1).0 < -1e-6),
        evidence: lowers.join("; "),
    };
    // "Compared to the other two types of suspension failure, the damping ratio is more
    // sensitive to damper damping failures."
    let zeta: Vec<(Component, f64)> = parts
        .iter()
        .map(|&c| (c, (0..3).map(|k| get(c, k).1.abs()).fold(0.0, f64::max)))
        .collect();
    let damper_most = Finding {
        section: "§4.3.4",
        claim: "the damping ratio is most sensitive to damper faults",
        agrees: zeta
            .iter()
            .all(|(c, v)| *c == Component::Damper || *v < zeta[1].1),
        evidence: zeta
            .iter()
            .map(|(c, v)| format!("{}: largest |Δζ/ζ| {:.1} %", c.name(), v * 100.0))
            .collect::<Vec<_>>()
            .join("; "),
    };
    [lower, damper_most]
}

/// §3.2.1: the spring fault lowers all three frequencies, pitch the most, and raises the
/// damping ratios.
fn spring_findings(shifts: &Shifts) -> [Finding; 2] {
    let s = |k| shifts.get(Component::Spring, k);
    [
        Finding {
            section: "§3.2.1",
            claim: "a weaker spring lowers all three body frequencies, the pitch mode's the most",
            agrees: (0..3).all(|k| s(k).0 < 0.0) && s(1).0 <= s(0).0 && s(1).0 <= s(2).0,
            evidence: shifts.modes3(Component::Spring, 0),
        },
        Finding {
            section: "§3.2.1",
            claim: "a weaker spring raises the damping ratios of the three modes",
            agrees: (0..3).all(|k| s(k).1 > 0.0),
            evidence: shifts.modes3(Component::Spring, 1),
        },
    ]
}

/// §3.2.2: a weaker damper lowers the natural frequency and the damping ratio of the modes.
fn damper_findings(shifts: &Shifts) -> [Finding; 2] {
    let d = |k| shifts.get(Component::Damper, k);
    [
        Finding {
            section: "§3.2.2",
            claim: "a weaker damper lowers the three natural frequencies",
            agrees: (0..3).all(|k| d(k).0 < -1e-6),
            evidence: format!(
                "{} (a damper does not enter the undamped frequency of a single mass; here only \
                 through the modes' coupling)",
                shifts.modes3(Component::Damper, 0)
            ),
        },
        Finding {
            section: "§3.2.2",
            claim: "a weaker damper lowers the three damping ratios",
            agrees: (0..3).all(|k| d(k).1 < 0.0),
            evidence: shifts.modes3(Component::Damper, 1),
        },
    ]
}

/// §3.2.3: a softer tire lowers frequency and damping ratio of all three, pitch the most.
fn tire_finding(shifts: &Shifts) -> Finding {
    let t = |k| shifts.get(Component::Tire, k);
    Finding {
        section: "§3.2.3",
        claim: "a softer tire lowers the three frequencies and damping ratios, the pitch mode's the most",
        agrees: (0..3).all(|k| t(k).0 < 0.0 && t(k).1 < 0.0)
            && t(1).0 <= t(0).0
            && t(1).0 <= t(2).0,
        evidence: format!(
            "frequency: {}; damping ratio: {}",
            shifts.modes3(Component::Tire, 0),
            shifts.modes3(Component::Tire, 1)
        ),
    }
}

/// §3.2 summary: the mode shape changes more noticeably than frequency and damping ratio.
fn shape_finding(shifts: &Shifts) -> Finding {
    let get = |c, k| shifts.get(c, k);
    Finding {
        section: "§3.2",
        claim: "the mode shapes change more noticeably than the frequencies",
        agrees: shifts.parts.iter().all(|&c| {
            (0..3).map(|k| get(c, k).2).fold(0.0, f64::max)
                > (0..3).map(|k| get(c, k).0.abs()).fold(0.0, f64::max)
        }),
        evidence: shifts
            .parts
            .iter()
            .map(|&c| {
                format!(
                    "{}: largest 1 − MAC {:.3}, largest |Δf/f| {:.3}",
                    c.name(),
                    (0..3).map(|k| get(c, k).2).fold(0.0, f64::max),
                    (0..3).map(|k| get(c, k).0.abs()).fold(0.0, f64::max)
                )
            })
            .collect::<Vec<_>>()
            .join("; "),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_starts_at_the_healthy_car_and_a_weaker_spring_lowers_pitch() {
        let v = VehicleParams::preset("default").unwrap();
        let s = exact_sweep(&v, Component::Spring, Corner::RR, &[1.0, 0.8, 0.6]).unwrap();
        let healthy = FullCar::new(&v, &[]).modes();
        for m in &s[0].modes {
            let h = body(&healthy, m.label).unwrap();
            assert_eq!(m.frequency_hz, h.frequency_hz);
            assert!(m.shape_change.abs() < 1e-12);
        }
        let pitch = |p: &SweepPoint| {
            p.modes
                .iter()
                .find(|m| m.label == ModeLabel::Pitch)
                .unwrap()
                .frequency_hz
        };
        assert!(pitch(&s[2]) < pitch(&s[1]) && pitch(&s[1]) < pitch(&s[0]));
        assert!(s[2].modes.iter().all(|m| m.shape_change > 0.0));
    }
}
