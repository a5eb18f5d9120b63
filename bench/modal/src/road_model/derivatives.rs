//! The model's spectral density's derivatives in every parameter, from the one factorisation
//! per frequency the density itself takes: the car's corner parameters and the delay through
//! ∂q = Z⁻¹·(∂R − ∂Z·q), the input's level, low-pass corner and road shape in closed form, the
//! noise's parameters by differences of the noise alone, and a fitted load's (rare: a
//! [`LoadProbe`]) by differences of the whole density.

use super::*;

/// Step of the forward differences where they are taken.
const STEP: f64 = 1e-6;

/// Per parameter, ∂(density)/∂p_i at the model's frequencies, `[(bin·l + a)·l + b]` (zeros
/// for the parameters the problem holds).
pub(super) fn density_derivatives(problem: &Problem, p: &[f64]) -> Vec<Vec<C>> {
    let (l, n) = (problem.channels(), problem.parameters());
    let dynamics = problem.dynamics(p, &SMatrix::zeros());
    let corners = corner_changes(problem, p);
    let noise_parameters = noise_parameters(problem);
    let mut out = vec![Vec::with_capacity(problem.model_frequencies_hz.len() * l * l); n];
    for &f in &problem.model_frequencies_hz {
        let r = dynamics.respond(problem, p, f);
        let y = adjoint(problem, &r);
        // The density's change for a change `dg` of the channels' responses to the tracks.
        let through = |dg: &[[C; 2]], out: &mut Vec<C>| {
            for a in 0..l {
                for b in 0..l {
                    let v: C = (0..2)
                        .map(|t| dg[a][t] * r.g[b][t].conj() + r.g[a][t] * dg[b][t].conj())
                        .sum();
                    out.push(v * r.input);
                }
            }
        };
        let scaled_signal = |by: f64, out: &mut Vec<C>| {
            for a in 0..l {
                for b in 0..l {
                    out.push(r.signal(a, b) * by);
                }
            }
        };
        for (i, change) in corners.iter().enumerate() {
            match change {
                Some(change) => through(&corner_response(&r, &y, change), &mut out[i]),
                None => out[i].extend(std::iter::repeat_n(C::new(0.0, 0.0), l * l)),
            }
        }
        scaled_signal(1.0, &mut out[12]);
        let ratio = (r.w / dynamics.corner).powi(4);
        scaled_signal(4.0 * ratio / (1.0 + ratio), &mut out[13]);
        if let Some(i) = problem.delay_index() {
            through(&delay_response(&r, &y, &dynamics), &mut out[i]);
        }
        if let Some(i) = problem.coherence_index() {
            through(&coherence_response(&r, &y, &dynamics), &mut out[i]);
        }
        if let Some(i) = problem.shape_index() {
            let gradient = problem.road_shape_gradient(p, r.w);
            for (j, g) in gradient.iter().take(problem.shape_parameters()).enumerate() {
                scaled_signal(*g, &mut out[i + j]);
            }
        }
        let noise: Vec<C> = (0..l * l)
            .map(|ab| problem.noise_between(p, ab / l, ab % l, f))
            .collect();
        for &i in &noise_parameters {
            let mut q = p.to_vec();
            q[i] += STEP;
            for (ab, base) in noise.iter().enumerate() {
                let changed = problem.noise_between(&q, ab / l, ab % l, f);
                out[i].push((changed - base) / STEP);
            }
        }
    }
    if problem.load_lever_range_m.is_some() {
        let density = problem.density(p);
        for (i, out) in out.iter_mut().enumerate().skip(problem.load_index()) {
            let mut q = p.to_vec();
            q[i] += STEP;
            *out = problem
                .density(&q)
                .iter()
                .zip(&density)
                .map(|(a, b)| (a - b) / STEP)
                .collect();
        }
    }
    out
}

/// What a corner parameter's change does to the car's matrices: ∂K, ∂C, ∂K_r per unit of
/// its logarithm.
struct CornerChange {
    k: SMatrix<f64, 7, 7>,
    c: SMatrix<f64, 7, 7>,
    kr: SMatrix<f64, 7, 4>,
}

/// Per corner parameter (springs, dampers, tires, FL FR RL RR), its [`CornerChange`]; `None`
/// where the problem holds it. The matrices are linear in each spring, damper and tire, so the
/// change per unit of its logarithm is the matrix less the matrix without it.
fn corner_changes(problem: &Problem, p: &[f64]) -> Vec<Option<CornerChange>> {
    let car = problem.car(p);
    (0..12)
        .map(|i| {
            (!problem.held(i)).then(|| {
                let mut without = car.clone();
                let corner = &mut without.corners[i % 4];
                match i / 4 {
                    0 => corner.spring_n_per_m = 0.0,
                    1 => corner.damper_n_s_per_m = 0.0,
                    _ => corner.tire_n_per_m = 0.0,
                }
                CornerChange {
                    k: car.stiffness_matrix() - without.stiffness_matrix(),
                    c: car.damping_matrix() - without.damping_matrix(),
                    kr: car.road_input_matrix() - without.road_input_matrix(),
                }
            })
        })
        .collect()
}

/// The parameters only the noise depends on: the white levels, the red levels and the
/// couplings.
fn noise_parameters(problem: &Problem) -> Vec<usize> {
    (14..14 + problem.channels())
        .chain(problem.red_index()..problem.load_index())
        .collect()
}

/// Per channel, the row that turns a generalised force into its response: factor × lever ×
/// Z⁻¹ (the body's three degrees of freedom).
fn adjoint(problem: &Problem, r: &Response) -> Vec<[C; 7]> {
    let inverse = r.lu.try_inverse().unwrap_or_else(SMatrix::<C, 7, 7>::zeros);
    problem
        .rows
        .iter()
        .zip(&r.factor)
        .map(|(row, factor)| {
            std::array::from_fn(|j| {
                (0..3).map(|d| inverse[(d, j)] * row.lever[d]).sum::<C>() * factor
            })
        })
        .collect()
}

/// The channels' responses' change for a corner parameter's: y·(∂K_r·tracks − ∂Z·q).
fn corner_response(r: &Response, y: &[[C; 7]], change: &CornerChange) -> Vec<[C; 2]> {
    let force: [[C; 7]; 2] = std::array::from_fn(|t| {
        std::array::from_fn(|d| {
            let road: C = (0..4).map(|i| r.tracks[(i, t)] * change.kr[(d, i)]).sum();
            let moved: C = (0..7)
                .map(|e| C::new(change.k[(d, e)], r.w * change.c[(d, e)]) * r.q[(e, t)])
                .sum();
            road - moved
        })
    });
    project(y, &force)
}

/// The channels' responses' change per unit of the delay's logarithm: the rear inputs'
/// e^{−iωτ} changes by −iωτ·e^{−iωτ}.
fn delay_response(r: &Response, y: &[[C; 7]], dynamics: &Dynamics) -> Vec<[C; 2]> {
    let turn = C::new(0.0, -r.w * dynamics.tau_s);
    let force: [[C; 7]; 2] = std::array::from_fn(|t| {
        std::array::from_fn(|d| {
            (2..4)
                .map(|i| r.tracks[(i, t)] * turn * dynamics.kr[(d, i)])
                .sum()
        })
    });
    project(y, &force)
}

/// The channels' responses' change per unit of the coherence parameter θ (γ = tanh θ): the
/// right wheels' inputs γ·first + √(1 − γ²)·second change by (1 − γ²)·first − γ·√(1 − γ²)·second.
fn coherence_response(r: &Response, y: &[[C; 7]], dynamics: &Dynamics) -> Vec<[C; 2]> {
    let g = dynamics.coherence;
    let change = [1.0 - g * g, -g * (1.0 - g * g).max(0.0).sqrt()];
    let delay = C::from_polar(1.0, -r.w * dynamics.tau_s);
    let force: [[C; 7]; 2] = std::array::from_fn(|t| {
        std::array::from_fn(|d| {
            [1, 3]
                .iter()
                .map(|&i| {
                    let at = if i < 2 { C::new(1.0, 0.0) } else { delay };
                    at * change[t] * dynamics.kr[(d, i)]
                })
                .sum()
        })
    });
    project(y, &force)
}

/// Each channel's response to a generalised force per track.
fn project(y: &[[C; 7]], force: &[[C; 7]; 2]) -> Vec<[C; 2]> {
    y.iter()
        .map(|row| {
            std::array::from_fn(|t| row.iter().zip(&force[t]).map(|(a, b)| a * b).sum::<C>())
        })
        .collect()
}
