//! The roof-mounted stereo camera and IMU (paper §4.1): 8 mm lens, 640×480 per eye, 130 mm
//! baseline, level, at mid-wheelbase; the IMU at the centre of the camera's pitch axis.

use serde::{Deserialize, Serialize};

use crate::{ModelError, VehicleParams};

/// Stereo camera parameters as a scenario's `[camera]` table gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraRig {
    /// Lens focal length, mm.
    pub focal_mm: f64,
    /// Sensor width × height (1/4″: 3.6 × 2.7 mm).
    pub sensor_mm: [f64; 2],
    /// Image width × height of each eye, pixels.
    pub resolution: [u32; 2],
    /// Distance between the two eyes' optical centres, m.
    pub baseline_m: f64,
    /// Height of the optical centres above the (flat) road at rest.
    pub height_m: f64,
    /// `rendered` (default): both eyes render images. `projected`: each eye publishes the cone
    /// tips' pixel positions instead, projected from the true camera pose through the same
    /// camera model, with `projected_noise_px` (u, v) of Gaussian noise — minutes of road
    /// without rendering.
    pub mode: CameraMode,
    /// Standard deviation of the Gaussian pixel noise (u, v) in `projected` mode, px.
    pub projected_noise_px: [f64; 2],
    /// The stereo camera turned against the IMU (and the body), pitch (nose up) and roll (left
    /// side up), degrees: a camera not squared to its bracket. Default level, `[0, 0]`.
    pub tilt_deg: [f64; 2],
}

/// How the cameras produce their frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CameraMode {
    /// Both eyes render images.
    #[default]
    Rendered,
    /// Each eye publishes the cone tips' projected pixel positions instead of images.
    Projected,
}

impl Default for CameraRig {
    fn default() -> Self {
        Self {
            focal_mm: 8.0,
            sensor_mm: [3.6, 2.7],
            resolution: [640, 480],
            baseline_m: 0.13,
            height_m: 1.45,
            mode: CameraMode::Rendered,
            projected_noise_px: PROJECTED_NOISE_PX,
            tilt_deg: [0.0, 0.0],
        }
    }
}

/// Pixel noise of a projected tip (u, v): the spread of rendered tip centroids about the
/// projection of the same cone point, as `bumpstop bench projection` measures it on the 10 km/h
/// bump (rows quantise the tip's bottom edge, columns hardly matter on a symmetric silhouette;
/// the measurement: docs/results/2026-12-22-constants.md#projected-pixel-noise).
pub const PROJECTED_NOISE_PX: [f64; 2] = [0.026, 0.168];

/// Where the rig sits on the body, relative to the centre of gravity (vehicle frame, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigMount {
    /// Forward position relative to the centre of gravity, m.
    pub x_m: f64,
    /// Height of the optical centres above the centre of gravity, m.
    pub z_m: f64,
}

impl CameraRig {
    /// Focal length in pixels along x and y: f·resolution/sensor size (8 mm, 3.6 mm, 640 px → 1422 px).
    pub fn focal_px(&self) -> [f64; 2] {
        [
            self.focal_mm / self.sensor_mm[0] * self.resolution[0] as f64,
            self.focal_mm / self.sensor_mm[1] * self.resolution[1] as f64,
        ]
    }

    /// The camera's axes in the body frame (x forward, y left, z up) as [`Self::tilt_deg`]
    /// turns them: body ← camera rig.
    pub fn tilt(&self) -> nalgebra::Rotation3<f64> {
        let [pitch, roll] = self.tilt_deg.map(f64::to_radians);
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), roll)
            * nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), -pitch)
    }

    /// Full horizontal and vertical fields of view, radians.
    pub fn field_of_view_rad(&self) -> [f64; 2] {
        [0, 1].map(|i| 2.0 * (self.sensor_mm[i] / 2.0 / self.focal_mm).atan())
    }

    /// Mid-wheelbase, on the centreline, `height_m` above the road.
    pub fn mount(&self, vehicle: &VehicleParams) -> RigMount {
        RigMount {
            x_m: (vehicle.cg_to_front_axle_m - vehicle.cg_to_rear_axle_m()) / 2.0,
            z_m: self.height_m - vehicle.cg_height_m,
        }
    }

    /// Checks the rig's values; the camera must sit above the car's centre of gravity.
    pub fn validate(&self, origin: &str, vehicle: &VehicleParams) -> Result<(), ModelError> {
        let checks = [
            ("camera.focal_mm", self.focal_mm),
            ("camera.sensor_mm[0]", self.sensor_mm[0]),
            ("camera.sensor_mm[1]", self.sensor_mm[1]),
            ("camera.baseline_m", self.baseline_m),
        ];
        if !self
            .projected_noise_px
            .iter()
            .all(|n| n.is_finite() && *n >= 0.0)
        {
            return Err(ModelError::invalid(
                origin,
                "camera.projected_noise_px",
                format!(
                    "expected [u, v] pixels >= 0, got {:?}",
                    self.projected_noise_px
                ),
            ));
        }
        if !self
            .tilt_deg
            .iter()
            .all(|a| a.is_finite() && a.abs() <= 10.0)
        {
            return Err(ModelError::invalid(
                origin,
                "camera.tilt_deg",
                format!(
                    "expected [pitch, roll] degrees within ±10, got {:?}",
                    self.tilt_deg
                ),
            ));
        }
        for (key, v) in checks {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::invalid(
                    origin,
                    key,
                    format!("expected a number > 0, got {v}"),
                ));
            }
        }
        if self.resolution.iter().any(|&r| r == 0 || r > 8192) {
            return Err(ModelError::invalid(
                origin,
                "camera.resolution",
                format!(
                    "expected [width, height] in 1..=8192 pixels, got {:?}",
                    self.resolution
                ),
            ));
        }
        if self.height_m.is_nan() || self.height_m <= vehicle.cg_height_m {
            return Err(ModelError::invalid(
                origin,
                "camera.height_m",
                format!(
                    "expected a roof height above cg_height_m ({}), got {}",
                    vehicle.cg_height_m, self.height_m
                ),
            ));
        }
        Ok(())
    }
}

/// One eye of the stereo pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Eye {
    /// The left eye.
    Left,
    /// The right eye.
    Right,
}

impl Eye {
    /// 0 for the left eye, 1 for the right: the order of per-eye pairs.
    pub fn index(self) -> usize {
        match self {
            Eye::Left => 0,
            Eye::Right => 1,
        }
    }
}

/// Calibration of one eye as ROS's `sensor_msgs/CameraInfo` carries it (plumb_bob, no
/// distortion, rectified): K, D, R and P row-major; P of the right eye holds −fx·B. Pixel
/// coordinates are those of ROS/OpenCV: the centre of the top-left pixel is (0, 0), so the
/// principal point of MuJoCo's centred camera is ((w − 1)/2, (h − 1)/2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraInfo {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Distortion model name: `plumb_bob`.
    pub distortion_model: &'static str,
    /// Distortion coefficients (all zero).
    pub d: [f64; 5],
    /// Intrinsic matrix K, 3 × 3 row-major, pixels.
    pub k: [f64; 9],
    /// Rectification rotation R, 3 × 3 row-major (identity).
    pub r: [f64; 9],
    /// Projection matrix P, 3 × 4 row-major; the right eye's holds −fx·B (pixels × m).
    pub p: [f64; 12],
}

impl CameraInfo {
    /// Pixel (u, v) of a point (x right, y down, z forward: the optical frame), or `None` behind.
    pub fn project(&self, optical: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = optical;
        if z <= 0.0 {
            return None;
        }
        let p = &self.p;
        // P·[x y z 1]ᵀ in the left eye's frame; for the right eye the point must be given in the
        // left frame, so the baseline term shifts it.
        let w = p[8] * x + p[9] * y + p[10] * z + p[11];
        Some([
            (p[0] * x + p[1] * y + p[2] * z + p[3]) / w,
            (p[4] * x + p[5] * y + p[6] * z + p[7]) / w,
        ])
    }
}

impl CameraRig {
    /// The calibration of `eye`: no distortion, principal point at the image centre.
    pub fn camera_info(&self, eye: Eye) -> CameraInfo {
        let [fx, fy] = self.focal_px();
        let [w, h] = self.resolution;
        let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
        let tx = match eye {
            Eye::Left => 0.0,
            Eye::Right => -fx * self.baseline_m,
        };
        CameraInfo {
            width: w,
            height: h,
            distortion_model: "plumb_bob",
            d: [0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, tx, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_eye_projection_is_shifted_by_the_disparity() {
        let rig = CameraRig::default();
        let (l, r) = (rig.camera_info(Eye::Left), rig.camera_info(Eye::Right));
        let p = [0.4, -0.2, 10.0];
        let (ul, ur) = (l.project(p).unwrap(), r.project(p).unwrap());
        // Disparity f·B/Z = 1422.2·0.13/10 ≈ 18.5 px, rows equal (rectified).
        assert!(((ul[0] - ur[0]) - rig.focal_px()[0] * 0.13 / 10.0).abs() < 1e-9);
        assert_eq!(ul[1], ur[1]);
        assert_eq!(l.project([0.0, 0.0, -1.0]), None);
    }

    #[test]
    fn paper_rig_has_the_design_focal_length_and_field_of_view() {
        let rig = CameraRig::default();
        let [fx, fy] = rig.focal_px();
        assert!((fx - 1422.2).abs() < 0.1 && (fy - 1422.2).abs() < 0.1);
        let [h, v] = rig.field_of_view_rad().map(f64::to_degrees);
        assert!((h - 25.4).abs() < 0.1 && (v - 19.2).abs() < 0.1, "{h} {v}");
    }
}
