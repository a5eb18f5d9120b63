//! Stereo geometry of the markers: rectification of the marker points from each eye's
//! calibration (`sensor_msgs/CameraInfo`: K, D, R, P — OpenCV's `undistortPoints`, or its
//! fisheye namesake for the `equidistant` model, so only the points are remapped, never the
//! frames), matching left/right tips along the epipolar rows,
//! and the 3D point of each match by the paper's eq. (1)–(2):
//! `Z = f·B/d`, `X = (u − cx)·Z/f`, `Y = (v − cy)·Z/f` with `d = u_left − u_right`, in the left
//! eye's rectified optical frame (x right, y down, z forward), then turned back by the left
//! eye's rectification into its own optical frame.

use bumpstop_transport::messages::CameraInfo;
use opencv::core::{self, Mat, Point2d, Vector};
use opencv::prelude::*;

use super::markers::{Blob, VisionError};

/// One eye's calibration as OpenCV takes it.
#[derive(Debug)]
struct EyeCalibration {
    k: Mat,
    d: Mat,
    r: Mat,
    p: Mat,
    identity: bool,
    fisheye: bool,
}

impl EyeCalibration {
    fn new(info: &CameraInfo) -> Result<Self, VisionError> {
        let k = Mat::new_rows_cols_with_data(3, 3, &info.k)?.try_clone()?;
        let d = if info.d.is_empty() {
            Mat::zeros(1, 5, core::CV_64F)?.to_mat()?
        } else {
            Mat::new_rows_cols_with_data(1, info.d.len() as i32, &info.d)?.try_clone()?
        };
        let r = Mat::new_rows_cols_with_data(3, 3, &info.r)?.try_clone()?;
        let p = Mat::new_rows_cols_with_data(3, 4, &info.p)?.try_clone()?;
        // Already rectified and undistorted (the simulator's eyes): points stay as they are.
        let identity = info.d.iter().all(|&v| v == 0.0)
            && info.r == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
            && info.k[..3] == info.p[..3]
            && info.k[3..6] == info.p[4..7]
            && info.k[6..9] == info.p[8..11];
        Ok(Self {
            k,
            d,
            r,
            p,
            identity,
            fisheye: info.distortion_model == "equidistant",
        })
    }

    fn rectify(&self, blobs: &[Blob]) -> Result<Vec<Blob>, VisionError> {
        if self.identity || blobs.is_empty() {
            return Ok(blobs.to_vec());
        }
        let src: Vector<Point2d> = blobs.iter().map(|b| Point2d::new(b.u, b.v)).collect();
        let mut dst: Vector<Point2d> = Vector::new();
        // Iterated to convergence: a wide lens's strong distortion needs more than the default
        // few steps at the image's edges.
        let criteria =
            core::TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 100, 1e-9)?;
        if self.fisheye {
            opencv::calib3d::fisheye_undistort_points(
                &src, &mut dst, &self.k, &self.d, &self.r, &self.p, criteria,
            )?;
        } else {
            opencv::calib3d::undistort_points_iter(
                &src, &mut dst, &self.k, &self.d, &self.r, &self.p, criteria,
            )?;
        }
        Ok(blobs
            .iter()
            .zip(dst.iter())
            .map(|(b, p)| Blob {
                u: p.x,
                v: p.y,
                ..*b
            })
            .collect())
    }
}

/// A rectified stereo pair's geometry.
#[derive(Debug)]
pub struct StereoRig {
    eyes: [EyeCalibration; 2],
    /// Horizontal focal length of the rectified pair, pixels.
    pub fx: f64,
    /// Vertical focal length of the rectified pair, pixels.
    pub fy: f64,
    /// Principal point's column, pixels.
    pub cx: f64,
    /// Principal point's row, pixels.
    pub cy: f64,
    /// Distance between the eyes' optical centres, m.
    pub baseline_m: f64,
    /// The left eye's rectification R (rectified = R · unrectified), row-major: points are
    /// turned back by its transpose into the left eye's own optical frame, the frame fixed to
    /// the rig (a calibrated pair's rectified frame is turned from it by up to a few degrees).
    left_rectification: [f64; 9],
}

/// A marker seen by both eyes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMarker {
    /// Rectified tips.
    pub left: Blob,
    /// Rectified right tip.
    pub right: Blob,
    /// Left column minus right column, pixels (> 0).
    pub disparity_px: f64,
    /// In the left eye's optical frame (x right, y down, z forward), metres.
    pub position_m: [f64; 3],
}

/// How far apart the rows of a left and a right tip may be, pixels.
pub const ROW_TOLERANCE_PX: f64 = 1.5;

impl StereoRig {
    /// From both eyes' camera info; the right eye's P holds −fx·B.
    pub fn new(left: &CameraInfo, right: &CameraInfo) -> Result<Self, VisionError> {
        let fx = left.p[0];
        let baseline_m = -right.p[3] / right.p[0];
        if !(fx > 0.0 && baseline_m > 0.0 && baseline_m.is_finite()) {
            return Err(VisionError::Calibration(format!(
                "camera info: expected fx > 0 and a right-eye P[3] = -fx*B < 0, got fx {fx}, P[3] {}",
                right.p[3]
            )));
        }
        Ok(Self {
            eyes: [EyeCalibration::new(left)?, EyeCalibration::new(right)?],
            fx,
            fy: left.p[5],
            cx: left.p[2],
            cy: left.p[6],
            baseline_m,
            left_rectification: left.r,
        })
    }

    /// Rectifies both eyes' tips, matches them along the rows and triangulates each match.
    /// A tip matches the right-eye tip with positive disparity nearest its row (within
    /// [`ROW_TOLERANCE_PX`], areas within a factor 1.6), each tip used once.
    pub fn triangulate(
        &self,
        left: &[Blob],
        right: &[Blob],
    ) -> Result<Vec<StereoMarker>, VisionError> {
        let left = self.eyes[0].rectify(left)?;
        let right = self.eyes[1].rectify(right)?;
        let mut candidates = Vec::new();
        for (i, l) in left.iter().enumerate() {
            for (j, r) in right.iter().enumerate() {
                let dv = (l.v - r.v).abs();
                let d = l.u - r.u;
                let ratio = l.area.max(r.area) as f64 / l.area.min(r.area).max(1) as f64;
                if dv <= ROW_TOLERANCE_PX && d > 0.0 && ratio <= 1.6 {
                    candidates.push((dv, i, j));
                }
            }
        }
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut used_l, mut used_r) = (vec![false; left.len()], vec![false; right.len()]);
        let mut out = Vec::new();
        for (_, i, j) in candidates {
            if used_l[i] || used_r[j] {
                continue;
            }
            used_l[i] = true;
            used_r[j] = true;
            let (l, r) = (left[i], right[j]);
            let d = l.u - r.u;
            let z = self.fx * self.baseline_m / d;
            let v = (l.v + r.v) / 2.0;
            let rectified = [
                (l.u - self.cx) * z / self.fx,
                (v - self.cy) * z / self.fy,
                z,
            ];
            let m = &self.left_rectification;
            let position_m = std::array::from_fn(|c| {
                m[c] * rectified[0] + m[3 + c] * rectified[1] + m[6 + c] * rectified[2]
            });
            out.push(StereoMarker {
                left: l,
                right: r,
                disparity_px: d,
                position_m,
            });
        }
        out.sort_by(|a, b| a.position_m[2].total_cmp(&b.position_m[2]));
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_transport::messages::{Header, RegionOfInterest};
    use opencv::core::Point3d;

    /// One eye `x` m right of the left one, unrectified lens `model` with `d`, rectified to
    /// its own pinhole of the same K.
    fn eye(model: &str, d: &[f64], x: f64) -> CameraInfo {
        let (f, cx, cy) = (300.0, 376.0, 240.0);
        CameraInfo {
            header: Header::default(),
            height: 480,
            width: 752,
            distortion_model: model.into(),
            d: d.to_vec(),
            k: [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [f, 0.0, cx, -f * x, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        }
    }

    /// Where OpenCV's own lens model puts `point` (left eye's frame) in the eye at `x`.
    fn seen(info: &CameraInfo, x: f64, point: [f64; 3]) -> Blob {
        let object: Vector<Point3d> = [Point3d::new(point[0] - x, point[1], point[2])]
            .into_iter()
            .collect();
        let zero = Mat::zeros(3, 1, core::CV_64F).unwrap().to_mat().unwrap();
        let k = Mat::new_rows_cols_with_data(3, 3, &info.k)
            .unwrap()
            .try_clone()
            .unwrap();
        let d = Mat::new_rows_cols_with_data(1, info.d.len() as i32, &info.d)
            .unwrap()
            .try_clone()
            .unwrap();
        let mut image: Vector<Point2d> = Vector::new();
        if info.distortion_model == "equidistant" {
            opencv::calib3d::fisheye_project_points_vec_def(
                &object, &mut image, &zero, &zero, &k, &d,
            )
            .unwrap();
        } else {
            opencv::calib3d::project_points_def(&object, &zero, &zero, &k, &d, &mut image).unwrap();
        }
        let p = image.get(0).unwrap();
        Blob {
            u: p.x,
            v: p.y,
            area: 50,
            bbox: [0; 4],
        }
    }

    #[test]
    fn a_point_seen_through_a_strong_lens_or_a_fisheye_triangulates_where_it_is() {
        let baseline = 0.11;
        for (model, d) in [
            ("plumb_bob", vec![-0.28, 0.074, 2e-4, -1e-4, -0.005]),
            (
                "rational_polynomial",
                vec![2.5, 0.5, 1e-4, 1e-4, 0.02, 2.9, 1.2, 0.1],
            ),
            ("equidistant", vec![0.01, -0.005, 0.001, 0.0]),
        ] {
            let (left, right) = (eye(model, &d, 0.0), eye(model, &d, baseline));
            let rig = StereoRig::new(&left, &right).unwrap();
            // Near the image's corner, where the distortion is strongest.
            for point in [[0.2, -0.1, 2.0], [1.6, 0.9, 2.0]] {
                let found = rig
                    .triangulate(&[seen(&left, 0.0, point)], &[seen(&right, baseline, point)])
                    .unwrap();
                assert_eq!(found.len(), 1, "{model} at {point:?}");
                for (got, want) in found[0].position_m.iter().zip(point) {
                    assert!(
                        (got - want).abs() < 1e-4,
                        "{model}: {:?} against {point:?}",
                        found[0].position_m
                    );
                }
            }
        }
    }
}
