//! Exact modes of the reference model: eigenvalues of the state matrix (faer), frequency, damping
//! ratio, complex shape over the 7 DOFs, and a physical label.
//!
//! Labels come from where the mode's kinetic energy sits (M_jj·|φ_j|²): the three modes with most
//! energy in the body are bounce, pitch and roll, the four others wheel hop. Within each group the
//! labels are a one-to-one assignment maximising the energy share each label claims: its DOF's
//! share for body modes; for hop modes the corner's share plus its axle's share. On a healthy,
//! symmetric car the two hop modes of an axle are left/right in-phase and anti-phase combinations
//! with equal corner shares: the lower-frequency one is then named after the left corner.

use faer::Mat;
use nalgebra::Complex;
use serde::Serialize;

use crate::Corner;
use crate::reference::{DOF_NAMES, FullCar, NDOF};

/// What a mode physically is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModeLabel {
    /// Body vertical motion.
    Bounce,
    /// Body rotation about y.
    Pitch,
    /// Body rotation about x.
    Roll,
    /// Vertical motion of one corner's wheel.
    WheelHop(Corner),
}

impl ModeLabel {
    /// All seven labels: the body modes, then wheel hop per corner in corner order.
    pub const ALL: [ModeLabel; 7] = [
        ModeLabel::Bounce,
        ModeLabel::Pitch,
        ModeLabel::Roll,
        ModeLabel::WheelHop(Corner::FL),
        ModeLabel::WheelHop(Corner::FR),
        ModeLabel::WheelHop(Corner::RL),
        ModeLabel::WheelHop(Corner::RR),
    ];

    /// The energy share a mode would give this label (see the module notes).
    fn claim(self, share: &[f64; NDOF]) -> f64 {
        match self {
            ModeLabel::Bounce => share[0],
            ModeLabel::Pitch => share[1],
            ModeLabel::Roll => share[2],
            ModeLabel::WheelHop(c) => {
                let axle = if c.is_front() {
                    share[3] + share[4]
                } else {
                    share[5] + share[6]
                };
                share[3 + c.index()] + axle
            }
        }
    }

    /// The label as text: `bounce`, `pitch`, `roll` or `wheel-hop FL` … `wheel-hop RR`.
    pub fn name(self) -> String {
        match self {
            ModeLabel::Bounce => "bounce".into(),
            ModeLabel::Pitch => "pitch".into(),
            ModeLabel::Roll => "roll".into(),
            ModeLabel::WheelHop(c) => format!("wheel-hop {c}"),
        }
    }
}

impl Serialize for ModeLabel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

/// One exact mode.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// What the mode physically is.
    pub label: ModeLabel,
    /// Undamped natural frequency |λ|/2π.
    pub frequency_hz: f64,
    /// Damped frequency Im(λ)/2π.
    pub damped_frequency_hz: f64,
    /// −Re(λ)/|λ|.
    pub damping_ratio: f64,
    /// Eigenvalue λ of the state matrix, rad/s; Im(λ) > 0.
    pub eigenvalue: Complex<f64>,
    /// Displacement part of the eigenvector, scaled so its largest component is 1 (real).
    pub shape: [Complex<f64>; NDOF],
    /// Share of the mode's kinetic energy in each DOF (sums to 1).
    pub energy_share: [f64; NDOF],
}

impl FullCar {
    /// The seven under-damped modes, ordered by frequency. Panics for a car with fewer (see
    /// [`FullCar::try_modes`]); a car built from a vehicle preset and its faults has seven.
    pub fn modes(&self) -> Vec<Mode> {
        self.try_modes()
            .expect("the full car has seven under-damped modes")
    }

    /// The seven under-damped modes, ordered by frequency; `None` where some are over-damped
    /// (as a fit wandering far from any real car can make them).
    pub fn try_modes(&self) -> Option<Vec<Mode>> {
        let ss = self.state_space();
        let n = ss.a.nrows();
        let a = Mat::<f64>::from_fn(n, n, |i, j| ss.a[(i, j)]);
        let eig = a
            .eigen()
            .expect("the 14x14 state matrix has an eigendecomposition");
        let (values, vectors) = (eig.S(), eig.U());
        let mass = self.mass_matrix();
        let mut modes: Vec<Mode> = (0..n)
            .filter(|&k| values[k].im > 0.0)
            .map(|k| {
                let lambda = Complex::new(values[k].re, values[k].im);
                let raw: Vec<Complex<f64>> = (0..NDOF)
                    .map(|j| Complex::new(vectors[(j, k)].re, vectors[(j, k)].im))
                    .collect();
                let big = *raw
                    .iter()
                    .max_by(|a, b| a.norm().total_cmp(&b.norm()))
                    .unwrap();
                let shape: [Complex<f64>; NDOF] = std::array::from_fn(|j| raw[j] / big);
                let energy: Vec<f64> = (0..NDOF)
                    .map(|j| mass[(j, j)] * shape[j].norm_sqr())
                    .collect();
                let total: f64 = energy.iter().sum();
                Mode {
                    label: ModeLabel::Bounce,
                    frequency_hz: lambda.norm() / (2.0 * std::f64::consts::PI),
                    damped_frequency_hz: lambda.im / (2.0 * std::f64::consts::PI),
                    damping_ratio: -lambda.re / lambda.norm(),
                    eigenvalue: lambda,
                    shape,
                    energy_share: std::array::from_fn(|j| energy[j] / total),
                }
            })
            .collect();
        if modes.len() != NDOF {
            return None;
        }
        modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
        assign_labels(&mut modes);
        Some(modes)
    }
}

fn assign_labels(modes: &mut [Mode]) {
    let body_share = |m: &Mode| m.energy_share[..3].iter().sum::<f64>();
    let mut order: Vec<usize> = (0..modes.len()).collect();
    order.sort_by(|&a, &b| body_share(&modes[b]).total_cmp(&body_share(&modes[a])));
    let (body, wheels) = order.split_at(3);
    for (group, labels) in [(body, &ModeLabel::ALL[..3]), (wheels, &ModeLabel::ALL[3..])] {
        // Modes in frequency order, so ties go to the lower frequency.
        let mut group: Vec<usize> = group.to_vec();
        group.sort();
        let cost: Vec<Vec<f64>> = group
            .iter()
            .map(|&g| {
                labels
                    .iter()
                    .map(|l| -l.claim(&modes[g].energy_share))
                    .collect()
            })
            .collect();
        for (g, l) in best_assignment(&cost).into_iter().enumerate() {
            modes[group[g]].label = labels[l];
        }
    }
}

/// The one-to-one assignment of rows to columns of a square cost matrix with the least total
/// cost, by trying every permutation: exact, and cheap for the ≤ 7 modes of a car (5040).
/// Among equal totals (within 1e-9 relative) the lexicographically first permutation wins.
pub fn best_assignment(cost: &[Vec<f64>]) -> Vec<usize> {
    let n = cost.len();
    let mut perm: Vec<usize> = (0..n).collect();
    let total = |p: &[usize]| p.iter().enumerate().map(|(r, &c)| cost[r][c]).sum::<f64>();
    let mut best = (total(&perm), perm.clone());
    // Lexicographic next-permutation walk.
    while let Some(i) = (1..n).rev().find(|&i| perm[i - 1] < perm[i]) {
        let j = (i..n)
            .rev()
            .find(|&j| perm[j] > perm[i - 1])
            .expect("a larger element exists");
        perm.swap(i - 1, j);
        perm[i..].reverse();
        let t = total(&perm);
        if t < best.0 - 1e-9 * best.0.abs().max(1e-12) {
            best = (t, perm.clone());
        }
    }
    best.1
}

/// Shape as a DOF-name → (re, im) table, for reports.
pub fn shape_table(mode: &Mode) -> Vec<(&'static str, Complex<f64>)> {
    DOF_NAMES.iter().copied().zip(mode.shape).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fault, VehicleParams};

    fn modes(faults: &[&str]) -> Vec<Mode> {
        let v = VehicleParams::preset("default").unwrap();
        let f: Vec<Fault> = faults
            .iter()
            .map(|t| Fault::parse(t, &v, "fault").unwrap())
            .collect();
        FullCar::new(&v, &f).modes()
    }

    #[test]
    fn every_label_once_and_eigenvalues_solve_the_quadratic_problem() {
        let v = VehicleParams::preset("default").unwrap();
        let car = FullCar::new(&v, &[]);
        let ms = car.modes();
        for l in ModeLabel::ALL {
            assert_eq!(ms.iter().filter(|m| m.label == l).count(), 1, "{l:?}");
        }
        // (λ²M + λC + K)·φ = 0 for the returned shape: an independent check on faer's output.
        let to_c = |m: crate::reference::Matrix7| m.map(|x| Complex::new(x, 0.0));
        for m in &ms {
            let l = m.eigenvalue;
            let q = to_c(car.mass_matrix()) * l * l
                + to_c(car.damping_matrix()) * l
                + to_c(car.stiffness_matrix());
            let phi = nalgebra::SVector::<Complex<f64>, NDOF>::from_column_slice(&m.shape);
            let residual = (q * phi).norm() / car.stiffness_matrix().norm();
            assert!(residual < 1e-9, "{:?}: residual {residual}", m.label);
        }
    }

    #[test]
    fn best_assignment_finds_the_cheapest_permutation() {
        // Greedy (row by row) would take 0→0 (cost 1) and then pay 10 for 1→1.
        let cost = vec![vec![1.0, 2.0], vec![3.0, 10.0]];
        assert_eq!(best_assignment(&cost), vec![1, 0]);
        let three = vec![
            vec![4.0, 1.0, 3.0],
            vec![2.0, 0.0, 5.0],
            vec![3.0, 2.0, 2.0],
        ];
        assert_eq!(best_assignment(&three), vec![1, 0, 2]);
    }

    #[test]
    fn body_modes_sit_where_design_md_says() {
        let ms = modes(&[]);
        let find = |l| ms.iter().find(|m| m.label == l).unwrap();
        // Loose bounds from DESIGN.md's "about" figures: they catch a wrong sign or a lost term.
        let bounce = find(ModeLabel::Bounce);
        assert!((1.2..1.55).contains(&bounce.frequency_hz), "{bounce:?}");
        assert!((1.45..1.8).contains(&find(ModeLabel::Pitch).frequency_hz));
        assert!((1.5..1.8).contains(&find(ModeLabel::Roll).frequency_hz));
        for c in Corner::ALL {
            let hop = find(ModeLabel::WheelHop(c));
            assert!(
                (11.5..13.5).contains(&hop.frequency_hz)
                    && (0.15..0.25).contains(&hop.damping_ratio),
                "{hop:?}"
            );
        }
    }

    #[test]
    fn a_soft_rear_right_spring_lowers_pitch_and_localises_its_hop_mode() {
        let healthy = modes(&[]);
        let faulty = modes(&["spring:RR:0.6"]);
        let f = |ms: &[Mode], l| ms.iter().find(|m| m.label == l).unwrap().clone();
        assert!(
            f(&faulty, ModeLabel::Pitch).frequency_hz < f(&healthy, ModeLabel::Pitch).frequency_hz
        );
        assert!(
            f(&faulty, ModeLabel::Bounce).frequency_hz
                < f(&healthy, ModeLabel::Bounce).frequency_hz
        );
        let hop = f(&faulty, ModeLabel::WheelHop(Corner::RR));
        assert!(hop.energy_share[3 + Corner::RR.index()] > 0.5, "{hop:?}");
    }
}
