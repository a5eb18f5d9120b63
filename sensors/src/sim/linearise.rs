//! Linearisation of the MuJoCo car about its static equilibrium (MuJoCo's own finite-difference
//! transition Jacobian), for comparison with the reference model's exact modes.

use bumpstop_models::modes::best_assignment;
use bumpstop_models::{Mode, Scenario};
use faer::Mat;
use nalgebra::{Complex, DMatrix};

use crate::{SimError, Simulation};

impl Simulation {
    /// ∂x⁺/∂x of one step of the simulation as it runs, road followers placed under the hubs
    /// included, by central differences about the current state x = (qpos, qvel). MuJoCo's
    /// mjd_transitionFD would do the same but rejects the RK4 integrator and cannot see the
    /// followers' placement.
    pub fn transition_matrix(&mut self) -> DMatrix<f64> {
        let (nq, nv) = (self.data.qpos().len(), self.data.qvel().len());
        assert_eq!(nq, nv, "the car has slide and hinge joints only");
        let n = nq + nv;
        let x0: Vec<f64> = self
            .data
            .qpos()
            .iter()
            .chain(self.data.qvel())
            .copied()
            .collect();
        let mut step_from = |x: &[f64]| {
            self.data.qpos_mut().copy_from_slice(&x[..nq]);
            self.data.qvel_mut().copy_from_slice(&x[nq..]);
            self.place_followers(0.5);
            self.data.step();
            self.data
                .qpos()
                .iter()
                .chain(self.data.qvel())
                .copied()
                .collect::<Vec<f64>>()
        };
        let mut a = DMatrix::zeros(n, n);
        let eps = 1e-6;
        for j in 0..n {
            let mut x = x0.clone();
            x[j] += eps;
            let plus = step_from(&x);
            x[j] -= 2.0 * eps;
            let minus = step_from(&x);
            for i in 0..n {
                a[(i, j)] = (plus[i] - minus[i]) / (2.0 * eps);
            }
        }
        step_from(&x0);
        self.data.qpos_mut().copy_from_slice(&x0[..nq]);
        self.data.qvel_mut().copy_from_slice(&x0[nq..]);
        a
    }
}

/// A mode of the linearised MuJoCo model paired with the exact mode it stands for.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeMatch {
    /// The reference model's exact mode.
    pub exact: Mode,
    /// The MuJoCo model's continuous-time pole λ (1/s, Im λ > 0).
    pub pole: Complex<f64>,
    /// Undamped natural frequency of the pole, |λ|/2π (Hz).
    pub frequency_hz: f64,
    /// Damping ratio of the pole, −Re λ/|λ|.
    pub damping_ratio: f64,
}

impl ModeMatch {
    /// Relative errors (MuJoCo / exact − 1) of frequency and damping ratio.
    pub fn relative_errors(&self) -> (f64, f64) {
        (
            self.frequency_hz / self.exact.frequency_hz - 1.0,
            self.damping_ratio / self.exact.damping_ratio - 1.0,
        )
    }
}

/// The discrete-time transition matrix of one physics step, x⁺ = A·x, x = (qpos, qvel).
#[derive(Debug, Clone, PartialEq)]
pub struct Linearisation {
    /// The transition matrix A, (nq + nv) × (nq + nv).
    pub a: DMatrix<f64>,
    /// The physics step Δt the matrix advances by (s).
    pub timestep_s: f64,
}

impl Linearisation {
    /// Linearises the scenario's car standing still (speed 0) at its equilibrium on flat road.
    pub fn at_rest(scenario: &Scenario) -> Result<Self, SimError> {
        let mut still = scenario.clone();
        still.speed_mps = 0.0;
        still.road.bump = None;
        still.road.profile = None;
        let mut sim = Simulation::new(&still)?;
        // One step places the road followers under the hubs; the state stays at equilibrium.
        sim.step(&mut Vec::new())?;
        Ok(Self {
            a: sim.transition_matrix(),
            timestep_s: scenario.sim.timestep_s,
        })
    }

    /// Continuous-time poles λ = ln(μ)/Δt of the eigenvalues μ of A with Im λ > 0: the
    /// oscillatory modes (the travel DOF's real poles drop out).
    pub fn oscillatory_poles(&self) -> Vec<Complex<f64>> {
        let n = self.a.nrows();
        let m = Mat::<f64>::from_fn(n, n, |i, j| self.a[(i, j)]);
        let values = m
            .eigenvalues()
            .expect("eigenvalues of the transition matrix");
        let mut poles: Vec<Complex<f64>> = values
            .iter()
            .map(|mu| Complex::new(mu.re, mu.im).ln() / self.timestep_s)
            .filter(|l| l.im > 1e-6)
            .collect();
        poles.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
        poles
    }

    /// Pairs each exact mode with a distinct oscillatory pole so that the summed relative
    /// distances |λ_MuJoCo − λ_exact|/|λ_exact| are least: nearest-first pairing would mix up the
    /// four wheel-hop modes, 0.1 % apart, as soon as an integrator shifts them by more.
    pub fn match_modes(&self, exact: &[Mode]) -> Vec<ModeMatch> {
        let poles = self.oscillatory_poles();
        assert_eq!(
            poles.len(),
            exact.len(),
            "one oscillatory pole per exact mode"
        );
        let cost: Vec<Vec<f64>> = exact
            .iter()
            .map(|m| {
                poles
                    .iter()
                    .map(|p| (p - m.eigenvalue).norm() / m.eigenvalue.norm())
                    .collect()
            })
            .collect();
        best_assignment(&cost)
            .into_iter()
            .enumerate()
            .map(|(i, j)| {
                let p = poles[j];
                ModeMatch {
                    exact: exact[i].clone(),
                    pole: p,
                    frequency_hz: p.norm() / (2.0 * std::f64::consts::PI),
                    damping_ratio: -p.re / p.norm(),
                }
            })
            .collect()
    }
}
