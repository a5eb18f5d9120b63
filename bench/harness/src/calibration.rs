//! Stereo calibration from chessboard views (OpenCV): corners found and refined to sub-pixel
//! in each eye, each eye calibrated alone for a start (the plumb-bob lens terms of a
//! [`LensModel`]: by default k1, k2 and the tangential terms, as ROS's camera_calibration
//! fits), then both together with free intrinsics (`stereoCalibrate`), then rectified (`stereoRectify`, zero disparity at infinity,
//! cropped to valid pixels). The result is the pair of CameraInfo the bench publishes: the
//! rectified P of the right eye carries −fx·B.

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

/// The board's inner corners in `image`, refined to sub-pixel; `None` where it is not seen.
pub fn find_corners(
    image: &Gray,
    board: &Board,
) -> Result<Option<Vec<[f32; 2]>>, CalibrationError> {
    let mat = image.mat()?;
    let mut corners: Vector<Point2f> = Vector::new();
    let found = calib3d::find_chessboard_corners(
        &mat,
        board.size(),
        &mut corners,
        calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE,
    )?;
    if !found || corners.len() != (board.columns * board.rows) as usize {
        return Ok(None);
    }
    // A 23-pixel window: chosen on the simulator's views (squares of 20–40 px) for the
    // principal point nearest the truth (docs/results/2026-12-22-constants.md#calibration).
    opencv::imgproc::corner_sub_pix(
        &mat,
        &mut corners,
        Size::new(11, 11),
        Size::new(-1, -1),
        TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 100, 1e-4)?,
    )?;
    Ok(Some(corners.iter().map(|p| [p.x, p.y]).collect()))
}

/// What a stereo calibration found.
#[derive(Debug, Clone)]
pub struct StereoFit {
    /// The rectified pair of CameraInfo (the right eye's P carries −fx·B).
    pub calibration: StereoCalibration,
    /// Reprojection error over both eyes and every view, RMS pixels (stereoCalibrate's).
    pub rms_px: f64,
    /// Each eye's reprojection error when calibrated alone.
    pub eye_rms_px: [f64; 2],
    /// Views calibrated from (the board found in both eyes).
    pub pairs: usize,
    /// Each eye's focal lengths (fx, fy) and principal point (cx, cy) before rectification.
    pub intrinsics: [[f64; 4]; 2],
    /// The distance between the eyes' centres, metres.
    pub baseline_m: f64,
}

/// Which lens terms a calibration fits (ROS camera_calibration's options of the same names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LensModel {
    /// Radial terms fitted, 0–3 (k1, k2, k3); the others are held at 0.
    pub k_coefficients: u8,
    /// Tangential terms (p1, p2) held at 0. With a narrow lens they trade with the principal
    /// point (docs/results/2026-12-22-constants.md#calibration).
    pub zero_tangent: bool,
}

impl Default for LensModel {
    fn default() -> Self {
        Self {
            k_coefficients: 2,
            zero_tangent: false,
        }
    }
}

impl LensModel {
    fn flags(&self) -> i32 {
        let mut flags = 0;
        for (k, flag) in [
            calib3d::CALIB_FIX_K1,
            calib3d::CALIB_FIX_K2,
            calib3d::CALIB_FIX_K3,
        ]
        .into_iter()
        .enumerate()
        {
            if k >= usize::from(self.k_coefficients) {
                flags |= flag;
            }
        }
        if self.zero_tangent {
            flags |= calib3d::CALIB_ZERO_TANGENT_DIST;
        }
        flags
    }
}

/// Calibrates a stereo pair from `views`: each the left and the right eye's corners of one
/// pose of `board`, in images of `width` × `height`.
pub fn calibrate(
    views: &[(Corners, Corners)],
    board: &Board,
    width: u32,
    height: u32,
    lens: LensModel,
) -> Result<StereoFit, CalibrationError> {
    if views.len() < MIN_PAIRS {
        return Err(CalibrationError::Input(format!(
            "the board was found in both eyes in {} views; expected at least {MIN_PAIRS}",
            views.len()
        )));
    }
    let points = ViewPoints::of(views, board);
    let size = Size::new(width as i32, height as i32);
    let criteria = TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 200, 1e-9)?;
    let EyeCalibrations {
        k,
        d,
        rms_px: eye_rms_px,
    } = points.calibrate_eyes(size, lens, criteria)?;
    let [mut k1, mut k2] = k;
    let [mut d1, mut d2] = d;
    let (mut r, mut t, mut e, mut f) = (
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    );
    let rms_px = calib3d::stereo_calibrate(
        &points.object,
        &points.left,
        &points.right,
        &mut k1,
        &mut d1,
        &mut k2,
        &mut d2,
        size,
        &mut r,
        &mut t,
        &mut e,
        &mut f,
        calib3d::CALIB_USE_INTRINSIC_GUESS | lens.flags(),
        criteria,
    )?;
    let [(r1, p1), (r2, p2)] = rectify([&k1, &k2], [&d1, &d2], size, &r, &t)?;
    let calibration = StereoCalibration {
        left: camera_info(&k1, &d1, &r1, &p1, width, height)?,
        right: camera_info(&k2, &d2, &r2, &p2, width, height)?,
    };
    let t = flat(&t)?;
    let intrinsics = [&calibration.left.k, &calibration.right.k].map(|k| [k[0], k[4], k[2], k[5]]);
    Ok(StereoFit {
        baseline_m: (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt(),
        calibration,
        rms_px,
        eye_rms_px,
        pairs: views.len(),
        intrinsics,
    })
}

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

    /// Calibrates each eye alone, the start of the stereo calibration.
    fn calibrate_eyes(
        &self,
        size: Size,
        lens: LensModel,
        criteria: TermCriteria,
    ) -> Result<EyeCalibrations, CalibrationError> {
        let mut k = [Mat::default(), Mat::default()];
        let mut d = [Mat::default(), Mat::default()];
        let mut eye_rms_px = [0.0; 2];
        for (e, image_points) in [&self.left, &self.right].into_iter().enumerate() {
            let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
            eye_rms_px[e] = calib3d::calibrate_camera(
                &self.object,
                image_points,
                size,
                &mut k[e],
                &mut d[e],
                &mut rvecs,
                &mut tvecs,
                lens.flags(),
                criteria,
            )?;
        }
        Ok(EyeCalibrations {
            k,
            d,
            rms_px: eye_rms_px,
        })
    }
}

/// Each eye calibrated alone, left then right.
struct EyeCalibrations {
    /// The camera matrices.
    k: [Mat; 2],
    /// The distortion coefficients.
    d: [Mat; 2],
    /// The reprojection errors, RMS pixels.
    rms_px: [f64; 2],
}

/// One eye's corners as OpenCV points.
fn points(c: &[[f32; 2]]) -> Vector<Point2f> {
    c.iter().map(|p| Point2f::new(p[0], p[1])).collect()
}

/// Rectifies the calibrated pair (zero disparity at infinity, cropped to valid pixels): each
/// eye's rectifying rotation and projection, left then right.
fn rectify(
    k: [&Mat; 2],
    d: [&Mat; 2],
    size: Size,
    r: &Mat,
    t: &Mat,
) -> Result<[(Mat, Mat); 2], CalibrationError> {
    let (mut r1, mut r2, mut p1, mut p2, mut q) = (
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    );
    calib3d::stereo_rectify(
        k[0],
        d[0],
        k[1],
        d[1],
        size,
        r,
        t,
        &mut r1,
        &mut r2,
        &mut p1,
        &mut p2,
        &mut q,
        calib3d::CALIB_ZERO_DISPARITY,
        0.0,
        size,
        None,
        None,
    )?;
    Ok([(r1, p1), (r2, p2)])
}

/// A matrix's elements as f64, row by row.
fn flat(m: &Mat) -> Result<Vec<f64>, CalibrationError> {
    let mut m64 = Mat::default();
    m.convert_to(&mut m64, core::CV_64F, 1.0, 0.0)?;
    Ok(m64.try_clone()?.data_typed::<f64>()?.to_vec())
}

/// One eye's rectified CameraInfo (plumb-bob) from its camera matrix, distortion, rectifying
/// rotation and projection.
fn camera_info(
    k: &Mat,
    d: &Mat,
    r: &Mat,
    p: &Mat,
    width: u32,
    height: u32,
) -> Result<CameraInfo, CalibrationError> {
    Ok(CameraInfo {
        header: Header::default(),
        height,
        width,
        distortion_model: "plumb_bob".into(),
        d: flat(d)?,
        k: flat(k)?.try_into().expect("3x3"),
        r: flat(r)?.try_into().expect("3x3"),
        p: flat(p)?.try_into().expect("3x4"),
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    })
}
