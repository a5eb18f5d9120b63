//! Covariance-driven stochastic subspace identification (paper §3.1): block Toeplitz matrix of
//! output correlations, its SVD, and for every model order the system matrices (A, C) and their
//! poles and mode shapes.
//!
//! With i block rows and l channels the Toeplitz matrix T (i·l × i·l) holds R_{i+r−c} in block
//! (r, c), and factors as T = O·Γ with O = [C; CA; …; CA^{i−1}] the observability matrix. From the
//! SVD T = U·S·Vᵀ, O_n = U_n·S_n^{1/2} for order n; A_n solves O_n↑·A_n = O_n↓ (O without its
//! last / first block row) in the least-squares sense, C_n is O_n's first block row. A_n is
//! similar to B_n = (U_n↑)⁺·U_n↓, and one QR factorisation U↑ = Q·R serves every order (the
//! multi-order scheme of Döhler & Mevel): U_n↑ = Q_n·R_n, so B_n = R_n⁻¹·(QᵀU↓)_n, which is
//! similar to the leading n × n block of the single matrix M = (QᵀU↓)·R⁻¹.
//!
//! Each order's eigenproblem is solved by [`super::eigen`]: eigenvalues by an eigenvalues-only
//! QR iteration, eigenvectors by inverse iteration, both on M_n's Hessenberg form.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par};
use nalgebra::Complex;

use super::ModalError;
use super::correlation::Correlations;
use super::eigen::{Hessenberg, Scratch};

/// A pivot of U↑'s QR below this fraction of the largest marks its leading columns as dependent
/// (chosen: about where a Cholesky factorisation of U↑ᵀU↑ would fail in double precision).
const PIVOT_TOLERANCE: f64 = 1e-8;

/// Tuning of the identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsiParams {
    /// Block rows i of the Toeplitz matrix: it uses lags 1 … 2i − 1.
    pub block_rows: usize,
    /// Lowest model order.
    pub min_order: usize,
    /// Highest model order (at most (block rows − 1) × channels).
    pub max_order: usize,
    /// Step between the model orders.
    pub order_step: usize,
    /// Lags skipped before the Toeplitz matrix starts: block (r, c) holds R_{offset+i+r−c}.
    /// Zero is classic covariance SSI; see [`super::road`] for why a road needs more.
    pub lag_offset: usize,
}

impl Default for SsiParams {
    fn default() -> Self {
        Self {
            block_rows: 40,
            min_order: 2,
            max_order: 80,
            order_step: 2,
            lag_offset: 0,
        }
    }
}

/// One pole of one model order.
#[derive(Debug, Clone, PartialEq)]
pub struct Pole {
    /// The model order.
    pub order: usize,
    /// Continuous-time eigenvalue, 1/s.
    pub lambda: Complex<f64>,
    /// Natural frequency |λ|/2π, Hz.
    pub frequency_hz: f64,
    /// Damping ratio −Re(λ)/|λ|.
    pub damping_ratio: f64,
    /// Mode shape on the measured channels, scaled so its largest component is 1 (real).
    pub shape: Vec<Complex<f64>>,
}

/// Poles of every model order.
#[derive(Debug, Clone, PartialEq)]
pub struct SsiResult {
    /// Each model order with its poles (one per conjugate pair), by ascending frequency.
    pub orders: Vec<(usize, Vec<Pole>)>,
    /// The Toeplitz matrix's singular values, largest first.
    pub singular_values: Vec<f64>,
    /// Orders left out because no eigenvalue solver converged on them (the diagram goes on
    /// without them).
    pub skipped_orders: Vec<usize>,
}

/// Runs SSI on averaged correlations sampled at `rate_hz`.
pub fn identify_poles(
    corr: &Correlations,
    rate_hz: f64,
    p: &SsiParams,
) -> Result<SsiResult, ModalError> {
    let max_order = checked_max_order(corr, p)?;
    let l = corr.channels;
    let (u, singular_values) = toeplitz_svd(corr, p)?;
    let (m_t, w_t) = multi_order_matrices(&u, l, max_order);
    let usable = m_t.nrows();
    let mut orders = Vec::new();
    let mut skipped_orders = Vec::new();
    let mut n = p.min_order;
    while n <= usable {
        if singular_values[n - 1] <= singular_values[0] * 1e-13 {
            break;
        }
        match order_poles(n, &m_t, &w_t, l, rate_hz) {
            Some(poles) => orders.push((n, poles)),
            None => skipped_orders.push(n),
        }
        n += p.order_step;
    }
    Ok(SsiResult {
        orders,
        singular_values,
        skipped_orders,
    })
}

/// The highest model order `p` allows on `corr` (at most the Toeplitz matrix's rows less one
/// block row), or why `p` does not fit the correlations: too few lags for its block rows, or
/// an empty range of orders.
fn checked_max_order(corr: &Correlations, p: &SsiParams) -> Result<usize, ModalError> {
    let (i, l) = (p.block_rows, corr.channels);
    let last_lag = p.lag_offset + 2 * i - 1;
    if corr.max_lag < last_lag {
        return Err(ModalError::Params(format!(
            "{i} block rows from lag offset {} need correlations to lag {last_lag}, got {}",
            p.lag_offset, corr.max_lag
        )));
    }
    let rows = i * l;
    let max_order = p.max_order.min(rows - l);
    if p.min_order == 0 || p.min_order > max_order || p.order_step == 0 {
        return Err(ModalError::Params(format!(
            "orders {}..={} step {} with {} Toeplitz rows",
            p.min_order, p.max_order, p.order_step, rows
        )));
    }
    Ok(max_order)
}

/// The block Toeplitz matrix of `corr`'s lags from `p`, and its left singular vectors U and
/// singular values (largest first) only: V is never used. An error where the SVD fails or the
/// correlations are zero or not finite.
fn toeplitz_svd(corr: &Correlations, p: &SsiParams) -> Result<(Mat<f64>, Vec<f64>), ModalError> {
    let (i, l) = (p.block_rows, corr.channels);
    let rows = i * l;
    let toeplitz = Mat::<f64>::from_fn(rows, rows, |r, c| {
        corr.at(p.lag_offset + i + r / l - c / l, r % l, c % l)
    });
    let mut u = Mat::<f64>::zeros(rows, rows);
    let mut s = faer::diag::Diag::<f64>::zeros(rows);
    let scratch = svd::svd_scratch::<f64>(
        rows,
        rows,
        svd::ComputeSvdVectors::Thin,
        svd::ComputeSvdVectors::No,
        Par::Seq,
        Default::default(),
    );
    svd::svd(
        toeplitz.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        None,
        Par::Seq,
        MemStack::new(&mut MemBuffer::new(scratch)),
        Default::default(),
    )
    .map_err(|e| ModalError::Numerical(format!("SVD of the Toeplitz matrix: {e:?}")))?;
    let s = s.column_vector();
    let singular_values: Vec<f64> = (0..rows).map(|k| s[k]).collect();
    if !(singular_values[0] > 0.0 && singular_values[0].is_finite()) {
        return Err(ModalError::Numerical(
            "the correlations are zero or not finite".into(),
        ));
    }
    Ok((u, singular_values))
}

/// Mᵀ and Wᵀ of the multi-order scheme from U's leading `max_order` columns (l channels): M =
/// (QᵀU↓)·R⁻¹, whose leading n × n block is similar to order n's system matrix, and W =
/// U_top·R⁻¹, which maps an eigenvector w of M_n to its mode shape W_n·w (R⁻¹ is upper
/// triangular, so W_n is W's leading columns). Both are cut to the orders whose columns of U↑
/// are independent (Mᵀ's size is that count).
fn multi_order_matrices(u: &Mat<f64>, l: usize, max_order: usize) -> (Mat<f64>, Mat<f64>) {
    let rows = u.nrows();
    let u_up = u.subrows(0, rows - l).subcols(0, max_order);
    let u_down = u.subrows(l, rows - l).subcols(0, max_order);
    let qr = u_up.qr();
    let r = qr.thin_R();
    let largest_pivot = (0..max_order).map(|k| r[(k, k)].abs()).fold(0.0, f64::max);
    // U↑'s leading columns stop being independent once a pivot of R vanishes: the orders beyond
    // carry no more information, so the diagram ends there.
    let usable = (0..max_order)
        .take_while(|&k| r[(k, k)].abs() > PIVOT_TOLERANCE * largest_pivot)
        .count();
    let r = r.submatrix(0, 0, usable, usable);
    // Mᵀ and Wᵀ, from Rᵀ·Mᵀ = (QᵀU↓)ᵀ and Rᵀ·Wᵀ = U_topᵀ.
    let mut m_t = (qr.compute_thin_Q().transpose() * u_down)
        .submatrix(0, 0, usable, usable)
        .transpose()
        .to_owned();
    solve_lower_triangular_in_place(r.transpose(), m_t.as_mut(), Par::Seq);
    let mut w_t = u.subrows(0, l).subcols(0, usable).transpose().to_owned();
    solve_lower_triangular_in_place(r.transpose(), w_t.as_mut(), Par::Seq);
    (m_t, w_t)
}

/// The poles of model order `n` (one per conjugate pair, by ascending frequency) from M_n and
/// W_n (`m_t`, `w_t` as [`multi_order_matrices`] gives them) at `rate_hz`; `None` where no
/// eigenvalue solver converged on M_n. Poles whose shape or eigenvalue is not finite are left
/// out.
fn order_poles(
    n: usize,
    m_t: &Mat<f64>,
    w_t: &Mat<f64>,
    l: usize,
    rate_hz: f64,
) -> Option<Vec<Pole>> {
    let hess = Hessenberg::new(n, |r, c| m_t[(c, r)]);
    let values = hess.eigenvalues_or_schur()?;
    // Shapes of H's eigenvectors y: W_n·P·y.
    let mut wp: Vec<Vec<f64>> = (0..l)
        .map(|ch| (0..n).map(|j| w_t[(j, ch)]).collect())
        .collect();
    hess.times_basis(&mut wp);
    let mut poles = Vec::new();
    let mut scratch = Scratch::default();
    for mu in values.into_iter().filter(|v| v.im > 0.0) {
        let x = hess.eigenvector(mu, &mut scratch);
        let lambda = mu.ln() * rate_hz;
        let raw: Vec<Complex<f64>> = (0..l)
            .map(|ch| x.iter().zip(&wp[ch]).map(|(v, w)| v * *w).sum())
            .collect();
        let big = *raw
            .iter()
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .expect("channels");
        if !(big.norm() > 0.0 && big.norm().is_finite() && lambda.re.is_finite()) {
            continue;
        }
        poles.push(Pole {
            order: n,
            lambda,
            frequency_hz: lambda.norm() / (2.0 * std::f64::consts::PI),
            damping_ratio: -lambda.re / lambda.norm(),
            shape: raw.iter().map(|v| v / big).collect(),
        });
    }
    poles.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    Some(poles)
}

/// Modal assurance criterion |φᴴψ|² / (φᴴφ·ψᴴψ): 1 for collinear shapes, 0 for orthogonal ones.
pub fn mac(a: &[Complex<f64>], b: &[Complex<f64>]) -> f64 {
    let cross: Complex<f64> = a.iter().zip(b).map(|(x, y)| x.conj() * y).sum();
    let na: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let nb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    if na == 0.0 || nb == 0.0 {
        0.0
    } else {
        cross.norm_sqr() / (na * nb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Output of a known discrete-time system driven by white noise: two modes (f, ζ) realised
    /// exactly at the sampling rate, observed on three channels with a little white noise.
    fn synthetic(modes: &[(f64, f64)], rate: f64, n: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut gauss = move || {
            let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let dt = 1.0 / rate;
        // Each mode as a real 2×2 block with eigenvalues e^{λ·dt}.
        let blocks: Vec<[f64; 4]> = modes
            .iter()
            .map(|&(f, z)| {
                let w = 2.0 * std::f64::consts::PI * f;
                let lam = Complex::new(-z * w, w * (1.0 - z * z).sqrt());
                let mu = (lam * dt).exp();
                [mu.re, -mu.im, mu.im, mu.re]
            })
            .collect();
        let c = [
            [1.0, 0.3, 0.5, -0.2],
            [0.4, -0.7, 1.0, 0.6],
            [-0.3, 0.2, 0.8, 0.9],
        ];
        let mut x = vec![0.0; 2 * modes.len()];
        let mut out: Vec<Vec<f64>> = (0..3).map(|_| Vec::with_capacity(n)).collect();
        for _ in 0..n {
            for (ch, row) in c.iter().enumerate() {
                let y: f64 = row.iter().zip(&x).map(|(a, b)| a * b).sum();
                out[ch].push(y + 0.02 * gauss());
            }
            let mut next = vec![0.0; x.len()];
            for (m, b) in blocks.iter().enumerate() {
                let (p, q) = (x[2 * m], x[2 * m + 1]);
                next[2 * m] = b[0] * p + b[1] * q + gauss();
                next[2 * m + 1] = b[2] * p + b[3] * q + gauss();
            }
            x = next;
        }
        out
    }

    #[test]
    fn recovers_the_poles_of_a_known_system() {
        let modes = [(1.5, 0.05), (5.0, 0.1)];
        let data = synthetic(&modes, 50.0, 100_000, 1);
        let corr = Correlations::of_segment(&data, 0..100_000, 39);
        let p = SsiParams {
            block_rows: 20,
            min_order: 4,
            max_order: 4,
            order_step: 2,
            lag_offset: 0,
        };
        let r = identify_poles(&corr, 50.0, &p).unwrap();
        let poles = &r.orders[0].1;
        assert_eq!(poles.len(), 2, "{poles:?}");
        for ((f, z), pole) in modes.iter().zip(poles) {
            assert!((pole.frequency_hz / f - 1.0).abs() < 0.01, "{pole:?}");
            assert!((pole.damping_ratio / z - 1.0).abs() < 0.1, "{pole:?}");
        }
        // Order 4 explains the correlations: the fifth singular value is small.
        assert!(r.singular_values[4] < 0.05 * r.singular_values[3]);
    }

    #[test]
    fn mac_is_one_for_scaled_shapes_and_zero_for_orthogonal_ones() {
        let a = [Complex::new(1.0, 0.0), Complex::new(0.0, 2.0)];
        let b = a.map(|v| v * Complex::new(0.3, -1.2));
        assert!((mac(&a, &b) - 1.0).abs() < 1e-12);
        assert!(mac(&a, &[Complex::new(0.0, 2.0), Complex::new(1.0, 0.0)]) < 1e-12);
    }
}
