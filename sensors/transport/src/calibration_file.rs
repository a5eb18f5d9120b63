//! Stereo calibration on disk, in ROS's camera_calibration YAML format so ROS tools
//! (camera_info_manager, camera_calibration) read it: a folder holding `left.yaml` and
//! `right.yaml`, one eye each, with `image_width`, `image_height`, `camera_name`,
//! `camera_matrix` (K), `distortion_model`, `distortion_coefficients` (D),
//! `rectification_matrix` (R) and `projection_matrix` (P), each matrix as `rows`, `cols`,
//! `data` (row-major). The right eye's P carries −fx·B in its fourth column, B the baseline in
//! metres; both P share the rectified frame of the left eye.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::messages::{CameraInfo, Header, RegionOfInterest};

/// File names of the two eyes in a calibration folder.
pub const LEFT_FILE: &str = "left.yaml";
/// File name of the right eye's calibration in a calibration folder.
pub const RIGHT_FILE: &str = "right.yaml";

/// What can go wrong loading or saving a calibration folder.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The file at `path` cannot be read; `message` says why.
    #[error("{path}: cannot read: {message}")]
    Read {
        /// The file.
        path: String,
        /// Why it cannot be read.
        message: String,
    },
    /// The file at `path` is not a valid calibration; `message` says what is wrong.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// The folder or file at `path` cannot be written; `message` says why.
    #[error("{path}: cannot write: {message}")]
    Write {
        /// The folder or file.
        path: String,
        /// Why it cannot be written.
        message: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Matrix {
    fn new(rows: usize, cols: usize, data: &[f64]) -> Self {
        Self {
            rows,
            cols,
            data: data.to_vec(),
        }
    }

    /// The data, checked to be `rows` × `cols` (any count of columns where `cols` is `None`).
    fn checked(&self, field: &str, rows: usize, cols: Option<usize>) -> Result<&[f64], String> {
        let shape_ok = self.rows == rows && cols.is_none_or(|c| self.cols == c);
        if !shape_ok {
            return Err(format!(
                "{field}: {}x{}; expected {rows}x{}",
                self.rows,
                self.cols,
                cols.map_or("N".to_string(), |c| c.to_string())
            ));
        }
        if self.data.len() != self.rows * self.cols {
            return Err(format!(
                "{field}: {} values in data; rows × cols is {}",
                self.data.len(),
                self.rows * self.cols
            ));
        }
        if let Some(v) = self.data.iter().find(|v| !v.is_finite()) {
            return Err(format!("{field}: {v} in data; expected finite numbers"));
        }
        Ok(&self.data)
    }
}

/// One eye's file as ROS writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct EyeFile {
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    camera_name: String,
    camera_matrix: Matrix,
    distortion_model: String,
    distortion_coefficients: Matrix,
    rectification_matrix: Matrix,
    projection_matrix: Matrix,
}

/// Both eyes' calibration, as the CameraInfo messages that carry it.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoCalibration {
    /// The left eye's calibration.
    pub left: CameraInfo,
    /// The right eye's calibration (its `p` carries the baseline).
    pub right: CameraInfo,
}

impl StereoCalibration {
    /// Reads `dir/left.yaml` and `dir/right.yaml`.
    pub fn load(dir: &Path) -> Result<Self, CalibrationError> {
        Ok(Self {
            left: load_eye(&dir.join(LEFT_FILE))?,
            right: load_eye(&dir.join(RIGHT_FILE))?,
        })
    }

    /// Writes both eyes into `dir` (created if missing). Each file is written beside its place
    /// and renamed into it, so a failure leaves no half-written calibration.
    pub fn save(&self, dir: &Path) -> Result<(), CalibrationError> {
        std::fs::create_dir_all(dir).map_err(|e| CalibrationError::Write {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        for (info, name, camera) in [
            (&self.left, LEFT_FILE, "left"),
            (&self.right, RIGHT_FILE, "right"),
        ] {
            let file = EyeFile {
                image_width: info.width,
                image_height: info.height,
                camera_name: camera.to_string(),
                camera_matrix: Matrix::new(3, 3, &info.k),
                distortion_model: info.distortion_model.clone(),
                distortion_coefficients: Matrix::new(1, info.d.len(), &info.d),
                rectification_matrix: Matrix::new(3, 3, &info.r),
                projection_matrix: Matrix::new(3, 4, &info.p),
            };
            let path = dir.join(name);
            let write_error = |message: String| CalibrationError::Write {
                path: path.display().to_string(),
                message,
            };
            let text = serde_norway::to_string(&file).map_err(|e| write_error(e.to_string()))?;
            let partial = PathBuf::from(format!("{}.partial", path.display()));
            std::fs::write(&partial, text)
                .and_then(|()| std::fs::rename(&partial, &path))
                .map_err(|e| {
                    let _ = std::fs::remove_file(&partial);
                    write_error(e.to_string())
                })?;
        }
        Ok(())
    }

    /// The baseline the right eye's projection states, metres.
    pub fn baseline_m(&self) -> f64 {
        -self.right.p[3] / self.right.p[0]
    }
}

fn load_eye(path: &Path) -> Result<CameraInfo, CalibrationError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| CalibrationError::Read {
        path: name.clone(),
        message: e.to_string(),
    })?;
    let format = |message: String| CalibrationError::Format {
        path: name.clone(),
        message,
    };
    let file: EyeFile = serde_norway::from_str(&text).map_err(|e| format(e.to_string()))?;
    if file.image_width == 0 || file.image_height == 0 {
        return Err(format(format!(
            "image_width × image_height is {}x{}; expected a size",
            file.image_width, file.image_height
        )));
    }
    let k = file
        .camera_matrix
        .checked("camera_matrix", 3, Some(3))
        .map_err(format)?;
    let d = file
        .distortion_coefficients
        .checked("distortion_coefficients", 1, None)
        .map_err(format)?;
    let r = file
        .rectification_matrix
        .checked("rectification_matrix", 3, Some(3))
        .map_err(format)?;
    let p = file
        .projection_matrix
        .checked("projection_matrix", 3, Some(4))
        .map_err(format)?;
    let counts: &[usize] = match file.distortion_model.as_str() {
        "plumb_bob" => &[0, 4, 5],
        "rational_polynomial" => &[0, 8],
        "equidistant" => &[0, 4],
        other => {
            return Err(format(format!(
                "distortion_model: {other:?}; expected plumb_bob, rational_polynomial or equidistant"
            )));
        }
    };
    if !counts.contains(&d.len()) {
        return Err(format(format!(
            "distortion_coefficients: {} values; distortion_model {} takes {}",
            d.len(),
            file.distortion_model,
            counts[1..]
                .iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(" or ")
        )));
    }
    if p[0] <= 0.0 || p[5] <= 0.0 {
        return Err(format(
            "projection_matrix: its focal lengths (P[0], P[5]) must be > 0".into(),
        ));
    }
    Ok(CameraInfo {
        header: Header::default(),
        height: file.image_height,
        width: file.image_width,
        distortion_model: file.distortion_model,
        d: d.to_vec(),
        k: k.try_into().expect("3x3"),
        r: r.try_into().expect("3x3"),
        p: p.try_into().expect("3x4"),
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("bumpstop-calib-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn rig() -> StereoCalibration {
        let info = |tx: f64| CameraInfo {
            header: Header::default(),
            height: 480,
            width: 640,
            distortion_model: "plumb_bob".into(),
            d: vec![0.01, -0.02, 0.0, 0.0, 0.0],
            k: [800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                800.0, 0.0, 320.0, tx, 0.0, 800.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        };
        StereoCalibration {
            left: info(0.0),
            right: info(-800.0 * 0.13),
        }
    }

    #[test]
    fn a_saved_calibration_loads_back_and_reads_as_ros_writes_it() {
        let dir = scratch("round-trip");
        rig().save(&dir).unwrap();
        let back = StereoCalibration::load(&dir).unwrap();
        assert_eq!(back, rig());
        assert!((back.baseline_m() - 0.13).abs() < 1e-12);
        let text = std::fs::read_to_string(dir.join(RIGHT_FILE)).unwrap();
        for key in [
            "image_width: 640",
            "camera_name: right",
            "camera_matrix:",
            "distortion_model: plumb_bob",
            "projection_matrix:",
            "rows: 3",
            "cols: 4",
        ] {
            assert!(text.contains(key), "{key} in {text}");
        }
        // A file written by ROS's camera_calibration (its layout and an extra key) loads.
        let ros = "image_width: 640\nimage_height: 480\ncamera_name: narrow_stereo/left\n\
                   camera_matrix:\n  rows: 3\n  cols: 3\n  data: [800, 0, 320, 0, 800, 240, 0, 0, 1]\n\
                   distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n\
                   rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
                   projection_matrix:\n  rows: 3\n  cols: 4\n  data: [800, 0, 320, 0, 0, 800, 240, 0, 0, 0, 1, 0]\n\
                   flip_vertically: false\n";
        std::fs::write(dir.join(LEFT_FILE), ros).unwrap();
        let back = StereoCalibration::load(&dir).unwrap();
        assert_eq!(back.left.k[0], 800.0);
    }

    #[test]
    fn a_broken_file_is_named_with_its_field() {
        let dir = scratch("broken");
        rig().save(&dir).unwrap();
        let left = dir.join(LEFT_FILE);
        let text = std::fs::read_to_string(&left).unwrap();
        let cut = text.find("projection_matrix").unwrap();
        std::fs::write(&left, &text[..cut]).unwrap();
        let e = StereoCalibration::load(&dir).unwrap_err().to_string();
        assert!(
            e.contains("left.yaml") && e.contains("projection_matrix"),
            "{e}"
        );
        std::fs::write(
            &left,
            text.replace("rows: 3\n  cols: 4", "rows: 3\n  cols: 3"),
        )
        .unwrap();
        let e = StereoCalibration::load(&dir).unwrap_err().to_string();
        assert!(e.contains("projection_matrix: 3x3; expected 3x4"), "{e}");
        // A model given the wrong number of coefficients.
        std::fs::write(
            &left,
            text.replace(
                "distortion_model: plumb_bob",
                "distortion_model: equidistant",
            ),
        )
        .unwrap();
        let e = StereoCalibration::load(&dir).unwrap_err().to_string();
        assert!(
            e.contains("left.yaml")
                && e.contains(
                    "distortion_coefficients: 5 values; distortion_model equidistant takes 4"
                ),
            "{e}"
        );
        std::fs::remove_file(dir.join(RIGHT_FILE)).unwrap();
        std::fs::write(&left, &text).unwrap();
        let e = StereoCalibration::load(&dir).unwrap_err().to_string();
        assert!(e.contains("right.yaml: cannot read"), "{e}");
    }
}
