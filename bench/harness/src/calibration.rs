//! Stereo calibration from chessboard views (OpenCV): corners found and refined to sub-pixel
//! in each eye ([`corners`]), each eye calibrated alone for a start, then both together with free
//! intrinsics, in the lens model asked for ([`lens`]); views whose reprojection disagrees with
//! the rest are dropped and the pair fitted again; then rectified (zero disparity at infinity).
//! The result is the pair of CameraInfo the bench publishes (the rectified P of the right eye
//! carries −fx·B), each view's errors, and what the views cover ([`coverage`]).

pub mod corners;
pub mod coverage;
pub mod lens;

pub use corners::CornerWindow;
pub use coverage::Coverage;
pub use lens::{CameraModel, LensModel};

use bumpstop_transport::calibration_file::StereoCalibration;
use bumpstop_transport::messages::{CameraInfo, Header, RegionOfInterest};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;

/// Views with the board found in both eyes that a calibration needs at least.
pub const MIN_PAIRS: usize = 6;

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// Input it cannot take (a malformed board, too few views), with the reason.
    #[error("{0}")]
    Input(String),
    /// An error from OpenCV.
    #[error(transparent)]
    OpenCv(#[from] opencv::Error),
}

/// The chessboard: inner corners along and across, and the square's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Inner corners along the board.
    pub columns: u32,
    /// Inner corners across the board.
    pub rows: u32,
    /// A square's side, m.
    pub square_m: f64,
}

impl Board {
    /// `9x6` and a side in mm.
    pub fn parse(text: &str, square_mm: f64) -> Result<Self, CalibrationError> {
        let bad = || {
            CalibrationError::Input(format!(
                "board `{text}`: expected the inner corners as COLUMNSxROWS, e.g. 9x6"
            ))
        };
        let (c, r) = text.split_once(['x', 'X']).ok_or_else(bad)?;
        let (columns, rows) = (c.trim().parse::<u32>(), r.trim().parse::<u32>());
        let (Ok(columns), Ok(rows)) = (columns, rows) else {
            return Err(bad());
        };
        if columns < 2 || rows < 2 {
            return Err(bad());
        }
        if !(square_mm.is_finite() && square_mm > 0.0) {
            return Err(CalibrationError::Input(format!(
                "square_mm: expected a side > 0, got {square_mm}"
            )));
        }
        Ok(Self {
            columns,
            rows,
            square_m: square_mm * 1e-3,
        })
    }

    fn size(&self) -> Size {
        Size::new(self.columns as i32, self.rows as i32)
    }

    /// The corners on the board, metres, in the order OpenCV finds them (row by row).
    fn object_points(&self) -> Vector<Point3f> {
        (0..self.rows)
            .flat_map(|r| {
                (0..self.columns).map(move |c| {
                    Point3f::new(
                        (f64::from(c) * self.square_m) as f32,
                        (f64::from(r) * self.square_m) as f32,
                        0.0,
                    )
                })
            })
            .collect()
    }
}

/// One eye's corners of one view, pixels, in the board's order.
pub type Corners = Vec<[f32; 2]>;

/// A grey image, row-major.
#[derive(Debug, Clone)]
pub struct Gray {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// One byte per pixel, row by row (`width × height` bytes).
    pub data: Vec<u8>,
}

impl Gray {
    fn mat(&self) -> Result<Mat, CalibrationError> {
        let flat = Mat::new_rows_cols_with_data(1, self.data.len() as i32, &self.data)?;
        Ok(flat.reshape(1, self.height as i32)?.try_clone()?)
    }
}

/// The board's inner corners in `image`, refined to sub-pixel in a window sized from their
/// spacing; `None` where the whole board is not seen.
pub fn find_corners(image: &Gray, board: &Board) -> Result<Option<Corners>, CalibrationError> {
    corners::find(image, board, CornerWindow::FromSpacing)
}

/// One view's reprojection errors under the final fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewError {
    /// The left eye's, RMS px (the board posed from the left eye's corners).
    pub left_rms_px: f64,
    /// The right eye's, RMS px, with the board where the left eye and the pair's pose put it:
    /// large where the eyes saw different poses.
    pub right_rms_px: f64,
    /// Whether the fit used it (it was dropped when it disagreed with the rest).
    pub used: bool,
}

impl ViewError {
    /// The larger of the two eyes' errors.
    pub fn worst_px(&self) -> f64 {
        self.left_rms_px.max(self.right_rms_px)
    }
}

/// What a stereo calibration found.
#[derive(Debug, Clone)]
pub struct StereoFit {
    /// The rectified pair of CameraInfo (the right eye's P carries −fx·B).
    pub calibration: StereoCalibration,
    /// Reprojection error over both eyes and the views used, RMS pixels (the pair's fit).
    pub rms_px: f64,
    /// Each eye's reprojection error when calibrated alone, over the views used.
    pub eye_rms_px: [f64; 2],
    /// Views calibrated from.
    pub pairs: usize,
    /// Each view's errors, in the order given.
    pub views: Vec<ViewError>,
    /// Each eye's focal lengths (fx, fy) and principal point (cx, cy) before rectification.
    pub intrinsics: [[f64; 4]; 2],
    /// The distance between the eyes' centres, metres.
    pub baseline_m: f64,
    /// What the views used cover, in the left eye.
    pub coverage: Coverage,
}

/// A view is dropped when its worse eye's error exceeds this many times the median view's…
pub const REJECT_FACTOR: f64 = 3.0;
/// …and this many pixels: a sharp set's views all sit far below it.
pub const REJECT_FLOOR_PX: f64 = 0.25;

/// Calibrates a stereo pair from `views`: each the left and the right eye's corners of one
/// pose of `board`, in images of `width` × `height`.
pub fn calibrate(
    views: &[(Corners, Corners)],
    board: &Board,
    width: u32,
    height: u32,
    lens: LensModel,
) -> Result<StereoFit, CalibrationError> {
    calibrate_views(views, board, width, height, lens, true)
}

/// [`calibrate`], dropping the views that disagree or (`reject` false) using every view, as
/// `calibrate` did before it dropped any (kept for `bench calibration --before`).
pub fn calibrate_views(
    views: &[(Corners, Corners)],
    board: &Board,
    width: u32,
    height: u32,
    lens: LensModel,
    reject: bool,
) -> Result<StereoFit, CalibrationError> {
    if views.len() < MIN_PAIRS {
        return Err(CalibrationError::Input(format!(
            "the board was found in both eyes in {} views; expected at least {MIN_PAIRS}",
            views.len()
        )));
    }
    let all = ViewPoints::of(views, board);
    let size = Size::new(width as i32, height as i32);
    // Views whose eyes disagree grossly on the board's pose go first: the pair's fit would
    // not converge with them (OpenCV's fisheye asserts).
    let mut used: Vec<bool> = if reject {
        all.out_of_step(lens, size)?.iter().map(|o| !o).collect()
    } else {
        vec![true; views.len()]
    };
    if used.iter().filter(|u| **u).count() < MIN_PAIRS {
        return Err(CalibrationError::Input(format!(
            "the eyes agree on the board's pose in {} of {} views; expected at least {MIN_PAIRS} (are the eyes' images taken together?)",
            used.iter().filter(|u| **u).count(),
            views.len()
        )));
    }
    // Fitted, then fitted again without the view that disagrees most, until none does: one at
    // a time, as one bad view inflates the others' errors under the fit it spoils. A view
    // dropped, or out of step by the eyes' own poses, comes back once the fit agrees with it.
    let mut rounds = 0;
    let mut fit = loop {
        let fit = PairFit::of(&all.subset(&used), lens, size)?;
        let errors = all.errors(&fit, lens)?;
        rounds += 1;
        let worst = |i: usize| errors[i].0.max(errors[i].1);
        let mut kept: Vec<f64> = (0..views.len()).filter(|&i| used[i]).map(worst).collect();
        kept.sort_by(f64::total_cmp);
        let limit = (kept[kept.len() / 2] * REJECT_FACTOR).max(REJECT_FLOOR_PX);
        if !reject || rounds > 2 * views.len() {
            break (fit, errors);
        }
        let back: Vec<usize> = (0..views.len())
            .filter(|&i| !used[i] && worst(i) <= limit)
            .collect();
        if !back.is_empty() {
            for i in back {
                used[i] = true;
            }
            continue;
        }
        let drop = (0..views.len())
            .filter(|&i| used[i] && worst(i) > limit)
            .max_by(|&a, &b| worst(a).total_cmp(&worst(b)));
        match drop {
            Some(i) if kept.len() > MIN_PAIRS => used[i] = false,
            _ => break (fit, errors),
        }
    };
    let ((pair, errors), used) = (&mut fit, used);
    let rectified = lens.rectify(&pair.k, &pair.d, size, &pair.r, &pair.t)?;
    let [(r1, p1), (r2, p2)] = &rectified;
    let calibration = StereoCalibration {
        left: camera_info(&pair.k[0], &pair.d[0], r1, p1, width, height, lens)?,
        right: camera_info(&pair.k[1], &pair.d[1], r2, p2, width, height, lens)?,
    };
    let t = flat(&pair.t)?;
    let intrinsics = [&calibration.left.k, &calibration.right.k].map(|k| [k[0], k[4], k[2], k[5]]);
    let used_left: Vec<&Corners> = views
        .iter()
        .zip(&used)
        .filter(|(_, u)| **u)
        .map(|(v, _)| &v.0)
        .collect();
    Ok(StereoFit {
        baseline_m: (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt(),
        calibration,
        rms_px: pair.rms_px,
        eye_rms_px: pair.eye_rms_px,
        pairs: used_left.len(),
        views: errors
            .iter()
            .zip(&used)
            .map(|(e, u)| ViewError {
                left_rms_px: e.0,
                right_rms_px: e.1,
                used: *u,
            })
            .collect(),
        intrinsics,
        coverage: Coverage::of(&used_left, board, width, height),
    })
}

/// The pair fitted on some views: each eye's camera matrix and distortion, the right eye's
/// pose, and the errors.
struct PairFit {
    k: [Mat; 2],
    d: [Mat; 2],
    r: Mat,
    t: Mat,
    rms_px: f64,
    eye_rms_px: [f64; 2],
}

impl PairFit {
    /// Each eye alone for a start, then both together.
    fn of(points: &ViewPoints, lens: LensModel, size: Size) -> Result<Self, CalibrationError> {
        let criteria = criteria()?;
        let [left, right] = points.calibrate_eyes(lens, size)?;
        let (rms1, rms2) = (left.rms_px, right.rms_px);
        let (mut k, mut d) = ([left.k, right.k], [left.d, right.d]);
        let (r, t, rms_px) = lens.calibrate_pair(
            &points.object,
            &points.left,
            &points.right,
            &mut k,
            &mut d,
            size,
            criteria,
        )?;
        Ok(Self {
            k,
            d,
            r,
            t,
            rms_px,
            eye_rms_px: [rms1, rms2],
        })
    }
}

/// The fits' stopping rule.
fn criteria() -> Result<TermCriteria, CalibrationError> {
    Ok(TermCriteria::new(
        core::TermCriteria_COUNT + core::TermCriteria_EPS,
        200,
        1e-9,
    )?)
}

/// A view is out of step when the eyes, calibrated alone, put the right eye more than this
/// share of the baseline away from where the other views put it…
pub const OUT_OF_STEP_SHARE: f64 = 0.1;
/// …or turned by more than this, rad.
pub const OUT_OF_STEP_RAD: f64 = 0.035;

/// The views as OpenCV takes them: per view the board's corners in metres and each eye's
/// corners in pixels, both eyes numbering the board alike.
struct ViewPoints {
    /// The board's corners, once per view.
    object: Vector<Vector<Point3f>>,
    /// The left eye's corners per view.
    left: Vector<Vector<Point2f>>,
    /// The right eye's corners per view, reversed where OpenCV numbered them from the other
    /// end than the left eye's.
    right: Vector<Vector<Point2f>>,
}

impl ViewPoints {
    /// Collects the views' points of `board`.
    fn of(views: &[(Corners, Corners)], board: &Board) -> Self {
        let mut object: Vector<Vector<Point3f>> = Vector::new();
        let (mut left, mut right): (Vector<Vector<Point2f>>, Vector<Vector<Point2f>>) =
            (Vector::new(), Vector::new());
        for (l, r) in views {
            object.push(board.object_points());
            left.push(points(l));
            // OpenCV may find a board from either end; both eyes must number it alike.
            let (dl, dr) = (
                [l[l.len() - 1][0] - l[0][0], l[l.len() - 1][1] - l[0][1]],
                [r[r.len() - 1][0] - r[0][0], r[r.len() - 1][1] - r[0][1]],
            );
            if dl[0] * dr[0] + dl[1] * dr[1] < 0.0 {
                let reversed: Vec<[f32; 2]> = r.iter().rev().copied().collect();
                right.push(points(&reversed));
            } else {
                right.push(points(r));
            }
        }
        Self {
            object,
            left,
            right,
        }
    }

    /// Each eye calibrated alone.
    fn calibrate_eyes(
        &self,
        lens: LensModel,
        size: Size,
    ) -> Result<[lens::EyeFit; 2], CalibrationError> {
        Ok([
            lens.calibrate_eye(&self.object, &self.left, size, criteria()?)?,
            lens.calibrate_eye(&self.object, &self.right, size, criteria()?)?,
        ])
    }

    /// Which views are out of step: the right eye's pose from the left, as each view's own
    /// board poses give it, far from the median over the views (a pair whose eyes saw the
    /// board at different instants).
    fn out_of_step(&self, lens: LensModel, size: Size) -> Result<Vec<bool>, CalibrationError> {
        let [left, right] = self.calibrate_eyes(lens, size)?;
        let pose = |eye: &lens::EyeFit, i: usize| -> Result<_, CalibrationError> {
            let mut r = Mat::default();
            calib3d::rodrigues_def(&eye.rvecs.get(i)?, &mut r)?;
            Ok((
                nalgebra::Matrix3::from_row_slice(&flat(&r)?),
                nalgebra::Vector3::from_row_slice(&flat(&eye.tvecs.get(i)?)?),
            ))
        };
        let relative = (0..self.object.len())
            .map(|i| {
                let ((rl, tl), (rr, tr)) = (pose(&left, i)?, pose(&right, i)?);
                let r = rr * rl.transpose();
                Ok((nalgebra::Rotation3::from_matrix_unchecked(r), tr - r * tl))
            })
            .collect::<Result<Vec<_>, CalibrationError>>()?;
        let median = |f: &dyn Fn(usize) -> f64| {
            let mut v: Vec<f64> = (0..relative.len()).map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let t = nalgebra::Vector3::from_fn(|k, _| median(&|i| relative[i].1[k]));
        let axis = nalgebra::Vector3::from_fn(|k, _| median(&|i| relative[i].0.scaled_axis()[k]));
        let r = nalgebra::Rotation3::new(axis);
        Ok(relative
            .iter()
            .map(|(ri, ti)| {
                (ti - t).norm() > OUT_OF_STEP_SHARE * t.norm() || ri.angle_to(&r) > OUT_OF_STEP_RAD
            })
            .collect())
    }

    /// The views marked in `used`.
    fn subset(&self, used: &[bool]) -> Self {
        let pick = |all: &Vector<Vector<Point2f>>| -> Vector<Vector<Point2f>> {
            all.iter()
                .zip(used)
                .filter(|(_, u)| **u)
                .map(|(v, _)| v)
                .collect()
        };
        Self {
            object: self
                .object
                .iter()
                .zip(used)
                .filter(|(_, u)| **u)
                .map(|(v, _)| v)
                .collect(),
            left: pick(&self.left),
            right: pick(&self.right),
        }
    }

    /// Each view's reprojection errors under `fit`, RMS px: the left eye's with the board
    /// posed from its own corners, the right eye's with the board where that pose and the
    /// pair's put it.
    fn errors(&self, fit: &PairFit, lens: LensModel) -> Result<Vec<(f64, f64)>, CalibrationError> {
        let r = flat(&fit.r)?;
        let t = flat(&fit.t)?;
        let pair_rotation = nalgebra::Matrix3::from_row_slice(&r);
        let pair_translation = nalgebra::Vector3::from_row_slice(&t);
        (0..self.object.len())
            .map(|i| {
                let (object, left, right) =
                    (self.object.get(i)?, self.left.get(i)?, self.right.get(i)?);
                let (rvec, tvec) = lens.pose(&object, &left, &fit.k[0], &fit.d[0])?;
                let left_rms = rms(
                    &lens.project(&object, &rvec, &tvec, &fit.k[0], &fit.d[0])?,
                    &left,
                );
                // The board in the right eye: x_right = R · (R_board · x + t_board) + T.
                let mut board_rotation = Mat::default();
                calib3d::rodrigues_def(&rvec, &mut board_rotation)?;
                let board_rotation = nalgebra::Matrix3::from_row_slice(&flat(&board_rotation)?);
                let board_translation = nalgebra::Vector3::from_row_slice(&flat(&tvec)?);
                let rotation = pair_rotation * board_rotation;
                let translation = pair_rotation * board_translation + pair_translation;
                let rotation_mat =
                    Mat::new_rows_cols_with_data(3, 3, rotation.transpose().as_slice())?
                        .try_clone()?;
                let mut right_rvec = Mat::default();
                calib3d::rodrigues_def(&rotation_mat, &mut right_rvec)?;
                let right_tvec =
                    Mat::new_rows_cols_with_data(3, 1, translation.as_slice())?.try_clone()?;
                let right_rms = rms(
                    &lens.project(&object, &right_rvec, &right_tvec, &fit.k[1], &fit.d[1])?,
                    &right,
                );
                Ok((left_rms, right_rms))
            })
            .collect()
    }
}

/// The RMS distance between two point lists, px.
fn rms(a: &Vector<Point2f>, b: &Vector<Point2f>) -> f64 {
    let sum: f64 = a
        .iter()
        .zip(b.iter())
        .map(|(p, q)| f64::from((p.x - q.x).powi(2) + (p.y - q.y).powi(2)))
        .sum();
    (sum / a.len().max(1) as f64).sqrt()
}

/// One eye's corners as OpenCV points.
fn points(c: &[[f32; 2]]) -> Vector<Point2f> {
    c.iter().map(|p| Point2f::new(p[0], p[1])).collect()
}

/// A matrix's elements as f64, row by row.
fn flat(m: &Mat) -> Result<Vec<f64>, CalibrationError> {
    let mut m64 = Mat::default();
    m.convert_to(&mut m64, core::CV_64F, 1.0, 0.0)?;
    Ok(m64.try_clone()?.data_typed::<f64>()?.to_vec())
}

/// One eye's rectified CameraInfo from its camera matrix, distortion, rectifying rotation and
/// projection, in `lens`'s distortion model.
fn camera_info(
    k: &Mat,
    d: &Mat,
    r: &Mat,
    p: &Mat,
    width: u32,
    height: u32,
    lens: LensModel,
) -> Result<CameraInfo, CalibrationError> {
    Ok(CameraInfo {
        header: Header::default(),
        height,
        width,
        distortion_model: lens.distortion_model().into(),
        // OpenCV may hand back more terms than the model has (all held at 0).
        d: flat(d)?.into_iter().take(lens.coefficients()).collect(),
        k: flat(k)?.try_into().expect("3x3"),
        r: flat(r)?.try_into().expect("3x3"),
        p: flat(p)?.try_into().expect("3x4"),
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    })
}
