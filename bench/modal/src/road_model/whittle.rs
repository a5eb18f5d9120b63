//! Whittle's likelihood of a parameter vector and its Fisher scoring with Levenberg–Marquardt
//! damping.

use super::*;

/// Per bin: S⁻¹ (l×l) and ln det S; `None` if some S is not positive definite.
pub(super) fn inverses(s: &[C], l: usize) -> Option<(Vec<DMatrix<C>>, f64)> {
    let mut out = Vec::with_capacity(s.len() / (l * l));
    let mut logdet = 0.0;
    for chunk in s.chunks(l * l) {
        let m = DMatrix::from_row_slice(l, l, chunk);
        let chol = m.cholesky()?;
        logdet += 2.0 * (0..l).map(|i| chol.l_dirty()[(i, i)].re.ln()).sum::<f64>();
        out.push(chol.inverse());
    }
    Some((out, logdet))
}

/// The model at `p`: its spectra, their inverses, per bin tr(S⁻¹Ŝ) and Whittle's negative
/// log-likelihood Σ ln det S + tr(S⁻¹Ŝ) (up to constants); `None` where some S is not positive
/// definite.
pub(super) struct Evaluation {
    pub(super) spectra: Vec<C>,
    pub(super) inverses: Vec<DMatrix<C>>,
    pub(super) traces: Vec<f64>,
    pub(super) value: f64,
}

pub(super) fn evaluate(problem: &Problem, measured: &[C], p: &[f64]) -> Option<Evaluation> {
    let l = problem.channels();
    let spectra = problem.spectra(p);
    let (inverses, logdet) = inverses(&spectra, l)?;
    let traces: Vec<f64> = inverses
        .iter()
        .zip(measured.chunks(l * l))
        .map(|(i, m)| {
            (0..l)
                .map(|a| (0..l).map(|b| (i[(a, b)] * m[b * l + a]).re).sum::<f64>())
                .sum::<f64>()
        })
        .collect();
    let value = logdet + traces.iter().sum::<f64>();
    Some(Evaluation {
        spectra,
        inverses,
        traces,
        value,
    })
}

/// Whittle's Fisher information per unit weight, Σ_bins tr(S⁻¹∂_iS·S⁻¹∂_jS), and the gradient of
/// the objective at `p` (whose evaluation is `current`).
pub(super) fn fisher_and_gradient(
    problem: &Problem,
    measured: &[C],
    p: &[f64],
    current: &Evaluation,
) -> (DMatrix<f64>, Vec<f64>) {
    let (l, n) = (problem.channels(), problem.parameters());
    let derivatives = parameter_derivatives(problem, p, current);
    // S⁻¹Ŝ per bin.
    let w = relative(measured, current, l);
    let mut grad = vec![0.0; n];
    let mut fisher = DMatrix::<f64>::zeros(n, n);
    let ll = l * l;
    for k in 0..current.inverses.len() {
        let bins = k * ll..(k + 1) * ll;
        let w_k = &w[bins.clone()];
        for i in 0..n {
            let a = &derivatives[i][bins.clone()];
            grad[i] += trace(a, l) - trace_of_product(a, w_k, l);
            for j in i..n {
                let v = trace_of_product(a, &derivatives[j][bins.clone()], l);
                fisher[(i, j)] += v;
                if j != i {
                    fisher[(j, i)] += v;
                }
            }
        }
    }
    (fisher, grad)
}

/// The real part of the trace of the l×l matrix `a` (row-major).
fn trace(a: &[C], l: usize) -> f64 {
    (0..l).map(|r| a[r * l + r].re).sum()
}

/// The real part of tr(A·B) for l×l matrices (row-major), without forming the product.
pub(super) fn trace_of_product(a: &[C], b: &[C], l: usize) -> f64 {
    let mut sum = 0.0;
    for r in 0..l {
        for c in 0..l {
            sum += (a[r * l + c] * b[c * l + r]).re;
        }
    }
    sum
}

/// A_i = S⁻¹·∂S/∂p_i per bin for every parameter i, at `p` (model `current`), from the
/// density's derivatives ([`density_derivatives`]) read as the estimate reads the density;
/// each `[(bin·l + a)·l + b]`.
pub(super) fn parameter_derivatives(
    problem: &Problem,
    p: &[f64],
    current: &Evaluation,
) -> Vec<Vec<C>> {
    let l = problem.channels();
    density_derivatives(problem, p)
        .iter()
        .map(|d| relative(&problem.estimate.expected(d), current, l))
        .collect()
}

/// Per bin, S⁻¹·(S' − S)/h: the relative change of the model's spectra from `current`'s to
/// `changed` over a step h.
pub(super) fn relative_change(changed: &[C], current: &Evaluation, l: usize, h: f64) -> Vec<C> {
    let difference: Vec<C> = changed
        .iter()
        .zip(&current.spectra)
        .map(|(a, b)| (a - b) / h)
        .collect();
    relative(&difference, current, l)
}

/// Per bin, S⁻¹·D for a change D of the model's spectra (both `[(bin·l + a)·l + b]`).
pub(super) fn relative(change: &[C], current: &Evaluation, l: usize) -> Vec<C> {
    let mut out = vec![C::new(0.0, 0.0); change.len()];
    for ((d, inv), o) in change
        .chunks(l * l)
        .zip(&current.inverses)
        .zip(out.chunks_mut(l * l))
    {
        for r in 0..l {
            for c in 0..l {
                o[r * l + c] = (0..l).map(|m| inv[(r, m)] * d[m * l + c]).sum();
            }
        }
    }
    out
}

/// Where Fisher scoring ended.
pub(super) struct Scored {
    pub(super) parameters: Vec<f64>,
    pub(super) iterations: usize,
    /// The Fisher information of the last point scored (the fitted point, or the one a step
    /// before where the iterations ran out).
    pub(super) information: Option<DMatrix<f64>>,
    /// The model at `parameters`.
    pub(super) evaluation: Option<Evaluation>,
    /// Whether scoring stopped because no step gained anything more, rather than at its
    /// iteration limit.
    pub(super) converged: bool,
}

/// Fisher scoring from `start` for at most `iterations` (information and evaluation `None` if
/// the start is not a valid model).
pub(super) fn scoring(
    problem: &Problem,
    measured: &[C],
    start: &[f64],
    iterations: usize,
) -> Scored {
    let p = start.to_vec();
    let Some(current) = evaluate(problem, measured, &p) else {
        return Scored {
            parameters: p,
            iterations: 0,
            information: None,
            evaluation: None,
            converged: false,
        };
    };
    let mut point = ScoringPoint {
        p,
        current,
        mu: 1e-3,
    };
    let ranges = problem.ranges();
    let mut used = 0;
    let mut information = None;
    let mut converged = false;
    for it in 0..iterations {
        used = it + 1;
        let (fisher, grad) = fisher_and_gradient(problem, measured, &point.p, &point.current);
        let improved = point.step(problem, measured, &ranges, &fisher, &grad);
        information = Some(fisher);
        if !improved {
            converged = true;
            break;
        }
    }
    Scored {
        parameters: point.p,
        iterations: used,
        information,
        evaluation: Some(point.current),
        converged,
    }
}

/// Where Fisher scoring stands: the parameters, the model there and the Levenberg–Marquardt
/// damping μ.
struct ScoringPoint {
    p: Vec<f64>,
    current: Evaluation,
    mu: f64,
}

impl ScoringPoint {
    /// One scoring iteration with the information `fisher` and gradient `grad` at the point:
    /// damped steps, more damped each time, until one lowers the objective (at most 12 tries),
    /// which the point moves to, less damped. Whether that step gained enough to go on.
    fn step(
        &mut self,
        problem: &Problem,
        measured: &[C],
        ranges: &[(f64, f64)],
        fisher: &DMatrix<f64>,
        grad: &[f64],
    ) -> bool {
        let mut improved = false;
        for _ in 0..12 {
            let Some(step) = held_step(problem, ranges, &self.p, fisher, grad, self.mu) else {
                self.mu *= 10.0;
                continue;
            };
            // What the quadratic model expects the whole step to gain.
            let expected_gain = -grad
                .iter()
                .zip(step.iter())
                .map(|(g, d)| g * d)
                .sum::<f64>();
            let step = capped_step(problem, step);
            let trial: Vec<f64> = self
                .p
                .iter()
                .zip(step.iter())
                .zip(ranges)
                .map(|((v, d), (low, high))| (v + d).clamp(*low, *high))
                .collect();
            let Some(trial_eval) =
                evaluate(problem, measured, &trial).filter(|e| e.value < self.current.value)
            else {
                self.mu *= 4.0;
                continue;
            };
            let change = trial
                .iter()
                .zip(&self.p)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            self.p = trial;
            self.current = trial_eval;
            self.mu = (self.mu / 3.0).max(1e-9);
            // Converged when nothing moves or nothing more is to be gained: a direction the
            // likelihood hardly bends in (a tire the channels barely see) otherwise zig-zags
            // for the rest of the iterations at a gain of 1e-10 of the value.
            // Nor is a gain worth going on for that changes the log-likelihood (the value ×
            // the bins' information) by less than [`LIKELIHOOD_GAIN_FLOOR`]: along a flat
            // valley (a slope's break against the slope itself) the fit otherwise crawls at a
            // hundred-thousandth per step to its iteration limit, moving nothing by a standard
            // error.
            let floor = (1e-9 * self.current.value.abs().max(1.0))
                .max(LIKELIHOOD_GAIN_FLOOR / problem.estimate.information_per_bin());
            improved = change > 1e-7 && expected_gain > floor;
            break;
        }
        improved
    }
}

/// The Levenberg–Marquardt step at `p` with damping `mu` (information `fisher`, gradient
/// `grad`), the problem's held parameters and those on the edge of their range that it would
/// push beyond held fixed (else the clamp undoes most of the step and the rest crawls); `None`
/// where the damped system is singular.
fn held_step(
    problem: &Problem,
    ranges: &[(f64, f64)],
    p: &[f64],
    fisher: &DMatrix<f64>,
    grad: &[f64],
    mu: f64,
) -> Option<nalgebra::DVector<f64>> {
    let n = problem.parameters();
    let at_edge = |i: usize, direction: f64| edge(ranges[i], p[i]) * direction > 0.0;
    let mut held: Vec<bool> = (0..n)
        .map(|i| problem.held(i) || at_edge(i, -grad[i]) || problem.break_is_idle(p, i))
        .collect();
    loop {
        let mut damped = fisher.clone();
        let mut rhs = nalgebra::DVector::from_iterator(n, grad.iter().map(|g| -g));
        for i in 0..n {
            damped[(i, i)] += mu * fisher[(i, i)].max(1e-12);
            if held[i] {
                damped.row_mut(i).fill(0.0);
                damped.column_mut(i).fill(0.0);
                damped[(i, i)] = 1.0;
                rhs[i] = 0.0;
            }
        }
        let mut step = damped.lu().solve(&rhs)?;
        // Exactly: the solve leaves rounding in the held rows.
        (0..n).filter(|&i| held[i]).for_each(|i| step[i] = 0.0);
        let pushed: Vec<usize> = (0..n)
            .filter(|&i| !held[i] && at_edge(i, step[i]))
            .collect();
        if pushed.is_empty() {
            return Some(step);
        }
        pushed.into_iter().for_each(|i| held[i] = true);
    }
}

/// `step` scaled down so that no parameter moves further than its [`Problem::max_step`].
///
/// A direction the spectra hardly see (the low-pass corner far above the band) has almost no
/// information, so its step can be thousands: it is capped. Noise levels may move further: a
/// level far below the channel's power changes nothing (its step gains nothing until it is on
/// its floor), and capped like the car's parameters it would walk down for dozens of
/// iterations, everything else's steps scaled down with it.
fn capped_step(problem: &Problem, step: nalgebra::DVector<f64>) -> nalgebra::DVector<f64> {
    let shrink = (0..problem.parameters())
        .map(|i| problem.max_step(i) / step[i].abs().max(1e-300))
        .fold(1.0, f64::min);
    step.scale(shrink)
}

/// Spectra `[(bin·l + a)·l + b]` in the channels scaled by `scale`.
pub(super) fn scaled(raw: &[C], scale: &[f64]) -> Vec<C> {
    let l = scale.len();
    raw.iter()
        .enumerate()
        .map(|(i, v)| v * scale[(i / l) % l] * scale[i % l])
        .collect()
}
