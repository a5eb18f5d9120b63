//! `bumpstop calibrate`: chessboard views in (a folder of stereo pairs, a stereo video or a
//! device), a stereo calibration out, in ROS camera_calibration YAML (see
//! `bumpstop_transport::calibration_file`), with the reprojection error.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use bumpstop_sensors::real::camera::{Capture, CaptureSettings, Layout};

use crate::cli::{CalibrateArgs, LayoutArg};
use bumpstop_harness::calibration::{self, Board, Gray};

pub fn run(args: &CalibrateArgs, out: &mut dyn Write) -> Result<()> {
    let board = Board::parse(&args.board, args.square_mm)?;
    let mut views = Views {
        board,
        views: Vec::new(),
        candidates: 0,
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
    let lens = calibration::LensModel {
        k_coefficients: args.k_coefficients,
        zero_tangent: args.zero_tangent_dist,
    };
    let candidates = views.candidates;
    let fit = calibration::calibrate(&views.views, &board, width, height, lens)
        .map_err(|e| anyhow::anyhow!("{e} ({candidates} views looked at)"))?;
    fit.calibration
        .save(&args.output)
        .map_err(|e| anyhow::anyhow!("--output: {e}"))?;
    report(out, args, &board, candidates, &fit)
}

/// The views looked at so far: those with the board in both eyes, how many were candidates,
/// and the one size they must all share.
struct Views {
    board: Board,
    views: Vec<(calibration::Corners, calibration::Corners)>,
    candidates: usize,
    size: Option<(u32, u32)>,
}

impl Views {
    /// Takes one candidate view; whether the board was found in both eyes.
    fn take(&mut self, left: Gray, right: Gray, name: &str) -> Result<bool> {
        self.candidates += 1;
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
        if let (Some(l), Some(r)) = (
            calibration::find_corners(&left, &self.board)?,
            calibration::find_corners(&right, &self.board)?,
        ) {
            self.views.push((l, r));
            return Ok(true);
        }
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
    candidates: usize,
    fit: &calibration::StereoFit,
) -> Result<()> {
    let p = &fit.calibration.left.p;
    if args.json {
        let json = serde_json::json!({
            "output": args.output.display().to_string(),
            "views": candidates,
            "views_used": fit.pairs,
            "reprojection_rms_px": fit.rms_px,
            "eye_reprojection_rms_px": fit.eye_rms_px,
            "intrinsics": fit.intrinsics.map(|[fx, fy, cx, cy]| serde_json::json!({
                "fx": fx, "fy": fy, "cx": cx, "cy": cy
            })),
            "distortion": [&fit.calibration.left.d, &fit.calibration.right.d],
            "baseline_m": fit.baseline_m,
            "rectified": {"fx": p[0], "fy": p[5], "cx": p[2], "cy": p[6],
                          "baseline_m": fit.calibration.baseline_m()},
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
    } else {
        writeln!(
            out,
            "calibrated from {} of {candidates} views (board {}x{}, {} mm squares): reprojection error {:.3} px RMS (left alone {:.3}, right alone {:.3})",
            fit.pairs,
            board.columns,
            board.rows,
            board.square_m * 1e3,
            fit.rms_px,
            fit.eye_rms_px[0],
            fit.eye_rms_px[1]
        )?;
        for (eye, [fx, fy, cx, cy]) in ["left", "right"].into_iter().zip(fit.intrinsics) {
            writeln!(
                out,
                "  {eye}: fx {fx:.2} fy {fy:.2} cx {cx:.2} cy {cy:.2} px"
            )?;
        }
        writeln!(
            out,
            "  baseline {:.2} mm; rectified fx {:.2} px; wrote {}/left.yaml and right.yaml",
            fit.baseline_m * 1e3,
            p[0],
            args.output.display()
        )?;
    }
    Ok(())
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
