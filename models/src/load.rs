//! Loads the car carries: a passenger, luggage — point masses added to the body. A load is not
//! a fault, yet it changes the body modes as a weak spring does (more mass on the same springs),
//! so a diagnosis must not mistake one for the other.
//!
//! A load at (x behind the front axle, y left of the centreline) adds its mass to the body, moves
//! the centre of gravity along x, and adds to the pitch inertia (parallel axes about the new CG)
//! and to the roll inertia (m·y² about the centreline). The CG stays on the centreline: the 7-DOF
//! model is left–right symmetric in its mass (a passenger of 80 kg at 0.37 m would move a 1 500 kg
//! body's CG by 1.9 cm sideways; that static lean is left out). The load sits at the CG's height.

use serde::{Deserialize, Serialize};

use crate::{ModelError, VehicleParams};

/// Heaviest load accepted: a car's payload.
pub const MAX_LOAD_KG: f64 = 1000.0;

/// A point mass on the body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Load {
    /// Mass of the load, kg; in (0, [`MAX_LOAD_KG`]].
    pub mass_kg: f64,
    /// Where it sits: behind the front axle (the rear axle is at the wheelbase; a boot is beyond
    /// it) and left of the centreline.
    pub x_m: f64,
    /// Lateral position, m left of the centreline; 0 when absent.
    #[serde(default)]
    pub y_m: f64,
    /// When it is put on board, s from the drive's start (a passenger getting in); 0, the
    /// default: on board from the start.
    #[serde(default)]
    pub start_s: f64,
}

impl Load {
    /// Checks a load against the car; `key` names it in messages (`loads[0]`).
    pub fn validate(
        &self,
        vehicle: &VehicleParams,
        origin: &str,
        key: &str,
    ) -> Result<(), ModelError> {
        let bad =
            |field: &str, m: String| ModelError::invalid(origin, &format!("{key}.{field}"), m);
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0 && self.mass_kg <= MAX_LOAD_KG) {
            return Err(bad(
                "mass_kg",
                format!(
                    "expected a mass in (0, {MAX_LOAD_KG}] kg, got {}",
                    self.mass_kg
                ),
            ));
        }
        let ([front, rear], [_, half]) = body_extent(vehicle);
        if !(self.x_m.is_finite() && (front..=rear).contains(&self.x_m)) {
            return Err(bad(
                "x_m",
                format!(
                    "expected a position on the body, {front}…{rear} m behind the front axle, got {}",
                    self.x_m
                ),
            ));
        }
        if !(self.start_s.is_finite() && self.start_s >= 0.0) {
            return Err(bad(
                "start_s",
                format!("expected a time ≥ 0 s, got {}", self.start_s),
            ));
        }
        if !(self.y_m.is_finite() && self.y_m.abs() <= half) {
            return Err(bad(
                "y_m",
                format!(
                    "expected a lateral position within ±{half} m, got {}",
                    self.y_m
                ),
            ));
        }
        Ok(())
    }
}

/// Where on the body a load may sit: `[front, rear]` behind the front axle (from 1 m ahead of it
/// to 1.5 m behind the rear one) and `[right, left]` of the centreline (the track's half and
/// 0.3 m more).
pub fn body_extent(vehicle: &VehicleParams) -> ([f64; 2], [f64; 2]) {
    let half = vehicle.track_m / 2.0 + 0.3;
    ([-1.0, vehicle.wheelbase_m + 1.5], [-half, half])
}

/// What a load put on board during the drive adds to the body's mass matrix (z, pitch, roll
/// about the centre of gravity of `vehicle`, the car it joins): m·ℓ·ℓᵀ for its lever
/// ℓ = (1, −x, 0), x forward of that centre, and m·y² of roll inertia — as [`loaded`] puts a
/// load on board from the start, the centre of gravity staying on the centreline.
pub fn mass_matrix(load: &Load, vehicle: &VehicleParams) -> nalgebra::Matrix3<f64> {
    let lever = nalgebra::Vector3::new(1.0, -(vehicle.cg_to_front_axle_m - load.x_m), 0.0);
    let mut m = load.mass_kg * lever * lever.transpose();
    m[(2, 2)] += load.mass_kg * load.y_m.powi(2);
    m
}

/// The car with `loads` on board.
pub fn loaded(vehicle: &VehicleParams, loads: &[Load]) -> VehicleParams {
    let mut v = vehicle.clone();
    for l in loads {
        let (m0, a0) = (v.body_mass_kg, v.cg_to_front_axle_m);
        let m = m0 + l.mass_kg;
        let a = (m0 * a0 + l.mass_kg * l.x_m) / m;
        v.pitch_inertia_kg_m2 += m0 * (a0 - a).powi(2) + l.mass_kg * (l.x_m - a).powi(2);
        v.roll_inertia_kg_m2 += l.mass_kg * l.y_m.powi(2);
        v.body_mass_kg = m;
        v.cg_to_front_axle_m = a;
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_load_moves_the_mass_centre_and_adds_inertia_about_it() {
        let v = VehicleParams::preset("default").unwrap();
        let boot = Load {
            mass_kg: 100.0,
            x_m: v.wheelbase_m + 0.6,
            y_m: 0.0,
            start_s: 0.0,
        };
        let seat = Load {
            mass_kg: 80.0,
            x_m: 1.2,
            y_m: -0.37,
            start_s: 0.0,
        };
        let l = loaded(&v, &[boot, seat]);
        assert_eq!(l.body_mass_kg, v.body_mass_kg + 180.0);
        // First moments about the front axle add up.
        let moment = v.body_mass_kg * v.cg_to_front_axle_m + 100.0 * boot.x_m + 80.0 * 1.2;
        assert!((l.body_mass_kg * l.cg_to_front_axle_m - moment).abs() < 1e-9);
        // Second moments about the front axle add up too (parallel axes).
        let about_axle = |i: f64, m: f64, a: f64| i + m * a * a;
        let before = about_axle(v.pitch_inertia_kg_m2, v.body_mass_kg, v.cg_to_front_axle_m)
            + 100.0 * boot.x_m.powi(2)
            + 80.0 * 1.2f64.powi(2);
        let after = about_axle(l.pitch_inertia_kg_m2, l.body_mass_kg, l.cg_to_front_axle_m);
        assert!((before - after).abs() < 1e-6 * before);
        assert!(
            (l.roll_inertia_kg_m2 - v.roll_inertia_kg_m2 - 80.0 * 0.37f64.powi(2)).abs() < 1e-9
        );
        // Nothing else changes.
        assert_eq!(l.spring_rear_n_per_m, v.spring_rear_n_per_m);
        assert_eq!(l.wheelbase_m, v.wheelbase_m);
    }

    #[test]
    fn a_load_off_the_body_is_refused_naming_its_key() {
        let v = VehicleParams::preset("default").unwrap();
        let cases = [
            (
                Load {
                    mass_kg: 0.0,
                    x_m: 1.0,
                    y_m: 0.0,
                    start_s: 0.0,
                },
                "loads[0].mass_kg",
            ),
            (
                Load {
                    mass_kg: 80.0,
                    x_m: 9.0,
                    y_m: 0.0,
                    start_s: 0.0,
                },
                "loads[0].x_m",
            ),
            (
                Load {
                    mass_kg: 80.0,
                    x_m: 1.0,
                    y_m: f64::NAN,
                    start_s: 0.0,
                },
                "loads[0].y_m",
            ),
        ];
        for (load, key) in cases {
            let e = load
                .validate(&v, "s.toml", "loads[0]")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{e}");
        }
    }
}
