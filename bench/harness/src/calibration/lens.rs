//! The lens models a calibration fits and OpenCV's calls for each: the pinhole camera with
//! plumb-bob (k1–k3, p1, p2) or rational (k1–k6, p1, p2) distortion, and the fisheye
//! (equidistant, k1–k4). Each names itself as ROS's `distortion_model` does.

use opencv::calib3d;
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;

use super::CalibrationError;

/// The camera model (ROS camera_calibration's `--camera_model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CameraModel {
    /// A pinhole with polynomial distortion.
    #[default]
    Pinhole,
    /// An equidistant fisheye.
    Fisheye,
}

/// Which lens terms a calibration fits (ROS camera_calibration's options of the same names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LensModel {
    /// Pinhole or fisheye.
    pub camera: CameraModel,
    /// Radial terms fitted; the others are held at 0. Pinhole: 0–6 (k1–k3 plumb-bob; 4–6 the
    /// rational model's k4–k6 too); fisheye: 0–4.
    pub k_coefficients: u8,
    /// Tangential terms (p1, p2) held at 0 (pinhole only). With a narrow lens they trade with
    /// the principal point (docs/results/2026-12-22-constants.md#calibration).
    pub zero_tangent: bool,
}

impl Default for LensModel {
    fn default() -> Self {
        Self {
            camera: CameraModel::Pinhole,
            k_coefficients: 2,
            zero_tangent: false,
        }
    }
}

impl LensModel {
    /// The model, checked: the terms it may fit.
    pub fn new(
        camera: CameraModel,
        k_coefficients: u8,
        zero_tangent: bool,
    ) -> Result<Self, CalibrationError> {
        let most = match camera {
            CameraModel::Pinhole => 6,
            CameraModel::Fisheye => 4,
        };
        if k_coefficients > most {
            return Err(CalibrationError::Input(format!(
                "k_coefficients: {k_coefficients}; the {} model has at most {most}",
                camera.name()
            )));
        }
        if zero_tangent && camera == CameraModel::Fisheye {
            return Err(CalibrationError::Input(
                "zero_tangent_dist: the fisheye model has no tangential terms".into(),
            ));
        }
        Ok(Self {
            camera,
            k_coefficients,
            zero_tangent,
        })
    }

    /// ROS's `distortion_model` for this lens.
    pub fn distortion_model(&self) -> &'static str {
        match self.camera {
            CameraModel::Fisheye => "equidistant",
            CameraModel::Pinhole if self.k_coefficients > 3 => "rational_polynomial",
            CameraModel::Pinhole => "plumb_bob",
        }
    }

    /// How many coefficients ROS's `D` holds in this model.
    pub fn coefficients(&self) -> usize {
        match self.distortion_model() {
            "equidistant" => 4,
            "rational_polynomial" => 8,
            _ => 5,
        }
    }

    /// OpenCV's flags for the terms held.
    fn flags(&self) -> i32 {
        let fix = match self.camera {
            CameraModel::Pinhole => vec![
                calib3d::CALIB_FIX_K1,
                calib3d::CALIB_FIX_K2,
                calib3d::CALIB_FIX_K3,
                calib3d::CALIB_FIX_K4,
                calib3d::CALIB_FIX_K5,
                calib3d::CALIB_FIX_K6,
            ],
            CameraModel::Fisheye => vec![
                calib3d::Fisheye_CALIB_FIX_K1,
                calib3d::Fisheye_CALIB_FIX_K2,
                calib3d::Fisheye_CALIB_FIX_K3,
                calib3d::Fisheye_CALIB_FIX_K4,
            ],
        };
        let mut flags = fix
            .into_iter()
            .enumerate()
            .filter(|(k, _)| *k >= usize::from(self.k_coefficients))
            .fold(0, |f, (_, flag)| f | flag);
        match self.camera {
            CameraModel::Pinhole => {
                if self.k_coefficients > 3 {
                    flags |= calib3d::CALIB_RATIONAL_MODEL;
                }
                if self.zero_tangent {
                    flags |= calib3d::CALIB_ZERO_TANGENT_DIST;
                }
            }
            CameraModel::Fisheye => {
                flags |=
                    calib3d::Fisheye_CALIB_RECOMPUTE_EXTRINSIC | calib3d::Fisheye_CALIB_FIX_SKEW;
            }
        }
        flags
    }

    /// Calibrates one eye alone.
    pub(super) fn calibrate_eye(
        &self,
        object: &Vector<Vector<Point3f>>,
        image: &Vector<Vector<Point2f>>,
        size: Size,
        criteria: TermCriteria,
    ) -> Result<EyeFit, CalibrationError> {
        let (mut k, mut d) = (Mat::default(), Mat::default());
        let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
        let rms = match self.camera {
            CameraModel::Pinhole => {
                // The rational model from nothing wanders off (its numerator and denominator
                // trade); it starts from the plumb-bob fit.
                let mut flags = self.flags();
                if self.k_coefficients > 3 {
                    let start = Self {
                        k_coefficients: 3,
                        ..*self
                    };
                    let fit = start.calibrate_eye(object, image, size, criteria)?;
                    (k, d) = (fit.k, fit.d);
                    flags |= calib3d::CALIB_USE_INTRINSIC_GUESS;
                }
                calib3d::calibrate_camera(
                    object, image, size, &mut k, &mut d, &mut rvecs, &mut tvecs, flags, criteria,
                )?
            }
            CameraModel::Fisheye => calib3d::calibrate(
                object,
                image,
                size,
                &mut k,
                &mut d,
                &mut rvecs,
                &mut tvecs,
                self.flags(),
                criteria,
            )?,
        };
        Ok(EyeFit {
            k,
            d,
            rms_px: rms,
            rvecs,
            tvecs,
        })
    }

    /// Calibrates the pair from each eye's start: both eyes' intrinsics refined, and the right
    /// eye's pose (`R`, `T`); the reprojection error, RMS px.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn calibrate_pair(
        &self,
        object: &Vector<Vector<Point3f>>,
        left: &Vector<Vector<Point2f>>,
        right: &Vector<Vector<Point2f>>,
        k: &mut [Mat; 2],
        d: &mut [Mat; 2],
        size: Size,
        criteria: TermCriteria,
    ) -> Result<(Mat, Mat, f64), CalibrationError> {
        let (mut r, mut t) = (Mat::default(), Mat::default());
        let [k1, k2] = k;
        let [d1, d2] = d;
        let rms = match self.camera {
            CameraModel::Pinhole => {
                let (mut e, mut f) = (Mat::default(), Mat::default());
                calib3d::stereo_calibrate(
                    object,
                    left,
                    right,
                    k1,
                    d1,
                    k2,
                    d2,
                    size,
                    &mut r,
                    &mut t,
                    &mut e,
                    &mut f,
                    calib3d::CALIB_USE_INTRINSIC_GUESS | self.flags(),
                    criteria,
                )?
            }
            CameraModel::Fisheye => calib3d::fisheye_stereo_calibrate(
                object,
                left,
                right,
                k1,
                d1,
                k2,
                d2,
                size,
                &mut r,
                &mut t,
                calib3d::Fisheye_CALIB_USE_INTRINSIC_GUESS | self.flags(),
                criteria,
            )?,
        };
        Ok((r, t, rms))
    }

    /// Rectifies the calibrated pair (zero disparity at infinity; the pinhole cropped to valid
    /// pixels; the fisheye given the eyes' mean focal length about the image's centre, as
    /// OpenCV's fisheye rectification shrinks it to take in the whole field): each eye's
    /// rectifying rotation and projection, left then right.
    pub(super) fn rectify(
        &self,
        k: &[Mat; 2],
        d: &[Mat; 2],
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
        match self.camera {
            CameraModel::Pinhole => calib3d::stereo_rectify(
                &k[0],
                &d[0],
                &k[1],
                &d[1],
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
            )?,
            CameraModel::Fisheye => calib3d::fisheye_stereo_rectify(
                &k[0],
                &d[0],
                &k[1],
                &d[1],
                size,
                r,
                t,
                &mut r1,
                &mut r2,
                &mut p1,
                &mut p2,
                &mut q,
                calib3d::Fisheye_CALIB_ZERO_DISPARITY,
                size,
                0.0,
                1.0,
            )?,
        }
        if self.camera == CameraModel::Fisheye {
            let focal = |k: &Mat| -> Result<f64, CalibrationError> {
                Ok((*k.at_2d::<f64>(0, 0)? + *k.at_2d::<f64>(1, 1)?) / 2.0)
            };
            let f = (focal(&k[0])? + focal(&k[1])?) / 2.0;
            let (cx, cy) = (f64::from(size.width) / 2.0, f64::from(size.height) / 2.0);
            // The right eye's x offset, −f·B, at the new focal length.
            let tx = *p2.at_2d::<f64>(0, 3)? / *p2.at_2d::<f64>(0, 0)? * f;
            let projection = |tx: f64| -> Result<Mat, CalibrationError> {
                let values = [f, 0.0, cx, tx, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
                Ok(Mat::new_rows_cols_with_data(3, 4, &values)?.try_clone()?)
            };
            p1 = projection(0.0)?;
            p2 = projection(tx)?;
        }
        Ok([(r1, p1), (r2, p2)])
    }

    /// The board's pose in an eye (rvec, tvec) from its corners there.
    pub(super) fn pose(
        &self,
        object: &Vector<Point3f>,
        image: &Vector<Point2f>,
        k: &Mat,
        d: &Mat,
    ) -> Result<(Mat, Mat), CalibrationError> {
        let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
        match self.camera {
            CameraModel::Pinhole => {
                calib3d::solve_pnp(
                    object,
                    image,
                    k,
                    d,
                    &mut rvec,
                    &mut tvec,
                    false,
                    calib3d::SOLVEPNP_ITERATIVE,
                )?;
            }
            CameraModel::Fisheye => {
                // Undistorted to the normalised plane, then a pinhole of unit focal length.
                let mut normalised: Vector<Point2f> = Vector::new();
                let criteria = TermCriteria::new(
                    opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
                    100,
                    1e-12,
                )?;
                calib3d::fisheye_undistort_points(
                    image,
                    &mut normalised,
                    k,
                    d,
                    &opencv::core::no_array(),
                    &opencv::core::no_array(),
                    criteria,
                )?;
                let unit = Mat::eye(3, 3, opencv::core::CV_64F)?.to_mat()?;
                calib3d::solve_pnp(
                    object,
                    &normalised,
                    &unit,
                    &opencv::core::no_array(),
                    &mut rvec,
                    &mut tvec,
                    false,
                    calib3d::SOLVEPNP_ITERATIVE,
                )?;
            }
        }
        Ok((rvec, tvec))
    }

    /// Where the board's corners land in an eye with the board at (rvec, tvec).
    pub(super) fn project(
        &self,
        object: &Vector<Point3f>,
        rvec: &Mat,
        tvec: &Mat,
        k: &Mat,
        d: &Mat,
    ) -> Result<Vector<Point2f>, CalibrationError> {
        let mut image: Vector<Point2f> = Vector::new();
        match self.camera {
            CameraModel::Pinhole => {
                calib3d::project_points_def(object, rvec, tvec, k, d, &mut image)?
            }
            CameraModel::Fisheye => {
                calib3d::fisheye_project_points_vec_def(object, &mut image, rvec, tvec, k, d)?
            }
        }
        Ok(image)
    }
}

/// One eye calibrated alone: its camera matrix and distortion, the reprojection error (RMS px)
/// and the board's pose in each view.
pub(super) struct EyeFit {
    pub k: Mat,
    pub d: Mat,
    pub rms_px: f64,
    pub rvecs: Vector<Mat>,
    pub tvecs: Vector<Mat>,
}

impl CameraModel {
    /// Its name on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Pinhole => "pinhole",
            Self::Fisheye => "fisheye",
        }
    }
}
