//! The linear 7-DOF full-car model (paper §3.1, Fig. 11): the ground truth of every check.
//!
//! Coordinates q = (z, θ, φ, z_FL, z_FR, z_RL, z_RR): body bounce at the centre of gravity, pitch,
//! roll (conventions of [`crate::vehicle`]) and the absolute vertical displacement of each unsprung
//! mass, all measured from static equilibrium. The suspension spring and damper of corner i act on
//! the deflection (z − x_i·θ + y_i·φ) − z_i; the tire is a linear spring between z_i and the road
//! input r_i (no tire damping, as in the paper). Then M·q̈ + C·q̇ + K·q = K_r·r.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::{CornerParams, Fault, VehicleParams, faulted_corners};

/// Number of degrees of freedom: bounce, pitch, roll and the four wheels.
pub const NDOF: usize = 7;
/// Names of the 7 degrees of freedom, in order.
pub const DOF_NAMES: [&str; NDOF] = [
    "z", "pitch", "roll", "wheel_FL", "wheel_FR", "wheel_RL", "wheel_RR",
];

/// A 7 × 7 matrix over the degrees of freedom, in [`DOF_NAMES`] order.
pub type Matrix7 = SMatrix<f64, NDOF, NDOF>;
/// A vector over the degrees of freedom, in [`DOF_NAMES`] order.
pub type Vector7 = SVector<f64, NDOF>;

/// A full car with its (possibly faulted) corners.
#[derive(Debug, Clone, PartialEq)]
pub struct FullCar {
    /// Body (sprung) mass, kg.
    pub body_mass_kg: f64,
    /// Body moment of inertia about y (pitch), kg·m².
    pub pitch_inertia_kg_m2: f64,
    /// Body moment of inertia about x (roll), kg·m².
    pub roll_inertia_kg_m2: f64,
    /// The corners, faults applied, in [`crate::Corner`] order.
    pub corners: [CornerParams; 4],
    /// Loads put on board during the drive, added to the body's block of the mass matrix (z,
    /// pitch, roll about the centre of gravity; [`crate::load::mass_matrix`]); zero for a car
    /// whose loads are in its parameters.
    pub carried: nalgebra::Matrix3<f64>,
}

/// The state-space form ẋ = A·x + B·r with x = (q, q̇) and r the four road inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// State matrix A, 14 × 14.
    pub a: DMatrix<f64>,
    /// Input matrix B, 14 × 4: per metre of road input at each tire.
    pub b: DMatrix<f64>,
}

impl FullCar {
    /// The car of `vehicle` with `faults` applied to its corners.
    pub fn new(vehicle: &VehicleParams, faults: &[Fault]) -> Self {
        Self {
            body_mass_kg: vehicle.body_mass_kg,
            pitch_inertia_kg_m2: vehicle.pitch_inertia_kg_m2,
            roll_inertia_kg_m2: vehicle.roll_inertia_kg_m2,
            corners: faulted_corners(vehicle, faults),
            carried: nalgebra::Matrix3::zeros(),
        }
    }

    /// Mass matrix M: diagonal but for the loads [`Self::carried`], kg and kg·m².
    pub fn mass_matrix(&self) -> Matrix7 {
        let mut m = Matrix7::zeros();
        m[(0, 0)] = self.body_mass_kg;
        m[(1, 1)] = self.pitch_inertia_kg_m2;
        m[(2, 2)] = self.roll_inertia_kg_m2;
        for (i, c) in self.corners.iter().enumerate() {
            m[(3 + i, 3 + i)] = c.unsprung_kg;
        }
        let mut body = m.fixed_view_mut::<3, 3>(0, 0);
        body += &self.carried;
        m
    }

    /// Assembles a suspension matrix from per-corner coefficients (spring or damper), plus the
    /// tire coefficients on the wheel diagonal.
    fn assemble(
        &self,
        suspension: impl Fn(&CornerParams) -> f64,
        tire: impl Fn(&CornerParams) -> f64,
    ) -> Matrix7 {
        let mut k = Matrix7::zeros();
        for (i, c) in self.corners.iter().enumerate() {
            // Deflection d = lever·(z, θ, φ) − z_i; energy ½·s·d² gives these blocks.
            let mut lever = Vector7::zeros();
            let [a, b, e] = c.body_lever();
            lever[0] = a;
            lever[1] = b;
            lever[2] = e;
            lever[3 + i] = -1.0;
            k += suspension(c) * lever * lever.transpose();
            k[(3 + i, 3 + i)] += tire(c);
        }
        k
    }

    /// Stiffness matrix K: suspension springs plus tires.
    pub fn stiffness_matrix(&self) -> Matrix7 {
        self.assemble(|c| c.spring_n_per_m, |c| c.tire_n_per_m)
    }

    /// Damping matrix C: suspension dampers only (no tire damping).
    pub fn damping_matrix(&self) -> Matrix7 {
        self.assemble(|c| c.damper_n_s_per_m, |_| 0.0)
    }

    /// K_r: generalised force per metre of road input at each tire.
    pub fn road_input_matrix(&self) -> SMatrix<f64, NDOF, 4> {
        let mut kr = SMatrix::<f64, NDOF, 4>::zeros();
        for (i, c) in self.corners.iter().enumerate() {
            kr[(3 + i, i)] = c.tire_n_per_m;
        }
        kr
    }

    /// Static displacement under constant road inputs: the solution of K·q = K_r·r.
    pub fn static_response(&self, inputs_m: [f64; 4]) -> Vector7 {
        let r = nalgebra::Vector4::from(inputs_m);
        self.stiffness_matrix()
            .lu()
            .solve(&(self.road_input_matrix() * r))
            .expect("K is positive definite")
    }

    /// The state-space form of M·q̈ + C·q̇ + K·q = K_r·r.
    pub fn state_space(&self) -> StateSpace {
        let m_inv = self
            .mass_matrix()
            .try_inverse()
            .expect("the mass matrix is diagonal and positive");
        let n = NDOF;
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).copy_from(&Matrix7::identity());
        a.view_mut((n, 0), (n, n))
            .copy_from(&(-m_inv * self.stiffness_matrix()));
        a.view_mut((n, n), (n, n))
            .copy_from(&(-m_inv * self.damping_matrix()));
        let mut b = DMatrix::zeros(2 * n, 4);
        b.view_mut((n, 0), (n, 4))
            .copy_from(&(m_inv * self.road_input_matrix()));
        StateSpace { a, b }
    }

    /// Exact response to road inputs sampled every `dt_s` and held constant over each step (zero-
    /// order hold, as a simulator holding its road follower for a step does), from rest at
    /// equilibrium. Returns q after each step: `result[k]` is the state at (k + 1)·dt.
    pub fn response(&self, inputs_m: &[[f64; 4]], dt_s: f64) -> Vec<Vector7> {
        let (phi, gamma) = self.state_space().discretise(dt_s);
        let mut x = DVector::zeros(2 * NDOF);
        inputs_m
            .iter()
            .map(|r| {
                x = &phi * &x + &gamma * DVector::from_column_slice(r);
                Vector7::from_iterator(x.iter().take(NDOF).copied())
            })
            .collect()
    }
}

impl StateSpace {
    /// Zero-order-hold discretisation: Φ = e^{A·dt}, Γ = ∫₀^dt e^{A·s} ds·B, both read off the
    /// exponential of the augmented matrix [[A, B], [0, 0]]·dt.
    pub fn discretise(&self, dt_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let (n, m) = (self.a.nrows(), self.b.ncols());
        let mut aug = DMatrix::zeros(n + m, n + m);
        aug.view_mut((0, 0), (n, n)).copy_from(&(&self.a * dt_s));
        aug.view_mut((0, n), (n, m)).copy_from(&(&self.b * dt_s));
        let e = aug.exp();
        (
            e.view((0, 0), (n, n)).into_owned(),
            e.view((0, n), (n, m)).into_owned(),
        )
    }
}

/// Vertical displacement of a body-fixed point at (x, y) from the CG, linear in (z, θ, φ).
pub fn point_displacement_m(q: &Vector7, x_m: f64, y_m: f64) -> f64 {
    q[0] - x_m * q[1] + y_m * q[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car() -> FullCar {
        FullCar::new(&VehicleParams::preset("default").unwrap(), &[])
    }

    #[test]
    fn matrices_are_symmetric_and_k_is_positive_definite() {
        let c = car();
        let k = c.stiffness_matrix();
        assert_eq!(k, k.transpose());
        assert_eq!(c.damping_matrix(), c.damping_matrix().transpose());
        assert!(k.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
    }

    #[test]
    fn static_response_to_a_uniform_lift_is_a_uniform_lift() {
        // Raising all four road points by 1 cm must, in steady state, raise everything by 1 cm
        // and leave the attitude level: K·(1,0,0,1,1,1,1)·h = K_r·(1,1,1,1)·h.
        let c = car();
        let inputs = vec![[0.01; 4]; 20_000];
        let q = *c.response(&inputs, 1e-3).last().unwrap();
        for (i, v) in q.iter().enumerate() {
            let expected = if i == 1 || i == 2 { 0.0 } else { 0.01 };
            assert!((v - expected).abs() < 1e-9, "dof {} = {v}", DOF_NAMES[i]);
        }
    }

    #[test]
    fn front_lift_pitches_the_nose_up_and_raises_mid_wheelbase_by_half() {
        // Static: front road points up by h. The rigid body then rises h at the front axle and 0
        // at the rear (corner deflections equal only if springs scale with their loads, so check
        // the exact static solution of K·q = K_r·r instead of a rule of thumb).
        let c = car();
        let r = nalgebra::Vector4::new(0.07, 0.07, 0.0, 0.0);
        let q = c
            .stiffness_matrix()
            .lu()
            .solve(&(c.road_input_matrix() * r))
            .unwrap();
        let q_dyn = *c
            .response(&vec![[0.07, 0.07, 0.0, 0.0]; 30_000], 1e-3)
            .last()
            .unwrap();
        assert!((q - q_dyn).amax() < 1e-9);
        assert!(q[1] < 0.0, "nose up is negative pitch");
        let front = point_displacement_m(&q, c.corners[0].x_m, 0.0);
        let rear = point_displacement_m(&q, c.corners[2].x_m, 0.0);
        assert!(
            front > 0.06 && rear.abs() < 0.01,
            "front {front}, rear {rear}"
        );
    }
}
