//! `bumpstop sweep`: one part's fault size swept — the reference model's body modes, and with
//! `--seeds` the ratio the road-model fit finds on seeded roads; `--findings` checks the paper's
//! qualitative findings on the reference model.

use std::io::Write;

use anyhow::{Context, Result, bail};
use bumpstop_models::{Component, Corner, VehicleParams};

use crate::cli::SweepArgs;
use crate::harness::sweep::{exact_sweep, paper_findings};

/// `COMPONENT:CORNER`, read as a fault's first two fields.
fn part(text: &str, vehicle: &VehicleParams) -> Result<(Component, Corner)> {
    if text.split(':').count() != 2 {
        bail!("--fault: expected COMPONENT:CORNER, e.g. spring:RR, got {text}");
    }
    let f = bumpstop_models::Fault::parse(&format!("{text}:1.0"), vehicle)?;
    Ok((f.component, f.corner))
}

pub fn run(args: &SweepArgs, out: &mut dyn Write) -> Result<()> {
    let vehicle = VehicleParams::preset(&args.preset)?;
    if args.findings {
        let f = paper_findings(&vehicle)?;
        if args.json {
            writeln!(
                out,
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({ "findings": f }))?
            )?;
            return Ok(());
        }
        writeln!(
            out,
            "The paper's findings on the reference model (preset {}, right rear, healthy vs 60 %):",
            args.preset
        )?;
        for x in &f {
            writeln!(
                out,
                "{:<7} {:<10} {}\n        {}",
                x.section,
                if x.agrees { "agrees" } else { "DOES NOT" },
                x.claim,
                x.evidence
            )?;
        }
        return Ok(());
    }
    let (component, corner) = part(args.fault.as_deref().unwrap_or_default(), &vehicle)?;
    if args.ratios.is_empty() {
        bail!("--ratios: expected at least one ratio");
    }
    let points = exact_sweep(&vehicle, component, corner, &args.ratios)?;
    let fitted = fitted(args, component, corner)?;
    let dir = args.output.clone().unwrap_or_else(|| {
        std::path::PathBuf::from(format!("sweep-{}-{}", component.name(), corner.name()))
    });
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let title = format!("{} {}", component.name(), corner.name());
    let png = dir.join("sweep.png");
    crate::plots::sweep_plot(&png, &title, &points)?;
    let mut written = vec![png];
    if !fitted.is_empty() {
        let p = dir.join("fitted.png");
        let pts: Vec<(f64, f64, [f64; 2])> = fitted
            .iter()
            .map(|f| (f.true_ratio, f.fitted_ratio, f.ratio_interval))
            .collect();
        crate::plots::degree_plot(&p, &pts)?;
        written.push(p);
    }
    let json = serde_json::json!({ "component": component, "corner": corner, "preset": args.preset, "exact": points, "fitted": fitted });
    let file = dir.join("sweep.json");
    crate::output::write_atomically(&file, serde_json::to_string_pretty(&json)?.as_bytes())?;
    written.push(file);
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "{title}: the reference model's body modes (1 − MAC against the healthy car)"
    )?;
    writeln!(
        out,
        "{:>6}  {:>28}  {:>28}  {:>28}",
        "ratio", "bounce f / zeta / 1-MAC", "pitch", "roll"
    )?;
    for p in &points {
        let cells: Vec<String> = p
            .modes
            .iter()
            .map(|m| {
                format!(
                    "{:.3} Hz / {:.3} / {:.4}",
                    m.frequency_hz, m.damping_ratio, m.shape_change
                )
            })
            .collect();
        writeln!(
            out,
            "{:>6.2}  {}",
            p.ratio,
            cells
                .iter()
                .map(|c| format!("{c:>28}"))
                .collect::<Vec<_>>()
                .join("  ")
        )?;
    }
    for f in &fitted {
        writeln!(
            out,
            "seed {:>3} ratio {:.2}: fitted {:.3} ({:.3}–{:.3}), verdict {}",
            f.seed,
            f.true_ratio,
            f.fitted_ratio,
            f.ratio_interval[0],
            f.ratio_interval[1],
            f.verdict
        )?;
    }
    for p in &written {
        writeln!(out, "wrote {}", p.display())?;
    }
    Ok(())
}

/// The fitted part's ratio on one seeded road.
#[derive(Debug, Clone, serde::Serialize)]
struct Fitted {
    seed: u64,
    true_ratio: f64,
    fitted_ratio: f64,
    ratio_interval: [f64; 2],
    verdict: String,
}

#[cfg(not(feature = "render"))]
fn fitted(args: &SweepArgs, _: Component, _: Corner) -> Result<Vec<Fitted>> {
    if args.seeds > 0 {
        bail!("--seeds: this bumpstop was built without the `render` feature (MuJoCo)");
    }
    Ok(Vec::new())
}

/// With `--seeds`: every ratio on road seeds 1…N, identified and diagnosed against the nominal
/// car; the fitted ratio of the swept part.
#[cfg(feature = "render")]
fn fitted(args: &SweepArgs, component: Component, corner: Corner) -> Result<Vec<Fitted>> {
    use crate::diagnosis::baseline::Baseline;
    use crate::diagnosis::{DiagnosisOptions, diagnose};
    use crate::harness::suite::{Case, ChannelSet, Expect};
    use crate::harness::validation;
    if args.seeds == 0 {
        return Ok(Vec::new());
    }
    let channels = match args.channels {
        crate::cli::SweepChannels::Corners => ChannelSet::Corners,
        crate::cli::SweepChannels::Monitor => ChannelSet::Monitor,
    };
    let scratch = validation::scratch_dir()?;
    let baseline = Baseline::nominal(&args.preset)?;
    let total = args.ratios.len() as u64 * args.seeds;
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(total),
        indicatif::ProgressDrawTarget::stderr(),
    );
    let mut out = Vec::new();
    for &ratio in &args.ratios {
        let mut scenario = bumpstop_models::Scenario::builtin("road-b-20kmh")?;
        scenario.preset = args.preset.clone();
        scenario.vehicle = VehicleParams::preset(&args.preset)?;
        if channels == ChannelSet::Monitor {
            scenario.camera.mode = bumpstop_models::rig::CameraMode::Projected;
            scenario.imu = bumpstop_models::imu::ImuNoiseSpec::from_file(
                &bumpstop_models::imu::ImuFile {
                    profile: Some(bumpstop_models::imu::ImuProfile::Consumer),
                    ..Default::default()
                },
                "sweep",
            )?;
        }
        let fault = bumpstop_models::Fault::new(component, corner, ratio, "--ratios", "ratio")?;
        scenario.faults = vec![fault];
        let case = Case {
            name: format!("{} {} {ratio}", component.name(), corner.name()),
            scenario,
            seeds: (1..=args.seeds).collect(),
            channels,
            expect: Expect::Fault,
            fault: Some(fault),
            degree_tolerance: crate::harness::suite::DEFAULT_DEGREE_TOLERANCE,
        };
        for seed in 1..=args.seeds {
            bar.set_message(format!("ratio {ratio} seed {seed}"));
            let drive = validation::drive(&case, seed, &scratch)?;
            let d = diagnose(
                &drive,
                &baseline,
                &args.preset,
                &DiagnosisOptions::default(),
            )?;
            let c = d
                .model
                .candidates
                .iter()
                .find(|c| c.component == component && c.corner == corner);
            if let Some(c) = c {
                out.push(Fitted {
                    seed,
                    true_ratio: ratio,
                    fitted_ratio: c.ratio,
                    ratio_interval: c.ratio_interval,
                    verdict: d.model.describe(),
                });
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(out)
}
