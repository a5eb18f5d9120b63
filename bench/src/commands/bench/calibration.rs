//! `bench calibration`: `calibrate`'s fit on seeded stereo sets made through known lenses
//! (`calibration_views`), against the truth they were made with.

use bumpstop_harness::calibration::{
    self, CameraModel, CornerWindow, Corners, LensModel,
    corners::{Detector, find_each},
};
use bumpstop_harness::calibration_views::{CalibrationSet, LensFamily, SetSpec, make};

use super::*;

/// The lens model each family is fitted with: plumb-bob with k3, the rational model, the
/// fisheye.
fn model_for(family: LensFamily) -> LensModel {
    let (camera, k) = match family {
        LensFamily::Wide => (CameraModel::Pinhole, 3),
        LensFamily::Rational => (CameraModel::Pinhole, 6),
        LensFamily::Fisheye => (CameraModel::Fisheye, 4),
    };
    LensModel::new(camera, k, false).expect("a valid model")
}

/// One set's fit against its truth.
struct Fitted {
    /// fx's error per eye, %.
    fx_pct: [f64; 2],
    /// The baseline's error, %.
    baseline_pct: f64,
    /// The principal point's error per eye, px (the larger of cx's and cy's).
    principal_px: [f64; 2],
    rms_px: f64,
    used: usize,
    /// Views rejected that were whole and in step; whether the unsynchronised one was.
    good_rejected: usize,
    unsynchronised_rejected: bool,
    coverage_enough: bool,
}

/// A set's views with the board found in both eyes, and what each was made as.
struct Found {
    views: Vec<(Corners, Corners)>,
    kinds: Vec<&'static str>,
}

/// The set's views through `detector`, refined in `window`.
fn found(set: &CalibrationSet, detector: Detector, window: CornerWindow) -> Result<Found> {
    let board = &set.spec.board;
    let mut found = Found {
        views: Vec::new(),
        kinds: Vec::new(),
    };
    for v in &set.views {
        let Some(mut left) = find_each(&v.images[0], board, detector, &[window])? else {
            continue;
        };
        let Some(mut right) = find_each(&v.images[1], board, detector, &[window])? else {
            continue;
        };
        found.views.push((left.remove(0), right.remove(0)));
        found.kinds.push(v.kind);
    }
    Ok(found)
}

/// `calibrate`'s fit of the views found (dropping those that disagree where `reject`), against
/// the set's truth.
fn fit(set: &CalibrationSet, found: &Found, lens: LensModel, reject: bool) -> Result<Fitted> {
    let (views, kinds) = (&found.views, &found.kinds);
    let board = &set.spec.board;
    let f =
        calibration::calibrate_views(views, board, set.rig.width, set.rig.height, lens, reject)?;
    let truth = &set.rig.eyes;
    let rejected = |kind: &str| {
        f.views
            .iter()
            .zip(kinds)
            .filter(|(e, k)| !e.used && **k == kind)
            .count()
    };
    Ok(Fitted {
        fx_pct: [0, 1].map(|e| (f.intrinsics[e][0] / truth[e].fx - 1.0) * 100.0),
        baseline_pct: (f.baseline_m / set.rig.baseline_m() - 1.0) * 100.0,
        principal_px: [0, 1].map(|e| {
            (f.intrinsics[e][2] - truth[e].cx)
                .abs()
                .max((f.intrinsics[e][3] - truth[e].cy).abs())
        }),
        rms_px: f.rms_px,
        used: f.pairs,
        good_rejected: rejected("whole") + rejected("partial"),
        unsynchronised_rejected: rejected("unsynchronised") > 0
            || !kinds.contains(&"unsynchronised"),
        coverage_enough: f.coverage.enough(),
    })
}

/// Each family × seed made, found, fitted and compared; with `--before`, the classic detector
/// and the fixed 11-px window `calibrate` used before, beside it.
pub(super) fn run(args: &crate::cli::BenchCalibrationArgs, out: &mut dyn Write) -> Result<()> {
    if args.seeds == 0 {
        anyhow::bail!("--seeds 0: nothing would run; give at least 1");
    }
    let mut families = Vec::new();
    for lens in &args.lens {
        let family = lens.family();
        let model = model_for(family);
        let mut rows = Vec::new();
        for seed in args.first_seed..args.first_seed + args.seeds {
            let set = make(&SetSpec::new(family, seed));
            let now = fit(
                &set,
                &found(&set, Detector::Sector, CornerWindow::FromSpacing)?,
                model,
                true,
            )?;
            let before = if args.before {
                let old = found(&set, Detector::Classic, CornerWindow::Fixed(11))?;
                Some(fit(&set, &old, model, false)?)
            } else {
                None
            };
            rows.push(serde_json::json!({
                "seed": seed,
                "fx_error_pct": now.fx_pct,
                "baseline_error_pct": now.baseline_pct,
                "principal_point_error_px": now.principal_px,
                "reprojection_rms_px": now.rms_px,
                "views_used": now.used,
                "good_views_rejected": now.good_rejected,
                "unsynchronised_rejected": now.unsynchronised_rejected,
                "coverage_enough": now.coverage_enough,
                "within_target": now.fx_pct.iter().all(|e| e.abs() <= 0.1) && now.baseline_pct.abs() <= 0.2,
                "before": before.as_ref().map(|b| serde_json::json!({
                    "fx_error_pct": b.fx_pct,
                    "baseline_error_pct": b.baseline_pct,
                    "views_used": b.used,
                })),
            }));
            if !args.json {
                writeln!(
                    out,
                    "{:<9} seed {seed:>3}: fx {:+.3} / {:+.3} %, baseline {:+.3} %, principal point {:.2} / {:.2} px, {:.3} px RMS, {} views, rejected {} good{}{}{}",
                    family.name(),
                    now.fx_pct[0],
                    now.fx_pct[1],
                    now.baseline_pct,
                    now.principal_px[0],
                    now.principal_px[1],
                    now.rms_px,
                    now.used,
                    now.good_rejected,
                    if now.unsynchronised_rejected {
                        ""
                    } else {
                        ", kept the unsynchronised pair"
                    },
                    if now.coverage_enough {
                        ""
                    } else {
                        ", coverage short"
                    },
                    before.as_ref().map_or(String::new(), |b| format!(
                        "; before: fx {:+.3} / {:+.3} %, baseline {:+.3} %, {} views",
                        b.fx_pct[0], b.fx_pct[1], b.baseline_pct, b.used
                    )),
                )?;
            }
        }
        // Every value under `key` over the sets (both eyes where it holds one per eye).
        let column = |key: &str, fixed: bool| -> Vec<f64> {
            rows.iter()
                .flat_map(|r| {
                    let v = if fixed { &r["before"][key] } else { &r[key] };
                    match v.as_array() {
                        Some(a) => a.iter().filter_map(|x| x.as_f64()).collect(),
                        None => v.as_f64().into_iter().collect::<Vec<_>>(),
                    }
                })
                .collect()
        };
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let worst = |v: &[f64]| v.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
        let count = |key: &str| {
            rows.iter()
                .filter(|r| r[key].as_bool() == Some(true))
                .count()
        };
        let (fx, base) = (
            column("fx_error_pct", false),
            column("baseline_error_pct", false),
        );
        let (fx11, base11) = (
            column("fx_error_pct", true),
            column("baseline_error_pct", true),
        );
        families.push(serde_json::json!({
            "lens": family.name(),
            "distortion_model": model.distortion_model(),
            "k_coefficients": model.k_coefficients,
            "seeds": [args.first_seed, args.first_seed + args.seeds - 1],
            "fx_error_pct_mean": mean(&fx),
            "fx_error_pct_worst": worst(&fx),
            "baseline_error_pct_mean": mean(&base),
            "baseline_error_pct_worst": worst(&base),
            "within_target": count("within_target"),
            "unsynchronised_rejected": count("unsynchronised_rejected"),
            "good_views_rejected": rows.iter().map(|r| r["good_views_rejected"].as_u64().unwrap_or(0)).sum::<u64>(),
            "coverage_enough": count("coverage_enough"),
            "before": args.before.then(|| serde_json::json!({
                "fx_error_pct_mean": mean(&fx11),
                "fx_error_pct_worst": worst(&fx11),
                "baseline_error_pct_mean": mean(&base11),
                "baseline_error_pct_worst": worst(&base11),
            })),
            "sets": rows,
        }));
    }
    if args.json {
        writeln!(out, "{}", serde_json::json!({ "families": families }))?;
        return Ok(());
    }
    writeln!(
        out,
        "\nbench calibration: seeds {}–{}, 40 whole + 4 partial + 1 unsynchronised views each; target fx within 0.1 %, baseline within 0.2 %",
        args.first_seed,
        args.first_seed + args.seeds - 1
    )?;
    writeln!(
        out,
        "{:<9} {:<24} {:>14} {:>14} {:>8} {:>8} {:>9} {:>22}",
        "lens",
        "model",
        "fx err mean/worst",
        "B err mean/worst",
        "target",
        "unsync",
        "coverage",
        "before: fx / B worst"
    )?;
    for f in &families {
        writeln!(
            out,
            "{:<9} {:<24} {:>+7.3}/{:<6.3} {:>+7.3}/{:<6.3} {:>5}/{:<2} {:>5}/{:<2} {:>6}/{:<2} {:>22}",
            f["lens"].as_str().unwrap_or(""),
            format!(
                "{} k{}",
                f["distortion_model"].as_str().unwrap_or(""),
                f["k_coefficients"]
            ),
            f["fx_error_pct_mean"].as_f64().unwrap_or(f64::NAN),
            f["fx_error_pct_worst"].as_f64().unwrap_or(f64::NAN),
            f["baseline_error_pct_mean"].as_f64().unwrap_or(f64::NAN),
            f["baseline_error_pct_worst"].as_f64().unwrap_or(f64::NAN),
            f["within_target"],
            args.seeds,
            f["unsynchronised_rejected"],
            args.seeds,
            f["coverage_enough"],
            args.seeds,
            match f["before"].as_object() {
                Some(b) => format!(
                    "{:.3} / {:.3}",
                    b["fx_error_pct_worst"].as_f64().unwrap_or(f64::NAN),
                    b["baseline_error_pct_worst"].as_f64().unwrap_or(f64::NAN)
                ),
                None => "(--before)".into(),
            },
        )?;
    }
    Ok(())
}
