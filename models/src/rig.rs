//! The roof-mounted stereo camera and IMU (paper §4.1): 8 mm lens, 640×480 per eye, 130 mm
//! baseline, level, at mid-wheelbase; the IMU at the centre of the camera's pitch axis.

use serde::{Deserialize, Serialize};

use crate::{ModelError, VehicleParams};

/// Stereo camera parameters as a scenario's `[camera]` table gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraRig {
    pub focal_mm: f64,
    /// Sensor width × height (1/4″: 3.6 × 2.7 mm).
    pub sensor_mm: [f64; 2],
    /// Image width × height of each eye, pixels.
    pub resolution: [u32; 2],
    pub baseline_m: f64,
    /// Height of the optical centres above the (flat) road at rest.
    pub height_m: f64,
}

impl Default for CameraRig {
    fn default() -> Self {
        Self {
            focal_mm: 8.0,
            sensor_mm: [3.6, 2.7],
            resolution: [640, 480],
            baseline_m: 0.13,
            height_m: 1.45,
        }
    }
}

/// Where the rig sits on the body, relative to the centre of gravity (vehicle frame, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigMount {
    pub x_m: f64,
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

    pub fn validate(&self, origin: &str, vehicle: &VehicleParams) -> Result<(), ModelError> {
        let checks = [
            ("camera.focal_mm", self.focal_mm),
            ("camera.sensor_mm[0]", self.sensor_mm[0]),
            ("camera.sensor_mm[1]", self.sensor_mm[1]),
            ("camera.baseline_m", self.baseline_m),
        ];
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_rig_has_the_design_focal_length_and_field_of_view() {
        let rig = CameraRig::default();
        let [fx, fy] = rig.focal_px();
        assert!((fx - 1422.2).abs() < 0.1 && (fy - 1422.2).abs() < 0.1);
        let [h, v] = rig.field_of_view_rad().map(f64::to_degrees);
        assert!((h - 25.4).abs() < 0.1 && (v - 19.2).abs() < 0.1, "{h} {v}");
    }
}
