//! `bumpstop calibrate`: chessboard views in (a folder of stereo pairs, a stereo video or a
//! device), a stereo calibration out, in ROS camera_calibration YAML (see
//! `bumpstop_transport::calibration_file`), with the reprojection error.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use bumpstop_sensors::real::camera::{Capture, CaptureSettings, Layout};

use crate::cli::{CalibrateArgs, CameraModelArg, LayoutArg};
use bumpstop_harness::calibration::{self, Board, Gray};

pub fn run(args: &CalibrateArgs, out: &mut dyn Write) -> Result<()> {
    let board = Board::parse(&args.board, args.square_mm)?;
    let mut views = Views {
        board,
        views: Vec::new(),
        names: Vec::new(),
        not_found: Vec::new(),
        size: None,
    };
    if let Some(dir) = &args.images {
        for (name, l, r) in image_pairs(dir)? {
            views.take(load_gray(&l)?, load_gray(&r)?, &name)?;
        }
    } else {
        views.take_captured(args)?;
    }
    let (width, height) = views
        .size
        .ok_or_else(|| anyhow::anyhow!("no views: nothing to calibrate from"))?;
    let camera = match args.camera_model {
        CameraModelArg::Pinhole => calibration::CameraModel::Pinhole,
        CameraModelArg::Fisheye => calibration::CameraModel::Fisheye,
    };
    let lens = calibration::LensModel::new(camera, args.k_coefficients, args.zero_tangent_dist)
        .map_err(|e| anyhow::anyhow!("--{}", e.to_string().replace('_', "-")))?;
    let candidates = views.names.len() + views.not_found.len();
    let fit = calibration::calibrate(&views.views, &board, width, height, lens)
        .map_err(|e| anyhow::anyhow!("{e} ({candidates} views looked at)"))?;
    fit.calibration
        .save(&args.output)
        .map_err(|e| anyhow::anyhow!("--output: {e}"))?;
    report(out, args, &board, &views, lens, &fit)
}

/// The views looked at so far: those with the board in both eyes and their names, those
/// without, and the one size they must all share.
struct Views {
    board: Board,
    views: Vec<(calibration::Corners, calibration::Corners)>,
    names: Vec<String>,
    not_found: Vec<String>,
    size: Option<(u32, u32)>,
}

impl Views {
    /// Takes one candidate view; whether the board was found in both eyes.
    fn take(&mut self, left: Gray, right: Gray, name: &str) -> Result<bool> {
        if (left.width, left.height) != (right.width, right.height) {
            anyhow::bail!(
                "{name}: the eyes are {}x{} and {}x{}; expected one size",
                left.width,
                left.height,
                right.width,
                right.height
            );
        }
        match self.size {
            None => self.size = Some((left.width, left.height)),
            Some(s) if s != (left.width, left.height) => anyhow::bail!(
                "{name}: {}x{}, where the views before it are {}x{}",
                left.width,
                left.height,
                s.0,
                s.1
            ),
            Some(_) => {}
        }
        // The right eye is searched only where the left eye saw the board: a search that
        // fails takes the longest.
        let l = calibration::find_corners(&left, &self.board)?;
        let r = match l {
            Some(_) => calibration::find_corners(&right, &self.board)?,
            None => None,
        };
        if let (Some(l), Some(r)) = (l, r) {
            self.views.push((l, r));
            self.names.push(name.to_string());
            return Ok(true);
        }
        self.not_found.push(name.to_string());
        Ok(false)
    }

    /// Takes the pairs of `--file` or `--device`: a file to its end, a device until `--views`
    /// boards were found (or Ctrl-C).
    fn take_captured(&mut self, args: &CalibrateArgs) -> Result<()> {
        let (w, h) = eye_size(args.eye_size.as_deref())?;
        let settings = CaptureSettings {
            layout: match args.layout {
                LayoutArg::SideBySide => Layout::SideBySide,
                LayoutArg::TwoDevices => Layout::TwoDevices,
            },
            eye_width: w,
            eye_height: h,
            fps: 30.0,
            start_ns: 0,
        };
        let mut capture = match &args.file {
            Some(f) => Capture::file(f, settings)?,
            None => Capture::devices(&args.device, settings)?,
        };
        let live = args.file.is_none();
        let (mut k, mut found) = (0, 0);
        while let Some(frame) = capture.next_pair()? {
            let gray = |bgr: &[u8]| bgr_to_gray(frame.width, frame.height, bgr);
            found += usize::from(self.take(
                gray(&frame.left),
                gray(&frame.right),
                &format!("frame {k}"),
            )?);
            k += 1;
            if (live && found >= args.views) || super::interrupted() {
                break;
            }
        }
        Ok(())
    }
}

/// A bgr8 image as grey levels (ITU-R BT.601 weights), what the corner finder takes.
fn bgr_to_gray(width: u32, height: u32, bgr: &[u8]) -> Gray {
    Gray {
        width,
        height,
        data: bgr
            .chunks_exact(3)
            .map(|p| {
                (0.114 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.299 * f64::from(p[2]))
                    .round() as u8
            })
            .collect(),
    }
}

/// Prints the fit, as JSON or text.
fn report(
    out: &mut dyn Write,
    args: &CalibrateArgs,
    board: &Board,
    views: &Views,
    lens: calibration::LensModel,
    fit: &calibration::StereoFit,
) -> Result<()> {
    let p = &fit.calibration.left.p;
    let candidates = views.names.len() + views.not_found.len();
    let rejected: Vec<(&String, &calibration::ViewError)> = views
        .names
        .iter()
        .zip(&fit.views)
        .filter(|(_, e)| !e.used)
        .collect();
    let coverage = &fit.coverage;
    if args.json {
        let measures = |f: &dyn Fn(usize) -> serde_json::Value| -> serde_json::Value {
            calibration::coverage::MEASURES
                .iter()
                .enumerate()
                .map(|(i, m)| (m.to_lowercase(), f(i)))
                .collect::<serde_json::Map<_, _>>()
                .into()
        };
        let json = serde_json::json!({
            "output": args.output.display().to_string(),
            "distortion_model": lens.distortion_model(),
            "views": candidates,
            "views_used": fit.pairs,
            "views_without_board": views.not_found,
            "views_rejected": rejected.iter().map(|(n, _)| n).collect::<Vec<_>>(),
            "view_errors": views.names.iter().zip(&fit.views).map(|(n, e)| serde_json::json!({
                "name": n, "left_rms_px": e.left_rms_px, "right_rms_px": e.right_rms_px,
                "used": e.used,
            })).collect::<Vec<_>>(),
            "reprojection_rms_px": fit.rms_px,
            "eye_reprojection_rms_px": fit.eye_rms_px,
            "intrinsics": fit.intrinsics.map(|[fx, fy, cx, cy]| serde_json::json!({
                "fx": fx, "fy": fy, "cx": cx, "cy": cy
            })),
            "distortion": [&fit.calibration.left.d, &fit.calibration.right.d],
            "baseline_m": fit.baseline_m,
            "rectified": {"fx": p[0], "fy": p[5], "cx": p[2], "cy": p[6],
                          "baseline_m": fit.calibration.baseline_m()},
            "coverage": {
                "range": measures(&|i| serde_json::json!([coverage.range[i].0, coverage.range[i].1])),
                "progress": measures(&|i| serde_json::json!(coverage.progress[i])),
                "enough": coverage.enough(),
                "more_views": coverage.short(),
            },
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "calibrated from {} of {candidates} views (board {}x{}, {} mm squares, {}): reprojection error {:.3} px RMS (left alone {:.3}, right alone {:.3})",
        fit.pairs,
        board.columns,
        board.rows,
        board.square_m * 1e3,
        lens.distortion_model(),
        fit.rms_px,
        fit.eye_rms_px[0],
        fit.eye_rms_px[1]
    )?;
    if !views.not_found.is_empty() {
        writeln!(
            out,
            "  board not found in both eyes: {} view(s) ({})",
            views.not_found.len(),
            abbreviated(&views.not_found)
        )?;
    }
    for (name, e) in &rejected {
        writeln!(
            out,
            "  rejected {name}: {:.2} px left, {:.2} px right, against the others' median {:.3} px",
            e.left_rms_px,
            e.right_rms_px,
            median_used(&fit.views)
        )?;
    }
    for (eye, [fx, fy, cx, cy]) in ["left", "right"].into_iter().zip(fit.intrinsics) {
        writeln!(
            out,
            "  {eye}: fx {fx:.2} fy {fy:.2} cx {cx:.2} cy {cy:.2} px"
        )?;
    }
    writeln!(
        out,
        "  coverage: {}",
        calibration::coverage::MEASURES
            .iter()
            .enumerate()
            .map(|(i, m)| format!("{m} {:.0} %", coverage.progress[i] * 100.0))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    if !coverage.enough() {
        writeln!(out, "  more views needed: {}", coverage.short().join("; "))?;
    }
    writeln!(
        out,
        "  baseline {:.2} mm; rectified fx {:.2} px; wrote {}/left.yaml and right.yaml",
        fit.baseline_m * 1e3,
        p[0],
        args.output.display()
    )?;
    Ok(())
}

/// The median error of the views used, px.
fn median_used(errors: &[calibration::ViewError]) -> f64 {
    let mut used: Vec<f64> = errors
        .iter()
        .filter(|e| e.used)
        .map(|e| e.worst_px())
        .collect();
    used.sort_by(f64::total_cmp);
    used.get(used.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Up to five names, then how many more.
fn abbreviated(names: &[String]) -> String {
    let mut text = names.iter().take(5).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > 5 {
        text += &format!(" and {} more", names.len() - 5);
    }
    text
}

fn eye_size(text: Option<&str>) -> Result<(u32, u32)> {
    let text = text.ok_or_else(|| {
        anyhow::anyhow!("--eye-size: needed with --file and --device, e.g. 640x480")
    })?;
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse::<u32>().ok()?, h.trim().parse::<u32>().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0);
    parsed.ok_or_else(|| anyhow::anyhow!("--eye-size {text}: expected WIDTHxHEIGHT, e.g. 640x480"))
}

/// The stereo pairs of a folder: (name, left file, right file), by name.
fn image_pairs(dir: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    let layouts = [
        ("mav0/cam0/data", "mav0/cam1/data"),
        ("cam0/data", "cam1/data"),
        ("left", "right"),
    ];
    let Some((l, r)) = layouts
        .iter()
        .map(|(l, r)| (dir.join(l), dir.join(r)))
        .find(|(l, r)| l.is_dir() && r.is_dir())
    else {
        anyhow::bail!(
            "--images {}: expected left/ and right/ folders, or a EuRoC folder (mav0/cam0/data and mav0/cam1/data)",
            dir.display()
        );
    };
    let mut pairs = Vec::new();
    let mut names: Vec<String> = std::fs::read_dir(&l)
        .with_context(|| format!("{}: cannot read", l.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.to_ascii_lowercase().ends_with(".png"))
        .collect();
    names.sort();
    for name in names {
        let right = r.join(&name);
        if right.is_file() {
            pairs.push((name.clone(), l.join(&name), right));
        }
    }
    if pairs.is_empty() {
        anyhow::bail!(
            "--images {}: no PNG file in {} has its namesake in {}",
            dir.display(),
            l.display(),
            r.display()
        );
    }
    Ok(pairs)
}

fn load_gray(path: &Path) -> Result<Gray> {
    let image = image::open(path)
        .with_context(|| format!("{}: not a readable image", path.display()))?
        .to_luma8();
    Ok(Gray {
        width: image.width(),
        height: image.height(),
        data: image.into_raw(),
    })
}
