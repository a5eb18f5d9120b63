//! Testing a Gaussian departure from a baseline against single-fault hypotheses: the
//! generalised likelihood ratio (GLR) of "one parameter changed by an unknown amount" against
//! "nothing changed", each hypothesis with the degree that explains the departure best.
//!
//! The departure d (measured − baseline) has covariance Σ (the measurement's plus the
//! baseline's). Hypothesis k says d = r_k(δ) + noise, with r_k the departure a fault of log-size δ
//! gives (linear for the corner ratios the road-model fit gives, r_k(δ) = δ·e_k; through the
//! reference model's modes for the modal signature). Its statistic is the fall of the Mahalanobis
//! distance from δ = 0 to the best δ, T_k = d'Σ⁻¹d − min_δ (d − r_k(δ))'Σ⁻¹(d − r_k(δ)), χ² with one
//! degree of freedom when nothing changed (exactly for a linear r_k, to first order otherwise).

use nalgebra::{DMatrix, DVector};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Log-degrees a hypothesis may take: a part at 5 % of nominal to one 3 × stiffer.
const DEGREE_RANGE: (f64, f64) = (-3.0, 1.1);
/// Gauss–Newton steps on a hypothesis' degree (the modal signature's response is smooth: 4–6
/// steps reach 1e-8 of the distance).
const DEGREE_ITERATIONS: usize = 12;

/// A departure from the baseline and how it scatters.
#[derive(Debug, Clone)]
pub struct Departure {
    /// The departure d: measured − baseline.
    pub d: DVector<f64>,
    /// Σ, the covariance of `d` (the measurement's plus the baseline's).
    pub covariance: DMatrix<f64>,
}

/// One hypothesis tested: the degree that fits best (log-size, with its standard error from the
/// curvature there) and the statistic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tested {
    /// The best degree: the part's log-ratio to the baseline (a linear or secant hypothesis' own
    /// units, e.g. kg for a load).
    pub log_degree: f64,
    /// Standard error of `log_degree`, from the curvature at the best (infinite where there is
    /// none).
    pub log_degree_std: f64,
    /// The GLR statistic T_k: the fall of the Mahalanobis distance from size 0 to the best (≥ 0).
    pub statistic: f64,
}

/// The departure's weight: Σ's pseudo-inverse over the entries whose variance is finite and
/// positive (an entry with infinite variance says nothing; one with none is exact), and the rank
/// it has.
#[derive(Debug, Clone)]
pub struct Weighted {
    keep: Vec<usize>,
    information: DMatrix<f64>,
    d: DVector<f64>,
    /// The rank of Σ over the entries kept: [`Self::chi_square`]'s degrees of freedom.
    pub rank: usize,
}

impl Weighted {
    /// The weight of `departure`; entries of infinite, zero or unknown variance, or whose
    /// departure is not finite, are dropped.
    pub fn new(departure: &Departure) -> Self {
        let n = departure.d.len();
        let keep: Vec<usize> = (0..n)
            .filter(|&i| {
                let v = departure.covariance[(i, i)];
                v.is_finite() && v > 0.0 && departure.d[i].is_finite()
            })
            .collect();
        let m = keep.len();
        if m == 0 {
            return Self {
                keep,
                information: DMatrix::zeros(0, 0),
                d: DVector::zeros(0),
                rank: 0,
            };
        }
        let sub = DMatrix::from_fn(m, m, |a, b| departure.covariance[(keep[a], keep[b])]);
        // Standardised first, so one tolerance serves entries of any scale.
        let s = DVector::from_fn(m, |a, _| sub[(a, a)].sqrt());
        let corr = DMatrix::from_fn(m, m, |a, b| sub[(a, b)] / (s[a] * s[b]));
        let svd = corr.svd(true, true);
        let rank = svd.singular_values.iter().filter(|&&v| v > 1e-10).count();
        let inv_corr = svd
            .pseudo_inverse(1e-10)
            .unwrap_or_else(|_| DMatrix::zeros(m, m));
        let information = DMatrix::from_fn(m, m, |a, b| inv_corr[(a, b)] / (s[a] * s[b]));
        let d = DVector::from_fn(m, |a, _| departure.d[keep[a]]);
        Self {
            keep,
            information,
            d,
            rank,
        }
    }

    /// Whether entry `i` of the departure is weighed (its variance finite and positive).
    pub fn weighs(&self, i: usize) -> bool {
        self.keep.contains(&i)
    }

    fn restrict(&self, full: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(self.keep.len(), |a, _| full[self.keep[a]])
    }

    fn distance(&self, residual: &DVector<f64>) -> f64 {
        (residual.transpose() * &self.information * residual)[(0, 0)]
    }

    /// d'Σ⁻¹d: χ² with [`Self::rank`] degrees of freedom when nothing changed.
    pub fn chi_square(&self) -> f64 {
        self.distance(&self.d)
    }

    /// Hypothesis k with response `response(δ)` (the departure a fault of log-size δ gives; None
    /// where the model has no answer, e.g. an over-damped car): its best degree by Gauss–Newton
    /// from δ = 0 within [`DEGREE_RANGE`].
    pub fn test(&self, response: &dyn Fn(f64) -> Option<DVector<f64>>) -> Option<Tested> {
        let h = 1e-4;
        let at = |delta: f64| -> Option<(DVector<f64>, DVector<f64>)> {
            let r0 = self.restrict(&response(delta)?);
            let r1 = self.restrict(&response(delta + h)?);
            Some((r0.clone(), (r1 - r0) / h))
        };
        let base = self.chi_square();
        let mut delta = 0.0;
        let mut best = base;
        let mut slope_info = 0.0;
        for _ in 0..DEGREE_ITERATIONS {
            let (r, j) = at(delta)?;
            let info = (j.transpose() * &self.information * &j)[(0, 0)];
            slope_info = info;
            if info.is_nan() || info <= 0.0 {
                break;
            }
            let residual = &self.d - &r;
            let score = (j.transpose() * &self.information * &residual)[(0, 0)];
            let next = (delta + score / info).clamp(DEGREE_RANGE.0, DEGREE_RANGE.1);
            let moved = (next - delta).abs();
            let (r_next, _) = at(next)?;
            let distance = self.distance(&(&self.d - &r_next));
            if distance > best && moved > 1e-12 {
                // Gauss–Newton overshot on a curved response: halve back once, else stop.
                let mid = 0.5 * (delta + next);
                let (r_mid, _) = at(mid)?;
                let d_mid = self.distance(&(&self.d - &r_mid));
                if d_mid < best {
                    delta = mid;
                    best = d_mid;
                    continue;
                }
                break;
            }
            delta = next;
            best = distance.min(best);
            if moved < 1e-9 {
                break;
            }
        }
        Some(Tested {
            log_degree: delta,
            log_degree_std: if slope_info > 0.0 {
                slope_info.recip().sqrt()
            } else {
                f64::INFINITY
            },
            statistic: (base - best).max(0.0),
        })
    }
}

impl Weighted {
    /// A hypothesis whose departure is linear in its size, d = s·`column`, s within `range`:
    /// its best size (least squares in Σ⁻¹, clamped), the size's standard error and the
    /// statistic (the size and its error in [`Tested::log_degree`] and `log_degree_std`, in the
    /// column's units); None where the column is invisible to this departure's weight.
    pub fn test_linear(&self, column: &DVector<f64>, range: (f64, f64)) -> Option<Tested> {
        let g = self.restrict(column);
        let wg = &self.information * &g;
        let info = g.dot(&wg);
        if !(info.is_finite() && info > 0.0) {
            return None;
        }
        let size = (wg.dot(&self.d) / info).clamp(range.0, range.1);
        let base = self.chi_square();
        Some(Tested {
            log_degree: size,
            log_degree_std: info.recip().sqrt(),
            statistic: (base - self.distance(&(&self.d - &g * size))).max(0.0),
        })
    }
}

impl Weighted {
    /// A hypothesis whose response is costly to evaluate (a fit per size): Gauss–Newton on its
    /// size as `search` says, the Jacobian first `slope` and then the secant through the last
    /// two sizes tried. Its statistic is that of the best size evaluated; the size's error is
    /// the last Jacobian's.
    pub fn test_secant(
        &self,
        response: &dyn Fn(f64) -> Option<DVector<f64>>,
        slope: &DVector<f64>,
        search: SecantSearch,
    ) -> Option<Tested> {
        let SecantSearch {
            start,
            range,
            evaluations,
            tolerance,
            max_step,
        } = search;
        let base = self.chi_square();
        let mut size = start.clamp(range.0, range.1);
        let mut jacobian = self.restrict(slope);
        let mut r = self.restrict(&response(size)?);
        let mut best = (self.distance(&(&self.d - &r)), size);
        for _ in 1..evaluations {
            let wj = &self.information * &jacobian;
            let info = jacobian.dot(&wj);
            if !(info.is_finite() && info > 0.0) {
                break;
            }
            let step = (wj.dot(&(&self.d - &r)) / info).clamp(-max_step, max_step);
            let next = (size + step).clamp(range.0, range.1);
            if (next - size).abs() < tolerance {
                break;
            }
            let r_next = self.restrict(&response(next)?);
            jacobian = (&r_next - &r) / (next - size);
            (size, r) = (next, r_next);
            let distance = self.distance(&(&self.d - &r));
            if distance < best.0 {
                best = (distance, size);
            }
        }
        let info = jacobian.dot(&(&self.information * &jacobian));
        Some(Tested {
            log_degree: best.1,
            log_degree_std: if info > 0.0 {
                info.recip().sqrt()
            } else {
                f64::INFINITY
            },
            statistic: (base - best.0).max(0.0),
        })
    }
}

/// How [`Weighted::test_secant`] searches: from `start` within `range`, at most `evaluations`
/// responses or until a step is under `tolerance`, each step at most `max_step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecantSearch {
    /// The first size tried, in the hypothesis' units.
    pub start: f64,
    /// The sizes allowed, (low, high).
    pub range: (f64, f64),
    /// The most responses evaluated (the first at `start` included).
    pub evaluations: usize,
    /// A step smaller than this ends the search.
    pub tolerance: f64,
    /// The largest step taken.
    pub max_step: f64,
}

/// The upper-tail probability of χ² with `dof` degrees of freedom.
pub fn chi_square_p(statistic: f64, dof: usize) -> f64 {
    if dof == 0 {
        return 1.0;
    }
    ChiSquared::new(dof as f64).map_or(f64::NAN, |c| c.sf(statistic.max(0.0)))
}

/// The χ² value with `dof` degrees of freedom exceeded with probability `p`.
pub fn chi_square_quantile(p: f64, dof: usize) -> f64 {
    if dof == 0 {
        return 0.0;
    }
    ChiSquared::new(dof as f64).map_or(f64::NAN, |c| c.inverse_cdf(1.0 - p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        // Box–Muller from two uniforms.
        let (u1, u2): (f64, f64) = (rng.random::<f64>().max(f64::MIN_POSITIVE), rng.random());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Correlated Gaussian departures of known covariance: the single-parameter statistic is χ²
    /// with one degree of freedom under no change (its 95 % quantile exceeded in 5 % of draws),
    /// and a change of one parameter is found with its size.
    #[test]
    fn the_statistic_is_chi_square_and_finds_the_changed_parameter() {
        let n = 6;
        let l = DMatrix::from_fn(n, n, |i, j| {
            if j > i {
                0.0
            } else if i == j {
                0.05
            } else {
                0.02 * ((i + 2 * j) as f64).sin()
            }
        });
        let covariance = &l * l.transpose();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let draws = 4000;
        let threshold = chi_square_quantile(0.05, 1);
        let mut exceed = 0;
        let mut found = 0;
        for _ in 0..draws {
            let z = DVector::from_fn(n, |_, _| normal(&mut rng));
            let noise = &l * z;
            let healthy = Weighted::new(&Departure {
                d: noise.clone(),
                covariance: covariance.clone(),
            });
            let t = healthy
                .test(&|delta| Some(DVector::from_fn(n, |i, _| if i == 2 { delta } else { 0.0 })))
                .unwrap();
            exceed += usize::from(t.statistic > threshold);
            let mut d = noise;
            d[4] += -0.3;
            let faulted = Weighted::new(&Departure {
                d,
                covariance: covariance.clone(),
            });
            let tested: Vec<Tested> = (0..n)
                .map(|k| {
                    faulted
                        .test(&|delta| {
                            Some(DVector::from_fn(n, |i, _| if i == k { delta } else { 0.0 }))
                        })
                        .unwrap()
                })
                .collect();
            let best = (0..n)
                .max_by(|&a, &b| tested[a].statistic.total_cmp(&tested[b].statistic))
                .unwrap();
            if best == 4 && (tested[4].log_degree + 0.3).abs() < 4.0 * tested[4].log_degree_std {
                found += 1;
            }
        }
        let rate = exceed as f64 / draws as f64;
        // 4000 draws: the rate's standard error is 0.0034.
        assert!((rate - 0.05).abs() < 0.012, "false-alarm rate {rate}");
        assert!(
            found as f64 > 0.99 * draws as f64,
            "found {found} of {draws}"
        );
    }

    /// A curved response (the degree enters through an exponential) is followed to its best
    /// degree, and entries of infinite variance are left out rather than poisoning the weight.
    #[test]
    fn a_curved_response_reaches_its_degree() {
        let covariance =
            DMatrix::from_diagonal(&DVector::from_vec(vec![1e-4, 1e-4, f64::INFINITY]));
        let truth = -0.5f64;
        let response = |delta: f64| {
            Some(DVector::from_vec(vec![
                delta.exp() - 1.0,
                0.5 * (2.0 * delta).exp() - 0.5,
                1e9,
            ]))
        };
        let d = response(truth).unwrap();
        let w = Weighted::new(&Departure { d, covariance });
        assert_eq!(w.rank, 2);
        let t = w.test(&response).unwrap();
        assert!((t.log_degree - truth).abs() < 1e-6, "{t:?}");
        assert!((t.statistic - w.chi_square()).abs() < 1e-6 * w.chi_square());
    }

    /// The secant test follows a saturating response (a load's, in kilograms) from the size a
    /// straight-line response gave to the true size within a few evaluations; the linear test
    /// on that straight line misses it by more than 10 kg.
    #[test]
    fn the_secant_reaches_a_saturating_response_from_its_first_order_slope() {
        let covariance = DMatrix::from_diagonal(&DVector::from_vec(vec![1e-6, 4e-6, 1e-6]));
        let direction = DVector::from_vec(vec![1.0, -0.5, 0.2]);
        // Slope 1e-3 per kg at zero, less than half of it by 100 kg.
        let response = |m: f64| Some(&direction * (0.1 * (m / 100.0).tanh()));
        let truth = 80.0;
        let d = response(truth).unwrap();
        let w = Weighted::new(&Departure { d, covariance });
        let slope = &direction * 1e-3;
        let linear = w.test_linear(&slope, (-1000.0, 1000.0)).unwrap();
        assert!((linear.log_degree - truth).abs() > 10.0, "{linear:?}");
        let calls = std::cell::Cell::new(0);
        let counted = |m: f64| {
            calls.set(calls.get() + 1);
            response(m)
        };
        let t = w
            .test_secant(
                &counted,
                &slope,
                SecantSearch {
                    start: linear.log_degree,
                    range: (-1000.0, 1000.0),
                    evaluations: 8,
                    tolerance: 0.01,
                    max_step: 50.0,
                },
            )
            .unwrap();
        assert!((t.log_degree - truth).abs() < 0.1, "{t:?}");
        assert!((t.statistic - w.chi_square()).abs() < 1e-6 * w.chi_square());
        assert!(calls.get() <= 8, "{} evaluations", calls.get());
    }

    /// Nothing of finite variance: nothing to weigh, and no panic (ACS-SSI modes without
    /// uncertainties gave this).
    #[test]
    fn a_departure_with_nothing_known_weighs_nothing() {
        let w = Weighted::new(&Departure {
            d: DVector::from_vec(vec![0.1, 0.2]),
            covariance: DMatrix::from_diagonal(&DVector::from_vec(vec![f64::INFINITY, f64::NAN])),
        });
        assert_eq!(w.rank, 0);
        assert_eq!(w.chi_square(), 0.0);
        let t = w.test(&|delta| Some(DVector::from_vec(vec![delta, delta])));
        assert!(t.is_none_or(|t| t.statistic == 0.0), "{t:?}");
    }

    #[test]
    fn quantiles_and_tails_agree() {
        for dof in [1, 6, 12] {
            let q = chi_square_quantile(0.01, dof);
            assert!((chi_square_p(q, dof) - 0.01).abs() < 1e-9);
        }
        // Tables: χ²₁(0.95) = 3.841, χ²₁₂(0.95) = 21.026.
        assert!((chi_square_quantile(0.05, 1) - 3.841).abs() < 1e-3);
        assert!((chi_square_quantile(0.05, 12) - 21.026).abs() < 1e-3);
    }
}
