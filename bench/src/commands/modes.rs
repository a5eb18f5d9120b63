//! `bumpstop modes`: the exact modes of the reference model of a (faulted) car.

use std::io::Write;

use anyhow::Result;
use bumpstop_models::modes::shape_table;
use bumpstop_models::{Fault, FullCar, Mode, Scenario, VehicleParams};
use serde_json::{Value, json};

use crate::cli::ModesArgs;

pub fn run(args: &ModesArgs, out: &mut dyn Write) -> Result<()> {
    let (vehicle, mut faults, source) = match &args.scenario {
        Some(path) => {
            let s = Scenario::load(path)?;
            // The modes of the car as it drives off.
            let loads: Vec<String> = s
                .loads
                .iter()
                .filter(|l| l.start_s == 0.0)
                .map(|l| {
                    format!(
                        " + {:.0} kg at {:.2} m behind the front axle",
                        l.mass_kg, l.x_m
                    )
                })
                .collect();
            (
                s.vehicle,
                s.faults,
                format!("scenario {}{}", s.name, loads.concat()),
            )
        }
        None => (
            VehicleParams::preset_in(&args.preset, "--preset")?,
            Vec::new(),
            format!("preset {}", args.preset),
        ),
    };
    for text in &args.faults {
        faults.push(Fault::parse(text, &vehicle, "--fault")?);
    }
    let modes = FullCar::new(&vehicle, &faults).modes();
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&to_json(&modes))?)?;
        return Ok(());
    }
    let fault_text = if faults.is_empty() {
        "healthy".to_string()
    } else {
        faults
            .iter()
            .map(Fault::label)
            .collect::<Vec<_>>()
            .join(", ")
    };
    writeln!(
        out,
        "Exact modes of the 7-DOF reference ({source}, {fault_text})"
    )?;
    writeln!(
        out,
        "{:<14} {:>10} {:>12} {:>9}   dominant DOFs (kinetic energy share)",
        "mode", "f_n [Hz]", "f_d [Hz]", "zeta [%]"
    )?;
    for m in &modes {
        let mut shares: Vec<(usize, f64)> = m.energy_share.iter().copied().enumerate().collect();
        shares.sort_by(|a, b| b.1.total_cmp(&a.1));
        let dominant: Vec<String> = shares
            .iter()
            .take_while(|(_, s)| *s >= 0.1)
            .map(|(j, s)| {
                format!(
                    "{} {:.0}%",
                    bumpstop_models::reference::DOF_NAMES[*j],
                    s * 100.0
                )
            })
            .collect();
        writeln!(
            out,
            "{:<14} {:>10.4} {:>12.4} {:>9.2}   {}",
            m.label.name(),
            m.frequency_hz,
            m.damped_frequency_hz,
            m.damping_ratio * 100.0,
            dominant.join(", ")
        )?;
    }
    Ok(())
}

/// `{"modes":[{"label","frequency_hz","damped_frequency_hz","damping_ratio","shape":{dof:{re,im}},"energy_share":{dof:share}}]}`
pub fn to_json(modes: &[Mode]) -> Value {
    let list: Vec<Value> = modes
        .iter()
        .map(|m| {
            let shape: serde_json::Map<String, Value> = shape_table(m)
                .into_iter()
                .map(|(dof, c)| (dof.to_string(), json!({"re": c.re, "im": c.im})))
                .collect();
            let share: serde_json::Map<String, Value> = bumpstop_models::reference::DOF_NAMES
                .iter()
                .zip(m.energy_share)
                .map(|(dof, s)| (dof.to_string(), json!(s)))
                .collect();
            json!({
                "label": m.label,
                "frequency_hz": m.frequency_hz,
                "damped_frequency_hz": m.damped_frequency_hz,
                "damping_ratio": m.damping_ratio,
                "shape": shape,
                "energy_share": share,
            })
        })
        .collect();
    json!({ "modes": list })
}
