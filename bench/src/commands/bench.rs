//! `bumpstop bench …`: performance figures printed as ratios and numbers.

use std::io::Write;

use anyhow::Result;

use crate::cli::BenchCommand;

#[cfg(not(feature = "sim"))]
pub fn run(command: &BenchCommand, out: &mut dyn Write) -> Result<()> {
    match command {
        BenchCommand::Ssi(a) => ssi(a, out),
        BenchCommand::Modal(a) => modal(a, out),
        BenchCommand::Render(a) => render(a, out),
        BenchCommand::Bus(a) => bus(a, out),
        BenchCommand::Monitor(a) => monitor(a, out),
        BenchCommand::Projection(a) => projection(a, out),
        BenchCommand::Bumps(a) => bumps(a, out),
        BenchCommand::Faults(a) => faults(a, out),
        BenchCommand::Soak(a) => soak(a, out),
        BenchCommand::Physics(_) => anyhow::bail!(
            "bench physics: this bumpstop was built without the `sim` feature (MuJoCo)"
        ),
    }
}

/// The monitor over a seeded family of bumps, per IMU grade: median and worst error of `exact`
/// and `vision`, against the targets (ideal IMU ≤ 1 mm RMS, consumer `vision` ≤ 5 mm RMS on
/// every bump, `vision` never worse than `exact` by more than 1 mm with the ideal IMU).
#[cfg(feature = "render")]
fn bumps(args: &crate::cli::BenchBumpsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bump_family::{BumpCase, BumpRun, run_case, spread};
    if args.cases == 0 {
        anyhow::bail!("--cases: expected at least 1");
    }
    let camera = match args.camera {
        crate::cli::CameraArg::Rendered => "rendered",
        crate::cli::CameraArg::Projected => "projected",
    };
    if !(args.camera_tilt_deg.is_finite() && (0.0..=10.0).contains(&args.camera_tilt_deg)) {
        anyhow::bail!(
            "--camera-tilt-deg: expected 0 to 10 degrees, got {}",
            args.camera_tilt_deg
        );
    }
    let seeds = args.first_seed..args.first_seed.saturating_add(args.cases);
    let cases: Vec<BumpCase> = seeds
        .clone()
        .map(|seed| BumpCase::seeded(seed).tilted(args.camera_tilt_deg))
        .collect();
    let bar = indicatif::ProgressBar::new(cases.len() as u64 * args.imu.len() as u64);
    let mut runs: Vec<BumpRun> = Vec::new();
    for imu in &args.imu {
        for c in &cases {
            runs.push(run_case(c, imu.name(), camera).map_err(|e| anyhow::anyhow!("{e}"))?);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let mut summary = Vec::new();
    for imu in &args.imu {
        let mine: Vec<BumpRun> = runs
            .iter()
            .filter(|r| r.imu == imu.name())
            .cloned()
            .collect();
        let figure =
            |name: &str, f: &dyn Fn(&BumpRun) -> Option<f64>| (name.to_string(), spread(&mine, f));
        let mut rows = vec![
            figure("exact RMS", &|r| r.exact.map(|e| e.rms_error_mm)),
            figure("exact |peak|", &|r| r.exact.map(|e| e.peak_error_mm.abs())),
            figure("vision RMS", &|r| r.vision.map(|e| e.rms_error_mm)),
            figure("vision |peak|", &|r| {
                r.vision.map(|e| e.peak_error_mm.abs())
            }),
            figure("vision − exact RMS", &|r| {
                Some(r.vision?.rms_error_mm - r.exact?.rms_error_mm)
            }),
        ];
        if args.camera_tilt_deg > 0.0 {
            let mount = |i: usize, sigmas: bool| {
                move |r: &BumpRun| {
                    r.mount_error()
                        .map(|(e, z)| if sigmas { z[i].abs() } else { e[i].abs() })
                }
            };
            rows.extend([
                (
                    "mount pitch |err| mrad".to_string(),
                    spread(&mine, mount(0, false)),
                ),
                (
                    "mount roll |err| mrad".to_string(),
                    spread(&mine, mount(1, false)),
                ),
                (
                    "mount pitch |err| σ".to_string(),
                    spread(&mine, mount(0, true)),
                ),
                (
                    "mount roll |err| σ".to_string(),
                    spread(&mine, mount(1, true)),
                ),
            ]);
        }
        summary.push((imu.name(), rows));
    }
    if args.json {
        let figures: serde_json::Map<String, serde_json::Value> = summary
            .iter()
            .map(|(imu, rows)| {
                let rows: serde_json::Map<String, serde_json::Value> = rows
                    .iter()
                    .map(|(n, s)| (n.clone(), serde_json::json!(s)))
                    .collect();
                (imu.to_string(), serde_json::Value::Object(rows))
            })
            .collect();
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "camera": camera, "cases": cases, "figures": figures, "runs": runs })
            )?
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "bumpstop bench bumps: {} bumps ({:.0}–{:.0} mm high, {:.1}–{:.1} m long, {:.0}–{:.0} km/h, \
         cone layouts and presets varied; seeds {}–{}), {camera} camera",
        cases.len(),
        bumpstop_harness::bump_family::HEIGHT_M.0 * 1e3,
        bumpstop_harness::bump_family::HEIGHT_M.1 * 1e3,
        bumpstop_harness::bump_family::LENGTH_M.0,
        bumpstop_harness::bump_family::LENGTH_M.1,
        bumpstop_harness::bump_family::SPEED_KMH.0,
        bumpstop_harness::bump_family::SPEED_KMH.1,
        seeds.start,
        seeds.end - 1
    )?;
    writeln!(
        out,
        "{:<10} {:<20} {:>10} {:>10} {:>7}",
        "IMU", "figure (mm)", "median", "worst", "(seed)"
    )?;
    for (imu, rows) in &summary {
        for (name, s) in rows {
            match s {
                Some(s) => writeln!(
                    out,
                    "{imu:<10} {name:<20} {:>10.2} {:>10.2} {:>7}",
                    s.median,
                    s.worst,
                    format!("({})", s.worst_seed)
                )?,
                None => writeln!(out, "{imu:<10} {name:<20} {:>10} {:>10}", "-", "-")?,
            }
        }
    }
    let count = |imu: &str, pass: &dyn Fn(&BumpRun) -> bool| {
        let mine: Vec<&BumpRun> = runs.iter().filter(|r| r.imu == imu).collect();
        (mine.iter().filter(|r| pass(r)).count(), mine.len())
    };
    let within = |e: Option<bumpstop_harness::truth::MethodErrors>, mm: f64| {
        e.is_some_and(|e| e.rms_error_mm <= mm)
    };
    let targets = [
        (
            "ideal",
            "exact ≤ 1 mm RMS",
            &(|r: &BumpRun| within(r.exact, 1.0)) as &dyn Fn(&BumpRun) -> bool,
        ),
        ("ideal", "vision ≤ 1 mm RMS", &|r: &BumpRun| {
            within(r.vision, 1.0)
        }),
        (
            "ideal",
            "vision − exact ≤ 1 mm RMS",
            &|r: &BumpRun| matches!((r.vision, r.exact), (Some(v), Some(e)) if v.rms_error_mm - e.rms_error_mm <= 1.0),
        ),
        ("consumer", "vision ≤ 5 mm RMS", &|r: &BumpRun| {
            within(r.vision, 5.0)
        }),
    ];
    for (imu, what, pass) in targets {
        let (n, of) = count(imu, pass);
        if of > 0 {
            writeln!(out, "target {imu} {what}: {n} of {of} bumps")?;
        }
    }
    if args.camera_tilt_deg > 0.0 {
        // The mount's interval: covering the drawn tilt (90 % interval) and none outside its
        // own 99.9 % one, per IMU grade that estimates it.
        for imu in &args.imu {
            let z: Vec<f64> = runs
                .iter()
                .filter(|r| r.imu == imu.name())
                .filter_map(|r| r.mount_error())
                .map(|(_, z)| z[0].abs().max(z[1].abs()))
                .collect();
            if z.is_empty() {
                writeln!(
                    out,
                    "mount {}: not estimated (the IMU states its tilt coarser than 1 mrad)",
                    imu.name()
                )?;
                continue;
            }
            let within = |k: f64| z.iter().filter(|z| **z <= k).count();
            writeln!(
                out,
                "mount {}: both angles inside their 90 % interval in {} of {} bumps, inside 99.9 % in {} of {}",
                imu.name(),
                within(1.645),
                z.len(),
                within(3.29),
                z.len()
            )?;
        }
    }
    Ok(())
}

#[cfg(not(feature = "render"))]
fn bumps(_: &crate::cli::BenchBumpsArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("bench bumps: this bumpstop was built without the `render` feature")
}

#[cfg(not(feature = "render"))]
fn projection(_: &crate::cli::BenchProjectionArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("bench projection: this bumpstop was built without the `render` feature")
}

#[cfg(not(feature = "render"))]
fn faults(_: &crate::cli::BenchFaultsArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("bench faults: this bumpstop was built without the `render` feature")
}

/// Faults injected on the bus into the bump drive: the bus tally's and the monitor's account of
/// each, and its RMS error against truth over the clean run's.
#[cfg(feature = "render")]
fn faults(args: &crate::cli::BenchFaultsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bus_faults::{BusFault, run, scenario};

    let runs = run(&scenario(), &BusFault::catalogue())?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&runs)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "bench faults: 70 mm bump at 10 km/h, projected camera, ideal IMU, over a Zenoh bus on loopback"
    )?;
    writeln!(
        out,
        "{:<30} {:>5} {:>7} {:>5} {:>5} {:>6} {:>6} {:>6} {:>7} {:>14} {:>14} {:>13} {:>16}",
        "fault",
        "gaps",
        "missing",
        "dup",
        "late",
        "pairs",
        "alone",
        "lost",
        "imu gap",
        "exact mm",
        "vision mm",
        "last 2 s e/v",
        "clock ms"
    )?;
    let mm = |m: &Option<bumpstop_harness::truth::MethodErrors>, r: Option<f64>| match m {
        Some(m) => format!(
            "{:.2}{}",
            m.rms_error_mm,
            r.map(|r| format!(" ({r:.1}x)")).unwrap_or_default()
        ),
        None => "-".into(),
    };
    for r in &runs {
        writeln!(
            out,
            "{:<30} {:>5} {:>7} {:>5} {:>5} {:>6} {:>6} {:>6} {:>7} {:>14} {:>14} {:>13} {:>16}",
            r.name,
            r.gaps,
            r.missing,
            r.duplicated,
            r.reordered,
            r.report.counts.pairs,
            r.report.counts.alone,
            r.report.flagged.marker_lost,
            r.report.flagged.imu_gap,
            mm(&r.report.exact, r.exact_ratio),
            mm(&r.report.vision, r.vision_ratio),
            format!(
                "{:.2}/{:.2}",
                r.exact_settled_mm.unwrap_or(f64::NAN),
                r.vision_settled_mm.unwrap_or(f64::NAN)
            ),
            r.clock_offset.map_or("-".into(), |c| format!(
                "{:+.1}±{:.1}{}",
                c.estimate_ms,
                c.sd_ms,
                if c.applied { " on" } else { "" }
            ))
        )?;
    }
    Ok(())
}

/// The soak: the real processes for an hour (by default) of realtime-paced road, and what they
/// lost, how their memory went and how long the monitor took. Fails if anything was lost.
fn soak(args: &crate::cli::BenchSoakArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::soak::{SoakSetup, run};
    let dir = args.dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("bumpstop-soak-{}", std::process::id()))
    });
    let setup = SoakSetup {
        scenario: args.scenario.clone(),
        duration_s: args.duration_s,
        dir,
        every_s: args.every_s,
    };
    let bar = indicatif::ProgressBar::new(args.duration_s.ceil() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("soak {bar:30} {pos}/{len} s {msg}")
            .expect("valid template"),
    );
    let soak = run(&setup, &mut |elapsed, rss| {
        bar.set_position(elapsed as u64);
        let mib = |r: Option<f64>| r.map_or("-".into(), |m| format!("{m:.0}"));
        bar.set_message(format!(
            "RSS MiB: sim {}, monitor {}, record {}",
            mib(rss[0]),
            mib(rss[1]),
            mib(rss[2])
        ));
    })?;
    bar.finish_and_clear();
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&soak)?)?;
    } else {
        writeln!(
            out,
            "bench soak: {} for {:.0} s, projected camera, realtime pacing ({:.0} s of wall time)",
            soak.scenario, soak.duration_s, soak.wall_s
        )?;
        writeln!(
            out,
            "published {} messages; lost: monitor {}, record {}; {}",
            soak.published,
            soak.monitor_lost,
            soak.record_lost,
            soak.pacing
                .as_deref()
                .unwrap_or("no pacing deadline missed")
        )?;
        writeln!(
            out,
            "{:<8} {:>10} {:>10} {:>10} {:>12}",
            "process", "start MiB", "end MiB", "max MiB", "MiB/h"
        )?;
        for m in &soak.memory {
            writeln!(
                out,
                "{:<8} {:>10.1} {:>10.1} {:>10.1} {:>12.2}",
                m.process, m.start_mib, m.end_mib, m.max_mib, m.growth_mib_per_h
            )?;
        }
        for name in ["delivery", "output"] {
            if let Some(l) = soak.monitor["bus"]["latency_ms"].get(name)
                && l.is_object()
            {
                writeln!(
                    out,
                    "latency {name:<9}: p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.2} ms ({} messages)",
                    l["p50"].as_f64().unwrap_or(f64::NAN),
                    l["p99"].as_f64().unwrap_or(f64::NAN),
                    l["p999"].as_f64().unwrap_or(f64::NAN),
                    l["max"].as_f64().unwrap_or(f64::NAN),
                    l["count"]
                )?;
            }
        }
        for method in ["exact", "vision"] {
            if let Some(e) = soak.monitor.get(method).filter(|e| e.is_object()) {
                writeln!(
                    out,
                    "{method:>6}: RMS error {:.2} mm against truth ({} samples)",
                    e["rms_error_mm"].as_f64().unwrap_or(f64::NAN),
                    e["samples"]
                )?;
            }
        }
        writeln!(
            out,
            "recording {}, memory samples {}",
            soak.recording.display(),
            soak.memory_csv.display()
        )?;
    }
    if soak.monitor_lost > 0 || soak.record_lost > 0 {
        anyhow::bail!(
            "soak: messages lost (monitor {}, record {})",
            soak.monitor_lost,
            soak.record_lost
        );
    }
    Ok(())
}

/// How far rendered cone tips (the detector's centroids) lie from the `projected` mode's
/// noiseless tips in the same frames: the pixel noise the projected mode adds.
#[cfg(feature = "render")]
fn projection(args: &crate::cli::BenchProjectionArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_models::Scenario;
    use bumpstop_sensors::Simulation;
    use bumpstop_sensors::projector::Projector;
    use bumpstop_sensors::render::StereoRenderer;

    use bumpstop_monitor::vision::{MarkerSettings, detect};

    if args.frames == 0 {
        anyhow::bail!("--frames: expected at least 1");
    }
    let scenario = Scenario::load(&args.scenario)?;
    let mut sim = Simulation::new(&scenario)?;
    let mut renderer = StereoRenderer::new(&sim)?;
    let mut projector = Projector::new(&sim, 1);
    let steps = (1.0 / (90.0 * scenario.sim.timestep_s)).round() as usize;
    let settings = MarkerSettings::default();
    let mut residuals: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for _ in 0..args.frames {
        let frame = renderer.render(&mut sim)?;
        let tips = projector.project(&mut sim, true)?;
        let (w, h) = (frame.width as u32, frame.height as u32);
        for (rgb, tips) in [(&frame.left, &tips[0]), (&frame.right, &tips[1])] {
            let blobs = detect(rgb, w, h, &settings)?;
            for t in tips {
                let nearest = blobs
                    .iter()
                    .map(|b| (b.u - t.u, b.v - t.v))
                    .min_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)));
                if let Some((du, dv)) = nearest.filter(|d| d.0.hypot(d.1) < 2.0) {
                    residuals[0].push(du);
                    residuals[1].push(dv);
                }
            }
        }
        for _ in 0..steps {
            sim.step(&mut Vec::new())?;
        }
    }
    let stats = |r: &[f64]| {
        let n = r.len().max(1) as f64;
        let mean = r.iter().sum::<f64>() / n;
        let sd = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        (mean, sd)
    };
    let ((mu, su), (mv, sv)) = (stats(&residuals[0]), stats(&residuals[1]));
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "tips": residuals[0].len(), "u_mean_px": mu, "u_sd_px": su, "v_mean_px": mv, "v_sd_px": sv })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "projected vs rendered cone tips, {} frames of {}: {} tips matched",
        args.frames,
        scenario.name,
        residuals[0].len()
    )?;
    writeln!(out, "  u: mean {mu:+.3} px, sd {su:.3} px")?;
    writeln!(out, "  v: mean {mv:+.3} px, sd {sv:.3} px")?;
    Ok(())
}

#[cfg(not(feature = "render"))]
fn monitor(_: &crate::cli::BenchMonitorArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("bench monitor: this bumpstop was built without the `render` feature")
}

/// Monitor benchmark: rendered bump frames (with their IMU and camera info) fed to the monitor
/// on one core, then full-frame SGBM on the same pairs.
#[cfg(feature = "render")]
fn monitor(args: &crate::cli::BenchMonitorArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::{Eye, Scenario};
    use bumpstop_transport::messages::{Image, decode};
    use bumpstop_sensors::sim_source::SimSource;
    use bumpstop_transport::topics::Topics;
    use opencv::calib3d::{StereoSGBM, StereoSGBM_MODE_SGBM};
    use opencv::core::Mat;
    use opencv::prelude::*;

    if args.pairs == 0 {
        anyhow::bail!("--pairs: expected at least 1");
    }
    opencv::core::set_num_threads(1)?;
    let mut scenario = Scenario::builtin("bump-10kmh").expect("built-in");
    // From 3 s: the car close to the bump, cones in view.
    let topics = Topics::new("bench");
    let start_s = 3.0;
    scenario.duration_s = start_s + args.pairs as f64 / 90.0;
    let mut source = SimSource::new(&scenario, topics.clone(), 90.0, true)?;
    let mut messages = Vec::new();
    let mut all = Vec::new();
    while source.next_step(&mut messages)? {
        for m in messages.drain(..) {
            if m.stamp.seconds() >= start_s - 0.5 {
                all.push(m);
            }
        }
    }
    let mut monitor = bumpstop_monitor::Monitor::new(topics.clone());
    let begin = Instant::now();
    let mut samples = 0;
    for m in &all {
        samples += monitor.feed(&m.topic, &m.bytes).len();
    }
    samples += monitor.finish().len();
    let wall = begin.elapsed().as_secs_f64();
    let pairs = monitor.counts.pairs as f64;
    // Full-frame SGBM on the same pairs (grey, 64 disparities, 5x5 blocks).
    let images: Vec<Image> = all
        .iter()
        .filter(|m| m.topic == topics.image(Eye::Left) || m.topic == topics.image(Eye::Right))
        .take(2 * args.sgbm_pairs)
        .map(|m| decode::<Image>(&m.bytes))
        .collect::<Result<_, _>>()?;
    let mut sgbm = StereoSGBM::create(
        0,
        64,
        5,
        8 * 25,
        32 * 25,
        1,
        63,
        10,
        100,
        32,
        StereoSGBM_MODE_SGBM,
    )?;
    let grey = |i: &Image| -> Result<Mat> {
        let rgb = Mat::new_rows_cols_with_data(i.height as i32, (i.width * 3) as i32, &i.data)?;
        let rgb = rgb.reshape(3, i.height as i32)?;
        let mut g = Mat::default();
        opencv::imgproc::cvt_color_def(&rgb, &mut g, opencv::imgproc::COLOR_RGB2GRAY)?;
        Ok(g)
    };
    let begin = Instant::now();
    let mut n_sgbm = 0;
    for pair in images.chunks_exact(2) {
        let (l, r) = (grey(&pair[0])?, grey(&pair[1])?);
        let mut disparity = Mat::default();
        sgbm.compute(&l, &r, &mut disparity)?;
        n_sgbm += 1;
    }
    let sgbm_ms = begin.elapsed().as_secs_f64() * 1e3 / n_sgbm.max(1) as f64;
    let pairs_per_s = pairs / wall;
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "pairs": pairs, "samples": samples, "pairs_per_s": pairs_per_s, "ms_per_pair": 1e3 / pairs_per_s, "target_pairs_per_s": 500.0, "sgbm_pairs": n_sgbm, "sgbm_ms_per_pair": (n_sgbm > 0).then_some(sgbm_ms) })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "monitor on one core, 640x480 rgb8 pairs from the 10 km/h bump (decode, cones, stereo, tracking, decoupling)"
    )?;
    writeln!(
        out,
        "  monitor:            {pairs_per_s:8.1} pairs/s ({:.2} ms a pair; target 500 /s: ratio {:.2})",
        1e3 / pairs_per_s,
        pairs_per_s / 500.0
    )?;
    if n_sgbm > 0 {
        writeln!(
            out,
            "  full-frame SGBM:    {:8.1} pairs/s ({sgbm_ms:.1} ms a pair, 64 disparities, 5x5 blocks; disparity only)",
            1e3 / sgbm_ms
        )?;
    }
    Ok(())
}

/// Bus benchmark: loss, ordering and latency of paced sensor traffic, then burst throughput.
fn bus(args: &crate::cli::BenchBusArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bus_traffic::{Traffic, measure};
    crate::commands::positive("--seconds", args.seconds)?;
    if args.width == 0 || args.height == 0 {
        anyhow::bail!(
            "--width/--height: expected a size > 0, got {}x{}",
            args.width,
            args.height
        );
    }
    let mut figures = Vec::new();
    for shared_memory in [true, false]
        .into_iter()
        .take(if args.compare_tcp { 2 } else { 1 })
    {
        figures.push(measure(Traffic {
            seconds: args.seconds,
            width: args.width,
            height: args.height,
            burst_pairs: args.burst_pairs,
            shared_memory,
        })?);
    }
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "width": args.width, "height": args.height, "figures": figures })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "bus: {} s of 90 Hz stereo {}x{} + camera info + 400 Hz IMU, real-time paced, lossless, two Zenoh sessions on loopback",
        args.seconds, args.width, args.height
    )?;
    let ms = |l: Option<bumpstop_harness::latency::LatencyMs>| {
        l.map_or("-".to_string(), |l| {
            format!("{:.2} / {:.2} ms", l.median, l.p99)
        })
    };
    for f in &figures {
        writeln!(
            out,
            "{}: published {}, received {}, lost {}, gaps {}, reordered {}; generator late > 2 ms: {} (worst {:.1} ms)",
            if f.shared_memory {
                "shared memory"
            } else {
                "TCP only"
            },
            f.published,
            f.received,
            f.lost,
            f.gaps,
            f.reordered,
            f.missed_deadlines,
            f.worst_late_ms
        )?;
        writeln!(
            out,
            "  latency median / p99: images {}, IMU {}",
            ms(f.image_latency_ms),
            ms(f.imu_latency_ms)
        )?;
        if let (Some(p), Some(mb)) = (f.burst_pairs_per_s, f.burst_mb_per_s) {
            writeln!(out, "  burst: {p:.0} stereo pairs/s ({mb:.0} MB/s)")?;
        }
    }
    Ok(())
}

#[cfg(not(feature = "render"))]
fn render(_: &crate::cli::BenchRenderArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("bench render: this bumpstop was built without the `render` feature")
}

/// Rendering benchmark: stereo pairs per second alone, and physics + rendering at the frame rate.
#[cfg(feature = "render")]
fn render(args: &crate::cli::BenchRenderArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::Scenario;
    use bumpstop_sensors::Simulation;
    use bumpstop_sensors::render::StereoRenderer;
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(gl) = args.gl {
        scenario.render.gl = gl.into();
    }
    if !(args.seconds.is_finite()
        && args.seconds > 0.0
        && args.rate_hz.is_finite()
        && args.rate_hz > 0.0)
    {
        anyhow::bail!("--seconds and --rate-hz: expected numbers > 0");
    }
    let mut sim = Simulation::new(&scenario)?;
    let mut renderer = StereoRenderer::new(&sim)?;
    // The first frames compile shaders and upload textures: not part of the rate.
    for _ in 0..5 {
        renderer.render(&mut sim)?;
    }
    let pairs = 40;
    let start = Instant::now();
    for _ in 0..pairs {
        renderer.render(&mut sim)?;
    }
    let pair_s = start.elapsed().as_secs_f64() / pairs as f64;
    drop(renderer);
    // What `bumpstop sim` does per step, short of the bus: physics, IMU, truth, frames at the
    // rate, every message encoded.
    scenario.duration_s = args.seconds;
    let mut source = bumpstop_sensors::sim_source::SimSource::new(
        &scenario,
        bumpstop_transport::topics::Topics::new("bench"),
        args.rate_hz,
        true,
    )
    .map_err(|e| anyhow::anyhow!("--rate-hz: {e}"))?;
    let mut messages = Vec::new();
    let start = Instant::now();
    while source.next_step(&mut messages)? {
        messages.clear();
    }
    let wall = start.elapsed().as_secs_f64();
    let rtf = source.time_s() / wall;
    let frames = source.frames;
    let [w, h] = scenario.camera.resolution;
    let gl = format!("{:?}", scenario.render.gl).to_lowercase();
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "gl": gl, "width": w, "height": h, "pairs_per_s": 1.0 / pair_s, "ms_per_pair": pair_s * 1e3, "frame_rate_hz": args.rate_hz, "frames": frames, "real_time_factor_with_rendering": rtf, "target_pairs_per_s": 45.0 })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "offscreen stereo rendering ({gl}), {w}x{h} per eye, scenario {}",
        scenario.name
    )?;
    writeln!(
        out,
        "  stereo pairs:                    {:8.1} /s ({:.1} ms a pair; target 45 /s: ratio {:.2})",
        1.0 / pair_s,
        pair_s * 1e3,
        1.0 / pair_s / 45.0
    )?;
    writeln!(
        out,
        "  physics + pairs at {:.0} Hz:        {:8.2} x real time ({frames} pairs in {:.2} s, messages encoded)",
        args.rate_hz, rtf, wall
    )?;
    Ok(())
}

/// Accuracy campaign: identification on the reference model's responses to seeded roads.
fn modal_fault(
    args: &crate::cli::BenchModalArgs,
    campaign: &bumpstop_harness::modal_validation::Campaign,
    fault: bumpstop_models::Fault,
    channels: &[String],
    out: &mut dyn Write,
) -> Result<()> {
    let campaign_result = bumpstop_harness::modal_validation::fault_shifts(campaign, fault)?;
    let rows = campaign_result.shifts;
    let name = args.fault.as_deref().unwrap_or_default();
    if args.json {
        let v = serde_json::json!({ "fault": name, "channels": channels, "shifts": rows, "model_failures": campaign_result.model_failures });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "fault {name}: healthy vs faulted on the same {}",
        campaign_line(args, channels)
    )?;
    writeln!(
        out,
        "{:<15} {:<13} {:>9} {:>10} {:>7} {:>11} {:>9} {:>6} {:>10} {:>10}",
        "method",
        "mode",
        "exact Hz",
        "exact Δf",
        "found",
        "mean Δf",
        "Δf sd",
        "sign",
        "exact Δζ",
        "mean Δζ"
    )?;
    for r in rows {
        let pct = |v: f64| format!("{:+.2}%", 100.0 * v);
        let (mean, sd, sign, dz) = if r.found == 0 {
            ("-".into(), "-".into(), "-".into(), "-".into())
        } else {
            (
                pct(r.mean_frequency_shift),
                format!("{:.2}%", 100.0 * r.frequency_shift_sd),
                format!("{:.2}", r.sign_agreement),
                pct(r.mean_damping_shift),
            )
        };
        writeln!(
            out,
            "{:<15} {:<13} {:>9.3} {:>10} {:>4}/{:<2} {:>11} {:>9} {:>6} {:>10} {:>10}",
            method_name(r.method),
            r.label,
            r.exact_healthy_hz,
            pct(r.exact_frequency_shift),
            r.found,
            r.seeds,
            mean,
            sd,
            sign,
            pct(r.exact_damping_shift),
            dz
        )?;
    }
    model_failures(&campaign_result.model_failures, out)
}

fn modal(args: &crate::cli::BenchModalArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_models::channels::{CAMERA_RIGID_BODY, CORNER_ACCELERATIONS};

    use crate::cli::ChannelSetArg;
    use bumpstop_harness::modal_validation::{Campaign, run};
    if !(args.duration_s.is_finite()
        && args.duration_s > 0.0
        && args.speed_kmh.is_finite()
        && args.speed_kmh > 0.0)
    {
        anyhow::bail!("--duration-s and --speed-kmh: expected numbers > 0");
    }
    if !(args.speed_error.is_finite() && args.speed_error.abs() < 0.5) {
        anyhow::bail!(
            "--speed-error: expected a fraction between -0.5 and 0.5, got {}",
            args.speed_error
        );
    }
    if args.seeds == 0 {
        anyhow::bail!("--seeds: expected at least 1");
    }
    let channels: Vec<String> = match args.channels {
        ChannelSetArg::Corners => CORNER_ACCELERATIONS.iter().map(|s| s.to_string()).collect(),
        ChannelSetArg::Camera => CAMERA_RIGID_BODY.iter().map(|s| s.to_string()).collect(),
        ChannelSetArg::CameraRates => bumpstop_models::channels::CAMERA_WITH_RATES
            .iter()
            .map(|s| s.to_string())
            .collect(),
    };
    let campaign = Campaign {
        scenario: campaign_scenario(args)?,
        seeds: args.seeds,
        first_seed: args.first_seed,
        noise_fraction: args.noise,
        channels: channels.clone(),
        fit_delay: !args.fixed_delay,
        fit_road_shape: !args.iso_road,
        z_from: args.z_from.into(),
        speed_error: args.speed_error,
        source: match args.source {
            crate::cli::SourceArg::Reference => bumpstop_harness::modal_validation::Source::Reference,
            crate::cli::SourceArg::Mujoco => bumpstop_harness::modal_validation::Source::Mujoco,
            crate::cli::SourceArg::IndependentRear => {
                bumpstop_harness::modal_validation::Source::IndependentRear
            }
            crate::cli::SourceArg::Monitor => bumpstop_harness::modal_validation::Source::Monitor,
        },
    };
    if let Some(text) = &args.fault {
        let fault = bumpstop_models::Fault::parse(text, &campaign.scenario.vehicle)?;
        return modal_fault(args, &campaign, fault, &channels, out);
    }
    let summary = run(&campaign)?;
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "channels": channels,
                "modes": summary.modes,
                "delay": summary.delay,
                "model_failures": summary.model_failures,
                "corners_at_limit": summary.corners_at_limit,
                "unconverged": summary.unconverged,
                "ratios": summary.ratios,
                "dispersions": summary.dispersions
            }))?
        )?;
        return Ok(());
    }
    let rows = summary.modes.clone();
    writeln!(
        out,
        "modal identification on {}",
        campaign_line(args, &channels)
    )?;
    writeln!(
        out,
        "{:<15} {:<13} {:>9} {:>7} {:>12} {:>9} {:>9} {:>6} {:>9} {:>12} {:>8}",
        "method",
        "mode",
        "exact Hz",
        "found",
        "mean f err",
        "f err sd",
        "max |err|",
        "(seed)",
        "coverage",
        "mean ζ err",
        "min MAC"
    )?;
    for r in rows {
        if r.found == 0 {
            writeln!(
                out,
                "{:<15} {:<13} {:>9.3} {:>4}/{:<2} {:>12} {:>9} {:>9} {:>6} {:>9.2} {:>12} {:>8}",
                method_name(r.method),
                r.label,
                r.exact_frequency_hz,
                0,
                r.seeds,
                "-",
                "-",
                "-",
                "-",
                0.0,
                "-",
                "-"
            )?;
            continue;
        }
        writeln!(
            out,
            "{:<15} {:<13} {:>9.3} {:>4}/{:<2} {:>11.2}% {:>8.2}% {:>8.2}% {:>6} {:>9.2} {:>11.1}% {:>8.3}",
            method_name(r.method),
            r.label,
            r.exact_frequency_hz,
            r.found,
            r.seeds,
            r.mean_frequency_error * 100.0,
            r.frequency_error_sd * 100.0,
            r.max_frequency_error * 100.0,
            r.worst_seed.map_or("-".into(), |s| format!("({s})")),
            r.coverage,
            r.mean_damping_error * 100.0,
            r.min_mac
        )?;
    }
    if let Some(d) = summary.delay {
        writeln!(
            out,
            "road-model rear delay (fitted in {}/{} seeds): error {:+.4} % mean, {:.4} % sd, \
             {:.4} % worst; over its standard error RMS {:.2}, coverage {:.2}; {} on the edge \
             of its range",
            d.fitted,
            args.seeds,
            d.mean_error * 100.0,
            d.error_sd * 100.0,
            d.max_error * 100.0,
            d.rms_standardised_error,
            d.coverage,
            d.at_limit
        )?;
    }
    let seeds = |list: &[u64]| {
        format!(
            "{} of {} seeds ({})",
            list.len(),
            args.seeds,
            list.iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    if !summary.corners_at_limit.is_empty() {
        writeln!(
            out,
            "road-model corner parameters on the edge of their range in {}: the model does not \
             explain those records",
            seeds(&summary.corners_at_limit)
        )?;
    }
    if !summary.unconverged.is_empty() {
        writeln!(
            out,
            "road-model fit stopped at its iteration limit before converging in {}",
            seeds(&summary.unconverged)
        )?;
    }
    for (i, r) in summary.ratios.iter().enumerate() {
        if i == 0 {
            writeln!(
                out,
                "road-model corner ratios (truth 1): {:<10} {:>9} {:>8} {:>9} {:>6} {:>9} {:>11}",
                "parameter", "mean err", "sd", "max |err|", "(seed)", "coverage", "out 99.9 %"
            )?;
        }
        writeln!(
            out,
            "{:>35} {:<10} {:>8.2}% {:>7.2}% {:>8.2}% {:>6} {:>9.2} {:>11}",
            "",
            r.name,
            r.mean_error * 100.0,
            r.error_sd * 100.0,
            r.max_error * 100.0,
            r.worst_seed.map_or("-".into(), |s| format!("({s})")),
            r.coverage,
            r.outside_999.len()
        )?;
    }
    if !summary.dispersions.is_empty() {
        let d: Vec<f64> = summary.dispersions.iter().map(|d| d.1).collect();
        let (lo, hi) = d
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
        let mut sorted = d.clone();
        sorted.sort_by(f64::total_cmp);
        writeln!(
            out,
            "road-model residual dispersion: median {:.2}, range {lo:.2}–{hi:.2}",
            sorted[sorted.len() / 2]
        )?;
    }
    let outside: Vec<String> = summary
        .modes
        .iter()
        .filter(|m| {
            m.method == bumpstop_modal::identify::Method::RoadModel && !m.outside_999.is_empty()
        })
        .map(|m| format!("{} {:?}", m.label, m.outside_999))
        .collect();
    if !outside.is_empty() {
        writeln!(
            out,
            "seeds outside their own 99.9 % interval: {}",
            outside.join("; ")
        )?;
    }
    model_failures(&summary.model_failures, out)
}

/// One line per seed whose road-model fit failed (the campaign went on without it).
fn model_failures(
    failures: &[bumpstop_harness::modal_validation::ModelFailure],
    out: &mut dyn Write,
) -> Result<()> {
    for f in failures {
        writeln!(
            out,
            "road-model fit failed on seed {} ({}): {}",
            f.seed, f.record, f.reason
        )?;
    }
    Ok(())
}

/// The SSI benchmark of the modal-identification issue: 600 s × 4 channels at 100 Hz (the
/// reference model's class-B response at 20 km/h), 40 block rows, orders 2…80, full
/// stabilisation and clustering, one core. Reports the plain pass alone and with the jackknife.
fn ssi(args: &crate::cli::BenchSsiArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::Scenario;
    use bumpstop_models::linear_run::{Noise, linear_road_record};

    use bumpstop_modal::identify::{IdentifyConfig, identify};
    use bumpstop_modal::labels::Projection;
    let s = Scenario::from_toml(
        "speed_kmh = 20.0\nduration_s = 600.0\n[road]\nclass = \"B\"\nseed = 1\n",
        "bench",
    )?;
    let full = linear_road_record(
        &s,
        100.0,
        Some(Noise {
            fraction: 0.05,
            seed: 1,
        }),
    )?;
    let record = full
        .select(&bumpstop_models::channels::CORNER_ACCELERATIONS)
        .map_err(|m| anyhow::anyhow!("missing channel {m}"))?;
    let exact = s.reference().modes();
    let projection = Projection {
        car: s.reference(),
        camera_x_m: s.camera.mount(&s.vehicle).x_m,
    };
    // Median and fastest of the repetitions: on a shared machine the slow ones are its other
    // work, not the code's.
    let timed = |run: &dyn Fn() -> Result<()>| -> Result<(f64, f64)> {
        let mut runs = Vec::new();
        for _ in 0..args.repeat.max(1) {
            let t = Instant::now();
            run()?;
            runs.push(t.elapsed().as_secs_f64());
        }
        runs.sort_by(f64::total_cmp);
        Ok((runs[runs.len() / 2], runs[0]))
    };
    let time = |jackknife_groups: usize| {
        let cfg = IdentifyConfig {
            jackknife_groups,
            ..IdentifyConfig::default()
        };
        timed(&|| {
            identify(&record, &projection, &exact, &cfg)?;
            Ok(())
        })
    };
    let (plain, fastest) = time(0)?;
    let (correlations, _) = timed(&|| {
        bumpstop_modal::identify::correlations_of(&record, &IdentifyConfig::default())?;
        Ok(())
    })?;
    let (with_jackknife, _) = time(IdentifyConfig::default().jackknife_groups)?;
    // The road-model fit on the same record (its spectra, the fit and its jackknife).
    let model_cfg = IdentifyConfig {
        road: Some(bumpstop_modal::road::RoadKinematics {
            speed_mps: s.speed_mps,
            wheelbase_m: s.vehicle.wheelbase_m,
        }),
        ..IdentifyConfig::default()
    };
    let input = bumpstop_modal::identify::correlations_of(&record, &model_cfg)?;
    let spectra = input.spectra.as_ref().expect("the road is known");
    let t = Instant::now();
    let fit = bumpstop_modal::road_model::fit(
        spectra,
        &input.roles(),
        &projection.car,
        projection.camera_x_m,
        model_cfg.road.expect("set above"),
        model_cfg.fit_options(),
    )?;
    let model_s = t.elapsed().as_secs_f64();
    // Memory: an hour (the 600 s record six times) streamed from CSV through the correlation
    // accumulation; the peak resident set grows by what one segment and the groups' sums hold.
    let dir = std::env::temp_dir().join(format!("bumpstop-bench-ssi-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let hour_csv = dir.join("hour.csv");
    let mut hour = record.clone();
    for c in &mut hour.data {
        let once = c.clone();
        (0..5).for_each(|_| c.extend_from_slice(&once));
    }
    bumpstop_diagnosis::records::write_csv(&hour_csv, &hour)?;
    drop(hour);
    let (_, growth_mb) = peak_growth_mb(|| {
        bumpstop_modal::identify::identify_correlations(
            &bumpstop_diagnosis::records::csv_correlations(&hour_csv, &[], &IdentifyConfig::default())?,
            &projection,
            &exact,
            &IdentifyConfig::default(),
        )
        .map_err(Into::into)
    })?;
    let hour_mb = (std::fs::metadata(&hour_csv)?.len() as f64) / 1e6;
    std::fs::remove_file(&hour_csv)?;
    // The same hour as an MCAP recording: the monitor's displacement and the IMU's attitude at
    // 100 Hz, streamed by `identify` from the file.
    let hour_mcap = dir.join("hour.mcap");
    let rigid = full
        .select(&bumpstop_models::channels::CAMERA_RIGID_BODY)
        .map_err(|m| anyhow::anyhow!("missing channel {m}"))?;
    // Written with the attitude only (no gyro), so read as z, pitch, roll.
    let attitude = bumpstop_models::channels::CAMERA_RIGID_BODY;
    write_rigid_body_mcap(&hour_mcap, &rigid, 6)?;
    let (_, mcap_growth_mb) = peak_growth_mb(|| {
        bumpstop_modal::identify::identify_correlations(
            &bumpstop_diagnosis::records::mcap_correlations(
                &hour_mcap,
                "bumpstop",
                bumpstop_diagnosis::records::ZSource::Exact,
                100.0,
                &attitude.map(String::from),
                &IdentifyConfig::default(),
            )?,
            &projection,
            &exact,
            &IdentifyConfig::default(),
        )
        .map_err(Into::into)
    })?;
    // Control: the same file read whole into memory first.
    let (_, in_memory_mb) = peak_growth_mb(|| {
        bumpstop_diagnosis::records::read_mcap(
            &hour_mcap,
            "bumpstop",
            bumpstop_diagnosis::records::ZSource::Exact,
            100.0,
            &attitude,
        )
    })?;
    let mcap_mb = (std::fs::metadata(&hour_mcap)?.len() as f64) / 1e6;
    std::fs::remove_dir_all(&dir)?;
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "samples": record.len(), "channels": record.names.len(), "identify_ms": plain * 1e3, "identify_fastest_ms": fastest * 1e3, "repeat": args.repeat.max(1), "correlations_ms": correlations * 1e3, "identify_with_jackknife_ms": with_jackknife * 1e3, "target_ms": 30.0, "hour_csv_mb": hour_mb, "hour_peak_rss_growth_mb": growth_mb, "hour_mcap_mb": mcap_mb, "hour_mcap_peak_rss_growth_mb": mcap_growth_mb, "hour_mcap_in_memory_growth_mb": in_memory_mb, "road_model_fit_ms": model_s * 1e3, "road_model_iterations": fit.iterations, "road_model_windows": spectra.windows })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "ACS-SSI, 600 s x 4 channels at 100 Hz, 40 block rows, orders 2..80, stabilisation + clustering, one core"
    )?;
    writeln!(
        out,
        "  identification:                 {:8.1} ms (median of {}, fastest {:.1} ms; target 30 ms: ratio {:.2})",
        plain * 1e3,
        args.repeat.max(1),
        fastest * 1e3,
        plain * 1e3 / 30.0
    )?;
    writeln!(
        out,
        "    of which the correlations:       {:8.1} ms",
        correlations * 1e3
    )?;
    writeln!(
        out,
        "  with jackknife over {} groups:  {:8.1} ms",
        IdentifyConfig::default().jackknife_groups,
        with_jackknife * 1e3
    )?;
    writeln!(
        out,
        "  road-model fit ({} Welch windows, {} iterations, jackknife over {} groups): {:8.1} ms",
        spectra.windows,
        fit.iterations,
        fit.replicates.len(),
        model_s * 1e3
    )?;
    writeln!(
        out,
        "  an hour streamed from CSV ({hour_mb:.0} MB), identified: peak resident memory grew {growth_mb:.1} MB"
    )?;
    writeln!(
        out,
        "  an hour streamed from MCAP ({mcap_mb:.0} MB, z + IMU at 100 Hz): peak resident memory grew {mcap_growth_mb:.1} MB (read whole into memory instead: {in_memory_mb:.1} MB)"
    )?;
    Ok(())
}

/// Writes `rigid` (z, pitch, roll) `repeats` times over as an MCAP recording: z as the monitor's
/// exact displacement, pitch and roll as the IMU's attitude (pitch about y, then roll about x).
fn write_rigid_body_mcap(
    path: &std::path::Path,
    rigid: &bumpstop_models::channels::ChannelRecord,
    repeats: usize,
) -> Result<()> {
    use bumpstop_transport::messages::{Header, Imu, Point, PointStamped, Quaternion, Time};
    use nalgebra::{UnitQuaternion, Vector3};
    let topics = bumpstop_transport::topics::Topics::new("bumpstop");
    let mut rec = bumpstop_transport::recording::Recorder::create(path)?;
    let n = rigid.len();
    for k in 0..n * repeats {
        let t = Time::from_nanoseconds((k as f64 * 1e9 / rigid.rate_hz).round() as u64);
        let header = |frame: &str| Header {
            stamp: t,
            frame_id: frame.into(),
        };
        let [z, pitch, roll] = [0, 1, 2].map(|c| rigid.data[c][k % n]);
        let point = PointStamped {
            header: header("camera"),
            point: Point { x: 0.0, y: 0.0, z },
        };
        rec.write(&topics.displacement("exact"), t, &point)?;
        let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
        let mut imu = Imu::level(header("imu"));
        imu.orientation = Quaternion {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        };
        rec.write(&topics.imu(), t, &imu)?;
    }
    rec.finish()?;
    Ok(())
}

/// What `f` returns and how far it raised the peak resident set above the resident set before
/// it, MB (Linux: the peak is reset to the current set first).
fn peak_growth_mb<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let before_kb = resident_kb("VmRSS");
    let value = f()?;
    Ok((value, (resident_kb("VmHWM") - before_kb).max(0.0) / 1024.0))
}

/// A field of /proc/self/status in kB (0 where it cannot be read).
fn resident_kb(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0.0)
}

#[cfg(feature = "sim")]
pub fn run(command: &BenchCommand, out: &mut dyn Write) -> Result<()> {
    use bumpstop_models::Scenario;
    use bumpstop_models::scenario::Integrator;

    use crate::cli::IntegratorArg;
    let args = match command {
        BenchCommand::Physics(a) => a,
        BenchCommand::Ssi(a) => return ssi(a, out),
        BenchCommand::Modal(a) => return modal(a, out),
        BenchCommand::Render(a) => return render(a, out),
        BenchCommand::Bus(a) => return bus(a, out),
        BenchCommand::Monitor(a) => return monitor(a, out),
        BenchCommand::Projection(a) => return projection(a, out),
        BenchCommand::Bumps(a) => return bumps(a, out),
        BenchCommand::Faults(a) => return faults(a, out),
        BenchCommand::Soak(a) => return soak(a, out),
    };
    let scenario = Scenario::load(&args.scenario)?;
    let seconds = args.seconds.unwrap_or(scenario.duration_s);
    if !(seconds.is_finite() && seconds > 0.0) {
        anyhow::bail!("--seconds: expected a duration > 0, got {seconds}");
    }
    let chosen = if args.integrators.is_empty() {
        vec![
            IntegratorArg::Rk4,
            IntegratorArg::Implicitfast,
            IntegratorArg::Euler,
        ]
    } else {
        args.integrators.clone()
    };
    let mut figures = Vec::new();
    for i in chosen {
        let integrator = match i {
            IntegratorArg::Rk4 => Integrator::Rk4,
            IntegratorArg::Implicitfast => Integrator::Implicitfast,
            IntegratorArg::Euler => Integrator::Euler,
        };
        figures.push(bumpstop_harness::physics::measure(
            &scenario, integrator, seconds,
        )?);
    }
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "scenario": scenario.name, "figures": figures })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "physics without rendering, scenario {} ({} s simulated per integrator, one core)",
        scenario.name, seconds
    )?;
    writeln!(
        out,
        "{:<13} {:>9} {:>11} {:>12} {:>16} {:>16}",
        "integrator", "dt [ms]", "us/step", "real-time x", "worst f error", "worst zeta error"
    )?;
    for f in &figures {
        writeln!(
            out,
            "{:<13} {:>9.3} {:>11.2} {:>12.1} {:>15.3}% {:>15.3}%",
            format!("{:?}", f.integrator).to_lowercase(),
            f.timestep_s * 1e3,
            f.us_per_step,
            f.real_time_factor,
            f.worst_frequency_error * 100.0,
            f.worst_damping_error * 100.0
        )?;
    }
    Ok(())
}

/// What a campaign ran on: seeds, source, length, speed, noise, channels.
/// The campaign's scenario: `--scenario`'s (its road regenerated for `--speed-kmh` ×
/// `--duration-s`), or a class-B road.
fn campaign_scenario(args: &crate::cli::BenchModalArgs) -> Result<bumpstop_models::Scenario> {
    use bumpstop_models::Scenario;
    let Some(path) = &args.scenario else {
        return Ok(Scenario::from_toml(
            &format!(
                "speed_kmh = {}\nduration_s = {}\n[road]\nclass = \"B\"\nseed = 1\n",
                args.speed_kmh, args.duration_s
            ),
            "bench modal",
        )?);
    };
    let mut s = Scenario::load(path)?;
    let Some(p) = s.road.profile.clone() else {
        anyhow::bail!(
            "{}: a campaign needs a scenario with a [road]",
            path.display()
        );
    };
    s.speed_mps = args.speed_kmh / 3.6;
    s.duration_s = args.duration_s;
    // Long enough for the run plus the cameras' look-ahead, as the scenario's own.
    s.road.profile = Some(bumpstop_models::road::RandomProfile::generate_shaped(
        p.class,
        p.spectrum,
        p.seed,
        p.start_m,
        s.speed_mps * s.duration_s + 60.0,
        p.step_m,
    ));
    Ok(s)
}

fn campaign_line(args: &crate::cli::BenchModalArgs, channels: &[String]) -> String {
    let road = match &args.scenario {
        Some(p) => format!("roads of {}", p.display()),
        None => "class-B roads".into(),
    };
    format!(
        "{} {road} (seeds {}–{}, {:?} records), {} s at {} km/h, {} % noise, channels {}{}{}",
        args.seeds,
        args.first_seed,
        args.first_seed.saturating_add(args.seeds - 1),
        args.source,
        args.duration_s,
        args.speed_kmh,
        args.noise * 100.0,
        channels.join(", "),
        if args.fixed_delay {
            ", rear delay held at wheelbase/speed"
        } else {
            ""
        },
        if args.speed_error != 0.0 {
            format!(", told the speed {:+} % off", args.speed_error * 100.0)
        } else {
            String::new()
        }
    )
}

/// A method's name as the JSON spells it (`plain`, `road-corrected`, `road-model`).
fn method_name(method: bumpstop_modal::identify::Method) -> String {
    serde_json::to_value(method)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default()
}
