//! Vehicle parameters of the 7-DOF full car (paper Table 1 plus DESIGN.md's assumptions), the
//! embedded presets, and the per-corner view that faults act on.
//!
//! Frame: x forward, y left, z up, origin at the centre of gravity. Pitch θ is a right-handed
//! rotation about +y (nose down positive), roll φ about +x (left side up positive), so a corner at
//! (x, y) moves vertically by z − x·θ + y·φ for small angles.

use serde::{Deserialize, Serialize};

use crate::{ModelError, config};

/// Standard gravity, m/s².
pub const GRAVITY_M_PER_S2: f64 = 9.81;

/// The four corners, in the order used by every array in bumpstop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Corner {
    /// Front left.
    FL,
    /// Front right.
    FR,
    /// Rear left.
    RL,
    /// Rear right.
    RR,
}

impl Corner {
    /// All four corners in array order: FL, FR, RL, RR.
    pub const ALL: [Corner; 4] = [Corner::FL, Corner::FR, Corner::RL, Corner::RR];

    /// Position of this corner in every per-corner array (0–3).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Whether the corner is on the front axle.
    pub fn is_front(self) -> bool {
        matches!(self, Corner::FL | Corner::FR)
    }

    /// Whether the corner is on the left side (+y).
    pub fn is_left(self) -> bool {
        matches!(self, Corner::FL | Corner::RL)
    }

    /// The short upper-case name: `FL`, `FR`, `RL` or `RR`.
    pub fn name(self) -> &'static str {
        ["FL", "FR", "RL", "RR"][self.index()]
    }

    /// The corner with this name, ignoring case; `None` if there is none.
    pub fn parse(text: &str) -> Option<Corner> {
        Corner::ALL
            .into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(text))
    }
}

impl std::fmt::Display for Corner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Parameters of the healthy vehicle. Every field can be overridden in a scenario's `[vehicle]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Sprung (body) mass, kg.
    pub body_mass_kg: f64,
    /// Body moment of inertia about the y axis (pitch), kg·m².
    pub pitch_inertia_kg_m2: f64,
    /// Body moment of inertia about the x axis (roll), kg·m².
    pub roll_inertia_kg_m2: f64,
    /// Distance from the front to the rear axle, m.
    pub wheelbase_m: f64,
    /// Distance between the left and right wheels, m; the corners sit at y = ±track/2.
    pub track_m: f64,
    /// Distance from the centre of gravity forward to the front axle, m; less than the wheelbase.
    pub cg_to_front_axle_m: f64,
    /// Height of the centre of gravity above the ground, m; scene geometry only (not 7-DOF).
    pub cg_height_m: f64,
    /// Suspension spring stiffness of each front corner, N/m.
    pub spring_front_n_per_m: f64,
    /// Suspension spring stiffness of each rear corner, N/m.
    pub spring_rear_n_per_m: f64,
    /// Damping coefficient of each front corner, N·s/m.
    pub damper_front_n_s_per_m: f64,
    /// Damping coefficient of each rear corner, N·s/m.
    pub damper_rear_n_s_per_m: f64,
    /// Unsprung mass of each front wheel, kg.
    pub unsprung_front_kg: f64,
    /// Unsprung mass of each rear wheel, kg.
    pub unsprung_rear_kg: f64,
    /// Vertical stiffness of each tire, N/m.
    pub tire_stiffness_n_per_m: f64,
    /// Unloaded tire radius, m; must be less than `cg_height_m`.
    pub tire_radius_m: f64,
    /// Nominal tire pressure, kPa; a tire fault in kPa scales tire stiffness by pressure / this.
    pub tire_pressure_nominal_kpa: f64,
}

/// Partial parameters: the keys a scenario's `[vehicle]` table may override.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleOverrides {
    /// Overrides [`VehicleParams::body_mass_kg`], kg.
    pub body_mass_kg: Option<f64>,
    /// Overrides [`VehicleParams::pitch_inertia_kg_m2`], kg·m².
    pub pitch_inertia_kg_m2: Option<f64>,
    /// Overrides [`VehicleParams::roll_inertia_kg_m2`], kg·m².
    pub roll_inertia_kg_m2: Option<f64>,
    /// Overrides [`VehicleParams::wheelbase_m`], m.
    pub wheelbase_m: Option<f64>,
    /// Overrides [`VehicleParams::track_m`], m.
    pub track_m: Option<f64>,
    /// Overrides [`VehicleParams::cg_to_front_axle_m`], m.
    pub cg_to_front_axle_m: Option<f64>,
    /// Overrides [`VehicleParams::cg_height_m`], m.
    pub cg_height_m: Option<f64>,
    /// Overrides [`VehicleParams::spring_front_n_per_m`], N/m.
    pub spring_front_n_per_m: Option<f64>,
    /// Overrides [`VehicleParams::spring_rear_n_per_m`], N/m.
    pub spring_rear_n_per_m: Option<f64>,
    /// Overrides [`VehicleParams::damper_front_n_s_per_m`], N·s/m.
    pub damper_front_n_s_per_m: Option<f64>,
    /// Overrides [`VehicleParams::damper_rear_n_s_per_m`], N·s/m.
    pub damper_rear_n_s_per_m: Option<f64>,
    /// Overrides [`VehicleParams::unsprung_front_kg`], kg.
    pub unsprung_front_kg: Option<f64>,
    /// Overrides [`VehicleParams::unsprung_rear_kg`], kg.
    pub unsprung_rear_kg: Option<f64>,
    /// Overrides [`VehicleParams::tire_stiffness_n_per_m`], N/m.
    pub tire_stiffness_n_per_m: Option<f64>,
    /// Overrides [`VehicleParams::tire_radius_m`], m.
    pub tire_radius_m: Option<f64>,
    /// Overrides [`VehicleParams::tire_pressure_nominal_kpa`], kPa.
    pub tire_pressure_nominal_kpa: Option<f64>,
}

/// Presets shipped inside the binary, by name.
const PRESETS: [(&str, &str); 2] = [
    ("default", include_str!("../presets/default.toml")),
    (
        "paper-verbatim",
        include_str!("../presets/paper-verbatim.toml"),
    ),
];

/// Mechanical parameters of one corner after faults are applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerParams {
    /// Which corner this is.
    pub corner: Corner,
    /// Position of the suspension mount relative to the centre of gravity.
    pub x_m: f64,
    /// Lateral position of the suspension mount relative to the centre of gravity, m (+ left).
    pub y_m: f64,
    /// Suspension spring stiffness, N/m.
    pub spring_n_per_m: f64,
    /// Damping coefficient, N·s/m.
    pub damper_n_s_per_m: f64,
    /// Unsprung mass of the wheel, kg.
    pub unsprung_kg: f64,
    /// Vertical tire stiffness, N/m.
    pub tire_n_per_m: f64,
}

impl CornerParams {
    /// ∂(corner vertical displacement)/∂(z, θ, φ) under the sign conventions of this module.
    pub fn body_lever(&self) -> [f64; 3] {
        [1.0, -self.x_m, self.y_m]
    }
}

impl VehicleParams {
    /// Names of the embedded presets.
    pub fn preset_names() -> Vec<&'static str> {
        PRESETS.iter().map(|(n, _)| *n).collect()
    }

    /// An embedded preset by name (`default`, `paper-verbatim`).
    pub fn preset(name: &str) -> Result<Self, ModelError> {
        Self::preset_in(name, "vehicle presets")
    }

    /// An embedded preset named in `origin` (a file, or a flag), which error messages cite.
    pub fn preset_in(name: &str, origin: &str) -> Result<Self, ModelError> {
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            ModelError::invalid(
                origin,
                "preset",
                format!(
                    "unknown preset `{name}`, expected one of {}",
                    Self::preset_names().join(", ")
                ),
            )
        })?;
        let params: Self = config::from_toml(text, &format!("preset {name}"))?;
        params.validate(&format!("preset {name}"))?;
        Ok(params)
    }

    /// Applies the `Some` fields of `overrides`, then checks the result (`origin` names the file).
    pub fn with_overrides(
        mut self,
        o: &VehicleOverrides,
        origin: &str,
    ) -> Result<Self, ModelError> {
        macro_rules! apply {
            ($($f:ident),*) => { $( if let Some(v) = o.$f { self.$f = v; } )* };
        }
        apply!(
            body_mass_kg,
            pitch_inertia_kg_m2,
            roll_inertia_kg_m2,
            wheelbase_m,
            track_m,
            cg_to_front_axle_m,
            cg_height_m,
            spring_front_n_per_m,
            spring_rear_n_per_m,
            damper_front_n_s_per_m,
            damper_rear_n_s_per_m,
            unsprung_front_kg,
            unsprung_rear_kg,
            tire_stiffness_n_per_m,
            tire_radius_m,
            tire_pressure_nominal_kpa
        );
        self.validate(origin)?;
        Ok(self)
    }

    fn validate(&self, origin: &str) -> Result<(), ModelError> {
        let positive = [
            ("body_mass_kg", self.body_mass_kg),
            ("pitch_inertia_kg_m2", self.pitch_inertia_kg_m2),
            ("roll_inertia_kg_m2", self.roll_inertia_kg_m2),
            ("wheelbase_m", self.wheelbase_m),
            ("track_m", self.track_m),
            ("cg_height_m", self.cg_height_m),
            ("spring_front_n_per_m", self.spring_front_n_per_m),
            ("spring_rear_n_per_m", self.spring_rear_n_per_m),
            ("damper_front_n_s_per_m", self.damper_front_n_s_per_m),
            ("damper_rear_n_s_per_m", self.damper_rear_n_s_per_m),
            ("unsprung_front_kg", self.unsprung_front_kg),
            ("unsprung_rear_kg", self.unsprung_rear_kg),
            ("tire_stiffness_n_per_m", self.tire_stiffness_n_per_m),
            ("tire_radius_m", self.tire_radius_m),
            ("tire_pressure_nominal_kpa", self.tire_pressure_nominal_kpa),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::invalid(
                    origin,
                    &format!("vehicle.{key}"),
                    format!("expected a number > 0, got {v}"),
                ));
            }
        }
        if !(self.cg_to_front_axle_m > 0.0 && self.cg_to_front_axle_m < self.wheelbase_m) {
            return Err(ModelError::invalid(
                origin,
                "vehicle.cg_to_front_axle_m",
                format!(
                    "expected a number between 0 and wheelbase_m ({}), got {}",
                    self.wheelbase_m, self.cg_to_front_axle_m
                ),
            ));
        }
        if self.tire_radius_m >= self.cg_height_m {
            return Err(ModelError::invalid(
                origin,
                "vehicle.tire_radius_m",
                format!(
                    "expected less than cg_height_m ({}), got {}",
                    self.cg_height_m, self.tire_radius_m
                ),
            ));
        }
        Ok(())
    }

    /// Distance from the centre of gravity back to the rear axle.
    pub fn cg_to_rear_axle_m(&self) -> f64 {
        self.wheelbase_m - self.cg_to_front_axle_m
    }

    /// The healthy corners (faults are applied by [`crate::faulted_corners`]).
    pub fn corners(&self) -> [CornerParams; 4] {
        Corner::ALL.map(|corner| {
            let front = corner.is_front();
            CornerParams {
                corner,
                x_m: if front {
                    self.cg_to_front_axle_m
                } else {
                    -self.cg_to_rear_axle_m()
                },
                y_m: if corner.is_left() {
                    self.track_m / 2.0
                } else {
                    -self.track_m / 2.0
                },
                spring_n_per_m: if front {
                    self.spring_front_n_per_m
                } else {
                    self.spring_rear_n_per_m
                },
                damper_n_s_per_m: if front {
                    self.damper_front_n_s_per_m
                } else {
                    self.damper_rear_n_s_per_m
                },
                unsprung_kg: if front {
                    self.unsprung_front_kg
                } else {
                    self.unsprung_rear_kg
                },
                tire_n_per_m: self.tire_stiffness_n_per_m,
            }
        })
    }

    /// Static suspension force at each corner (N, pushing the body up): the body weight shared by
    /// the lever rule front/rear and equally left/right (the centre of gravity is on the centreline).
    pub fn static_suspension_forces_n(&self) -> [f64; 4] {
        let w = self.body_mass_kg * GRAVITY_M_PER_S2;
        let front = w * self.cg_to_rear_axle_m() / self.wheelbase_m / 2.0;
        let rear = w * self.cg_to_front_axle_m / self.wheelbase_m / 2.0;
        [front, front, rear, rear]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_load_and_differ_only_in_tire_stiffness() {
        let d = VehicleParams::preset("default").unwrap();
        let p = VehicleParams::preset("paper-verbatim").unwrap();
        assert_eq!(d.tire_stiffness_n_per_m, 232_000.0);
        assert_eq!(p.tire_stiffness_n_per_m, 23_200.0);
        assert_eq!(
            VehicleParams {
                tire_stiffness_n_per_m: 23_200.0,
                ..d
            },
            p
        );
    }

    #[test]
    fn static_forces_balance_weight_and_pitch_moment() {
        let v = VehicleParams::preset("default").unwrap();
        let f = v.static_suspension_forces_n();
        let total: f64 = f.iter().sum();
        assert!((total - v.body_mass_kg * GRAVITY_M_PER_S2).abs() < 1e-9);
        let moment: f64 = v.corners().iter().zip(f).map(|(c, f)| c.x_m * f).sum();
        assert!(moment.abs() < 1e-9);
    }

    #[test]
    fn unknown_preset_names_the_known_ones() {
        let e = VehicleParams::preset("sporty").unwrap_err().to_string();
        assert!(
            e.contains("sporty") && e.contains("default") && e.contains("paper-verbatim"),
            "{e}"
        );
    }

    #[test]
    fn override_out_of_range_is_rejected_with_its_key() {
        let o = VehicleOverrides {
            cg_to_front_axle_m: Some(3.0),
            ..Default::default()
        };
        let e = VehicleParams::preset("default")
            .unwrap()
            .with_overrides(&o, "s.toml")
            .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("s.toml: vehicle.cg_to_front_axle_m:"),
            "{e}"
        );
    }
}
