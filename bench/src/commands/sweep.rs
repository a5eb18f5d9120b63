//! `bumpstop sweep`: one part's fault size swept — the reference model's body modes, and with
//! `--seeds` the ratio the road-model fit finds on seeded roads; `--findings` checks the paper's
//! qualitative findings on the reference model.

use std::io::Write;

use anyhow::{Context, Result, bail};
use bumpstop_models::{Component, Corner, VehicleParams};

use crate::cli::SweepArgs;
use bumpstop_harness::sweep::{exact_sweep, paper_findings};

/// `COMPONENT:CORNER`, read as a fault's first two fields.
fn part(text: &str, vehicle: &VehicleParams) -> Result<(Component, Corner)> {
    if text.split(':').count() != 2 {
        bail!("--fault: expected COMPONENT:CORNER, e.g. spring:RR, got {text}");
    }
    let f = bumpstop_models::Fault::parse(&format!("{text}:1.0"), vehicle, "--fault")?;
    Ok((f.component, f.corner))
}

pub fn run(args: &SweepArgs, out: &mut dyn Write) -> Result<()> {
    let vehicle = VehicleParams::preset_in(&args.preset, "--preset")?;
    if args.findings {
        return print_findings(out, args, &vehicle);
    }
    let (component, corner) = part(args.fault.as_deref().unwrap_or_default(), &vehicle)?;
    if args.ratios.is_empty() {
        bail!("--ratios: expected at least one ratio");
    }
    let shard = super::shard(&args.shard)?;
    if shard.is_some() && args.seeds == 0 {
        bail!("--shard: only the fitted runs (--seeds N) are split; the exact sweep is instant");
    }
    let points = exact_sweep(&vehicle, component, corner, &args.ratios)?;
    let fitted = fitted(args, component, corner, shard)?;
    let dir = args.output.clone().unwrap_or_else(|| {
        std::path::PathBuf::from(format!("sweep-{}-{}", component.name(), corner.name()))
    });
    let json = serde_json::json!({
        "format": SWEEP_FORMAT,
        "component": component,
        "corner": corner,
        "preset": args.preset,
        "ratios": args.ratios,
        "seeds": args.seeds,
        "channels": args.channels,
        "shard": shard.map(|(i, n)| format!("{i}/{n}")),
        "exact": points,
        "fitted": fitted,
    });
    let written = write_sweep(&dir, &json, &points, &fitted)?;
    let title = format!("{} {}", component.name(), corner.name());
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
        return Ok(());
    }
    write_text(out, &title, &points, &fitted, &written)
}

/// `--findings`: the paper's qualitative findings checked on the reference model.
fn print_findings(out: &mut dyn Write, args: &SweepArgs, vehicle: &VehicleParams) -> Result<()> {
    let f = paper_findings(vehicle)?;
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
    Ok(())
}

/// The sweep as text: the body modes per ratio, each fitted run, the files written.
fn write_text(
    out: &mut dyn Write,
    title: &str,
    points: &[bumpstop_harness::sweep::SweepPoint],
    fitted: &[Fitted],
    written: &[std::path::PathBuf],
) -> Result<()> {
    writeln!(
        out,
        "{title}: the reference model's body modes (1 − MAC against the healthy car)"
    )?;
    writeln!(
        out,
        "{:>6}  {:>28}  {:>28}  {:>28}",
        "ratio", "bounce f / zeta / 1-MAC", "pitch", "roll"
    )?;
    for p in points {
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
    for f in fitted {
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
    for p in written {
        writeln!(out, "wrote {}", p.display())?;
    }
    Ok(())
}

/// What a sweep.json says it is.
pub const SWEEP_FORMAT: &str = "bumpstop-sweep/1";

/// Writes a sweep's sweep.json, sweep.png and (with fitted runs) fitted.png into `dir`.
pub fn write_sweep(
    dir: &std::path::Path,
    json: &serde_json::Value,
    points: &[bumpstop_harness::sweep::SweepPoint],
    fitted: &[Fitted],
) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let title = format!(
        "{} {}",
        json["component"].as_str().unwrap_or("?"),
        json["corner"].as_str().unwrap_or("?")
    );
    let png = dir.join("sweep.png");
    bumpstop_harness::plots::sweep_plot(&png, &title, points)?;
    let mut written = vec![png];
    if !fitted.is_empty() {
        let p = dir.join("fitted.png");
        let pts: Vec<(f64, f64, [f64; 2])> = fitted
            .iter()
            .map(|f| (f.true_ratio, f.fitted_ratio, f.ratio_interval))
            .collect();
        bumpstop_harness::plots::degree_plot(&p, &pts)?;
        written.push(p);
    }
    let file = dir.join("sweep.json");
    bumpstop_diagnosis::output::write_atomically(
        &file,
        serde_json::to_string_pretty(json)?.as_bytes(),
    )?;
    written.push(file);
    Ok(written)
}

/// Joins shards' sweep.json (`(file, JSON)`) of one sweep into `dir`: the fitted runs of every
/// shard, in run order; the shards must be of the same sweep, each once, none missing.
pub fn merge_sweeps(
    shards: &[(String, serde_json::Value)],
    dir: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>> {
    let Some((first_file, first)) = shards.first() else {
        bail!("merge: expected at least one sweep.json");
    };
    let same = [
        "component",
        "corner",
        "preset",
        "ratios",
        "seeds",
        "channels",
        "exact",
    ];
    let mut seen = std::collections::BTreeSet::new();
    let mut count = None;
    let mut fitted: Vec<Fitted> = Vec::new();
    for (file, v) in shards {
        if v["format"] != SWEEP_FORMAT {
            bail!(
                "{file}: format {}, expected \"{SWEEP_FORMAT}\"",
                v["format"]
            );
        }
        for key in same {
            if v[key] != first[key] {
                bail!("{file}: {key} differs from {first_file}'s: not shards of one sweep");
            }
        }
        let Some((i, n)) = v["shard"]
            .as_str()
            .and_then(|s| s.split_once('/'))
            .and_then(|(i, n)| Some((i.parse::<usize>().ok()?, n.parse::<usize>().ok()?)))
        else {
            bail!("{file}: shard: expected \"I/N\" (a sweep run with --shard)");
        };
        if *count.get_or_insert(n) != n {
            bail!(
                "{file}: shard {i}/{n}, but {first_file} is of {} shards",
                count.unwrap_or(0)
            );
        }
        if !seen.insert(i) {
            bail!("{file}: shard {i}/{n} is given twice");
        }
        let mut f: Vec<Fitted> = serde_json::from_value(v["fitted"].clone())
            .map_err(|e| anyhow::anyhow!("{file}: fitted: {e}"))?;
        fitted.append(&mut f);
    }
    let n = count.unwrap_or(0);
    if seen.len() != n {
        let missing: Vec<String> = (0..n)
            .filter(|i| !seen.contains(i))
            .map(|i| format!("{i}/{n}"))
            .collect();
        bail!("merge: shard(s) {} missing", missing.join(", "));
    }
    // Run order: ratio as listed, then seed.
    let ratios: Vec<f64> = serde_json::from_value(first["ratios"].clone())?;
    let rank = |f: &Fitted| {
        let r = ratios
            .iter()
            .position(|&x| x == f.true_ratio)
            .unwrap_or(usize::MAX);
        (r, f.seed)
    };
    fitted.sort_by_key(rank);
    let vehicle = VehicleParams::preset(first["preset"].as_str().unwrap_or_default())?;
    let (component, corner) = part(
        &format!(
            "{}:{}",
            first["component"].as_str().unwrap_or_default(),
            first["corner"].as_str().unwrap_or_default()
        ),
        &vehicle,
    )?;
    let points = exact_sweep(&vehicle, component, corner, &ratios)?;
    let mut json = first.clone();
    json["shard"] = serde_json::Value::Null;
    json["fitted"] = serde_json::to_value(&fitted)?;
    write_sweep(dir, &json, &points, &fitted)
}

/// The fitted part's ratio on one seeded road.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Fitted {
    pub seed: u64,
    pub true_ratio: f64,
    pub fitted_ratio: f64,
    pub ratio_interval: [f64; 2],
    pub verdict: String,
}

#[cfg(not(feature = "render"))]
fn fitted(
    args: &SweepArgs,
    _: Component,
    _: Corner,
    _: Option<(usize, usize)>,
) -> Result<Vec<Fitted>> {
    if args.seeds > 0 {
        bail!("--seeds: this bumpstop was built without the `render` feature (MuJoCo)");
    }
    Ok(Vec::new())
}

/// With `--seeds`: every ratio on road seeds 1…N, identified and diagnosed against the nominal
/// car; the fitted ratio of the swept part. With a shard, only the runs k (ratio-major over
/// the seeds) with k mod N = I.
#[cfg(feature = "render")]
fn fitted(
    args: &SweepArgs,
    component: Component,
    corner: Corner,
    shard: Option<(usize, usize)>,
) -> Result<Vec<Fitted>> {
    use bumpstop_diagnosis::baseline::Baseline;
    use bumpstop_diagnosis::{DiagnosisOptions, diagnose};
    use bumpstop_harness::suite::{Case, ChannelSet, Expect};
    use bumpstop_harness::validation;
    if args.seeds == 0 {
        return Ok(Vec::new());
    }
    let channels = match args.channels {
        crate::cli::SweepChannels::Corners => ChannelSet::Corners,
        crate::cli::SweepChannels::Monitor => ChannelSet::Monitor,
    };
    let scratch = validation::scratch_dir()?;
    let baseline = Baseline::nominal(&args.preset)?;
    let mine = |k: u64| shard.is_none_or(|(i, n)| k % n as u64 == i as u64);
    let total = (0..args.ratios.len() as u64 * args.seeds)
        .filter(|&k| mine(k))
        .count() as u64;
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(total),
        indicatif::ProgressDrawTarget::stderr(),
    );
    let mut out = Vec::new();
    for (r, &ratio) in args.ratios.iter().enumerate() {
        let mut scenario = bumpstop_models::Scenario::builtin("road-b-20kmh")?;
        scenario.preset = args.preset.clone();
        scenario.vehicle = VehicleParams::preset_in(&args.preset, "--preset")?;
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
            degree_tolerance: bumpstop_harness::suite::DEFAULT_DEGREE_TOLERANCE,
            limits: None,
        };
        for seed in 1..=args.seeds {
            if !mine(r as u64 * args.seeds + seed - 1) {
                continue;
            }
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
    Ok(out)
}
