//! Eigenvalues and eigenvectors of the small dense real matrices SSI solves once per model order
//! ([`super::ssi`]): Householder reduction to upper Hessenberg form, Francis double-shift QR for
//! the eigenvalues alone (updates kept to the unreduced block: no Schur form, no accumulated
//! basis), and each complex eigenvector by one step of inverse iteration on the Hessenberg matrix.
//!
//! Why not a library's: the identification runs 40 eigenproblems of orders 2…80 and has 30 ms
//! for all of it, of which nalgebra's real Schur decomposition or faer's eigenvalues took most;
//! here the QR sweeps never touch the converged part of the matrix (the timings:
//! docs/results/2026-12-22-constants.md#the-eigensolver). Checked against nalgebra's eigenvalues
//! and against A·v = μ·v in the tests.

use nalgebra::Complex;

type C = Complex<f64>;

/// QR sweeps allowed per eigenvalue before the iteration gives up (EISPACK's hqr allows 30;
/// chosen with its exceptional shifts every 10).
const SWEEPS_PER_EIGENVALUE: usize = 60;

/// A real n × n matrix reduced to upper Hessenberg form H = Pᵀ·A·P, P = P₀·P₁·…, each Pₖ a
/// Householder reflector I − τ·v·vᵀ acting on rows/columns k + 1 … n − 1.
#[derive(Debug, Clone)]
pub struct Hessenberg {
    n: usize,
    /// H, row-major.
    h: Vec<f64>,
    /// Per reflector: τ and v (v's first entry belongs to row k + 1).
    reflectors: Vec<(f64, Vec<f64>)>,
    /// Largest |entry| of H.
    norm: f64,
}

impl Hessenberg {
    /// Reduces the n × n matrix `a(r, c)`.
    pub fn new(n: usize, a: impl Fn(usize, usize) -> f64) -> Self {
        let mut h: Vec<f64> = (0..n * n).map(|i| a(i / n, i % n)).collect();
        let mut reflectors = Vec::with_capacity(n.saturating_sub(2));
        let mut sums = vec![0.0; n];
        for k in 0..n.saturating_sub(2) {
            let mut v: Vec<f64> = (k + 1..n).map(|r| h[r * n + k]).collect();
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm == 0.0 {
                reflectors.push((0.0, v));
                continue;
            }
            let alpha = if v[0] > 0.0 { -norm } else { norm };
            v[0] -= alpha;
            let vv: f64 = v.iter().map(|x| x * x).sum();
            let tau = 2.0 / vv;
            // From the left, rows k + 1 …: row ← row − τ·v_r·(vᵀ·rows) (columns k … n − 1).
            let s = &mut sums[k..];
            s.iter_mut().for_each(|x| *x = 0.0);
            for (i, vi) in v.iter().enumerate() {
                let row = &h[(k + 1 + i) * n + k..(k + 2 + i) * n];
                s.iter_mut().zip(row).for_each(|(x, a)| *x += vi * a);
            }
            for (i, vi) in v.iter().enumerate() {
                let row = &mut h[(k + 1 + i) * n + k..(k + 2 + i) * n];
                row.iter_mut()
                    .zip(s.iter())
                    .for_each(|(a, x)| *a -= tau * vi * x);
            }
            // From the right, every row: columns k + 1 … n − 1.
            for r in 0..n {
                let row = &mut h[r * n + k + 1..(r + 1) * n];
                let d: f64 = row.iter().zip(&v).map(|(a, b)| a * b).sum();
                row.iter_mut().zip(&v).for_each(|(a, b)| *a -= tau * d * b);
            }
            h[(k + 1) * n + k] = alpha;
            for r in k + 2..n {
                h[r * n + k] = 0.0;
            }
            reflectors.push((tau, v));
        }
        let norm = h.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        Self {
            n,
            h,
            reflectors,
            norm,
        }
    }

    #[cfg(test)]
    fn at(&self, r: usize, c: usize) -> f64 {
        self.h[r * self.n + c]
    }

    /// Rows of `w` (each of length n) times P: what maps an eigenvector of H to `w`·(one of A).
    pub fn times_basis(&self, w: &mut [Vec<f64>]) {
        for (k, (tau, v)) in self.reflectors.iter().enumerate() {
            for row in w.iter_mut() {
                let part = &mut row[k + 1..];
                let d: f64 = part.iter().zip(v).map(|(a, b)| a * b).sum();
                part.iter_mut().zip(v).for_each(|(a, b)| *a -= tau * d * b);
            }
        }
    }

    /// All n eigenvalues: this module's QR where it converges, else nalgebra's real Schur
    /// decomposition of H (the fast sweep can cycle on a rare matrix despite its exceptional
    /// shifts); `None` if neither does.
    pub fn eigenvalues_or_schur(&self) -> Option<Vec<C>> {
        self.eigenvalues().or_else(|| {
            let h = nalgebra::DMatrix::from_row_slice(self.n, self.n, &self.h);
            nalgebra::linalg::Schur::try_new(h, f64::EPSILON, 100 * self.n.max(10))
                .map(|s| s.complex_eigenvalues().iter().copied().collect())
        })
    }

    /// All n eigenvalues (complex pairs as conjugates), or None when the QR iteration did not
    /// converge.
    pub fn eigenvalues(&self) -> Option<Vec<C>> {
        let n = self.n;
        let mut qr = FrancisQr {
            n,
            h: self.h.clone(),
            norm: self.norm,
        };
        let mut out = Vec::with_capacity(n);
        // Exceptional shifts are applied to the diagonal and accumulated here.
        let mut shift = 0.0;
        let mut hi = n as isize - 1;
        while hi >= 0 {
            let nn = hi as usize;
            let mut sweeps = 0;
            loop {
                let l = qr.unreduced_start(nn);
                let mut x = qr.at(nn, nn);
                if l == nn {
                    out.push(C::new(x + shift, 0.0));
                    hi -= 1;
                    break;
                }
                let mut y = qr.at(nn - 1, nn - 1);
                let mut w = qr.at(nn, nn - 1) * qr.at(nn - 1, nn);
                if l == nn - 1 {
                    push_pair(&mut out, x, y, w, shift);
                    hi -= 2;
                    break;
                }
                if sweeps == SWEEPS_PER_EIGENVALUE {
                    return None;
                }
                if sweeps > 0 && sweeps % 10 == 0 {
                    (x, y, w) = qr.exceptional_shift(nn, x, &mut shift);
                }
                sweeps += 1;
                let (m, first) = qr.bulge_start(l, nn, x, y, w);
                qr.double_shift_sweep(l, m, nn, first);
            }
        }
        Some(out)
    }

    /// An eigenvector of H for the eigenvalue `mu`: one step of inverse iteration, (H − μ·I)·y =
    /// L·e solved by Gaussian elimination with partial pivoting (which keeps the Hessenberg
    /// structure), a vanishing pivot replaced by ε·‖H‖ as LAPACK's hein does. Scaled to unit
    /// largest component. `scratch` is reused between calls.
    pub fn eigenvector(&self, mu: C, scratch: &mut Scratch) -> Vec<C> {
        let n = self.n;
        let tiny = f64::EPSILON * self.norm.max(f64::MIN_POSITIVE);
        // |re| + |im|, as LAPACK compares complex pivots.
        let size = |re: f64, im: f64| re.abs() + im.abs();
        let guarded = |re: f64, im: f64| {
            if size(re, im) < tiny {
                C::new(tiny, 0.0)
            } else {
                C::new(re, im)
            }
        };
        // U = H − μ·I, row-major, real and imaginary parts apart (so the row operations
        // vectorise); upper triangular after the elimination.
        let Scratch { re, im } = scratch;
        re.clear();
        re.extend_from_slice(&self.h);
        im.clear();
        im.resize(n * n, 0.0);
        for k in 0..n {
            re[k * n + k] -= mu.re;
            im[k * n + k] = -mu.im;
        }
        for k in 0..n.saturating_sub(1) {
            let (re_top, re_bottom) = re.split_at_mut((k + 1) * n);
            let (im_top, im_bottom) = im.split_at_mut((k + 1) * n);
            let (row_re, next_re) = (&mut re_top[k * n + k..], &mut re_bottom[k..n]);
            let (row_im, next_im) = (&mut im_top[k * n + k..], &mut im_bottom[k..n]);
            if size(next_re[0], next_im[0]) > size(row_re[0], row_im[0]) {
                row_re.swap_with_slice(next_re);
                row_im.swap_with_slice(next_im);
            }
            let pivot = guarded(row_re[0], row_im[0]);
            (row_re[0], row_im[0]) = (pivot.re, pivot.im);
            let f = C::new(next_re[0], next_im[0]) / pivot;
            (next_re[0], next_im[0]) = (0.0, 0.0);
            let rows = next_re[1..]
                .iter_mut()
                .zip(next_im[1..].iter_mut())
                .zip(row_re[1..].iter().zip(&row_im[1..]));
            for ((b_re, b_im), (a_re, a_im)) in rows {
                *b_re -= f.re * a_re - f.im * a_im;
                *b_im -= f.re * a_im + f.im * a_re;
            }
        }
        let (mut y_re, mut y_im) = (vec![1.0; n], vec![0.0; n]);
        for r in (0..n).rev() {
            let (row_re, row_im) = (
                &re[r * n + r + 1..(r + 1) * n],
                &im[r * n + r + 1..(r + 1) * n],
            );
            let (mut s_re, mut s_im) = (0.0, 0.0);
            for ((a_re, a_im), (b_re, b_im)) in row_re
                .iter()
                .zip(row_im)
                .zip(y_re[r + 1..].iter().zip(&y_im[r + 1..]))
            {
                s_re += a_re * b_re - a_im * b_im;
                s_im += a_re * b_im + a_im * b_re;
            }
            let v = C::new(y_re[r] - s_re, y_im[r] - s_im) / guarded(re[r * n + r], im[r * n + r]);
            (y_re[r], y_im[r]) = (v.re, v.im);
        }
        let mut y: Vec<C> = y_re
            .iter()
            .zip(&y_im)
            .map(|(&a, &b)| C::new(a, b))
            .collect();
        let big = y.iter().fold(0.0, |m: f64, v| m.max(v.norm_sqr())).sqrt();
        if big > 0.0 && big.is_finite() {
            y.iter_mut().for_each(|v| *v /= big);
        }
        y
    }
}

/// The eigenvalues of the trailing 2 × 2 block [[y, ·], [·, x]] whose off-diagonal product is
/// `w`, with the accumulated exceptional `shift` added back: a real pair (the second from their
/// product, which keeps it accurate) or a complex conjugate pair.
fn push_pair(out: &mut Vec<C>, x: f64, y: f64, w: f64, shift: f64) {
    let p = 0.5 * (y - x);
    let q = p * p + w;
    let z = q.abs().sqrt();
    let centre = x + shift;
    if q >= 0.0 {
        let z = p + z.copysign(p);
        out.push(C::new(centre + z, 0.0));
        out.push(C::new(
            if z != 0.0 { centre - w / z } else { centre + z },
            0.0,
        ));
    } else {
        out.push(C::new(centre + p, z));
        out.push(C::new(centre + p, -z));
    }
}

/// The Hessenberg matrix H (row-major, n × n, largest |entry| `norm`) as the Francis
/// double-shift QR iteration reduces it, updates kept to the unreduced block.
struct FrancisQr {
    n: usize,
    h: Vec<f64>,
    norm: f64,
}

impl FrancisQr {
    /// H's entry (r, c).
    fn at(&self, r: usize, c: usize) -> f64 {
        self.h[r * self.n + c]
    }

    /// The first row l of the unreduced block [l, nn]: the first negligible subdiagonal from the
    /// bottom, which is set to zero (0 where there is none).
    fn unreduced_start(&mut self, nn: usize) -> usize {
        let n = self.n;
        let mut l = nn;
        while l > 0 {
            let mut s = self.at(l - 1, l - 1).abs() + self.at(l, l).abs();
            if s == 0.0 {
                s = self.norm;
            }
            if self.at(l, l - 1).abs() <= f64::EPSILON * s {
                self.h[l * n + l - 1] = 0.0;
                break;
            }
            l -= 1;
        }
        l
    }

    /// An exceptional shift, which breaks a cycle of the standard one: `x` (H's entry (nn, nn))
    /// is taken off the diagonal of rows 0 … nn and added to `shift`; returns the shift's x, y
    /// and w to use instead of the trailing block's.
    fn exceptional_shift(&mut self, nn: usize, x: f64, shift: &mut f64) -> (f64, f64, f64) {
        let n = self.n;
        *shift += x;
        for i in 0..=nn {
            self.h[i * n + i] -= x;
        }
        let s = self.at(nn, nn - 1).abs() + self.at(nn - 1, nn - 2).abs();
        let x = 0.75 * s;
        (x, x, -0.4375 * s * s)
    }

    /// Where the bulge starts: the row m ≥ l from which two consecutive subdiagonals are small
    /// enough, and the first column (p, q, r) of the double shift's (H − σ₁)(H − σ₂) there,
    /// scaled, for shifts with sum x + y and product x·y − w.
    fn bulge_start(&self, l: usize, nn: usize, x: f64, y: f64, w: f64) -> (usize, [f64; 3]) {
        let mut m = nn - 2;
        let (mut p, mut q, mut r);
        loop {
            let z = self.at(m, m);
            let (rr, ss) = (x - z, y - z);
            p = (rr * ss - w) / self.at(m + 1, m) + self.at(m, m + 1);
            q = self.at(m + 1, m + 1) - z - rr - ss;
            r = self.at(m + 2, m + 1);
            let s = p.abs() + q.abs() + r.abs();
            p /= s;
            q /= s;
            r /= s;
            if m == l {
                break;
            }
            let u = self.at(m, m - 1).abs() * (q.abs() + r.abs());
            let v = p.abs() * (self.at(m - 1, m - 1).abs() + z.abs() + self.at(m + 1, m + 1).abs());
            if u <= f64::EPSILON * v {
                break;
            }
            m -= 1;
        }
        (m, [p, q, r])
    }

    /// One double-shift QR sweep over rows and columns m … nn of the unreduced block [l, nn],
    /// from the bulge's first column `first` ([`Self::bulge_start`]): each step's Householder
    /// reflector chases the bulge one row down.
    fn double_shift_sweep(&mut self, l: usize, m: usize, nn: usize, first: [f64; 3]) {
        let n = self.n;
        let h = &mut self.h;
        let at = |h: &[f64], r: usize, c: usize| h[r * n + c];
        let [mut p, mut q, mut r] = first;
        for i in m + 2..=nn {
            h[i * n + i - 2] = 0.0;
            if i != m + 2 {
                h[i * n + i - 3] = 0.0;
            }
        }
        for k in m..nn {
            let last = k == nn - 1;
            let mut scale = 1.0;
            if k != m {
                p = at(h, k, k - 1);
                q = at(h, k + 1, k - 1);
                r = if last { 0.0 } else { at(h, k + 2, k - 1) };
                scale = p.abs() + q.abs() + r.abs();
                if scale == 0.0 {
                    continue;
                }
                p /= scale;
                q /= scale;
                r /= scale;
            }
            let s = (p * p + q * q + r * r).sqrt().copysign(p);
            if s == 0.0 {
                continue;
            }
            if k == m {
                if l != m {
                    h[k * n + k - 1] = -at(h, k, k - 1);
                }
            } else {
                h[k * n + k - 1] = -s * scale;
            }
            p += s;
            let (xk, yk, zk) = (p / s, q / s, r / s);
            let (qk, rk) = (q / p, r / p);
            // Rows k … k + 2 (columns k … nn), then columns k … k + 2 (rows l … k + 3).
            let (upper, lower) = h.split_at_mut((k + 1) * n);
            let row0 = &mut upper[k * n + k..=k * n + nn];
            let (middle, bottom) = lower.split_at_mut(n);
            let row1 = &mut middle[k..=nn];
            if last {
                for (a, b) in row0.iter_mut().zip(row1.iter_mut()) {
                    let d = *a + qk * *b;
                    *b -= d * yk;
                    *a -= d * xk;
                }
            } else {
                let row2 = &mut bottom[k..=nn];
                for ((a, b), c) in row0.iter_mut().zip(row1.iter_mut()).zip(row2) {
                    let d = *a + qk * *b + rk * *c;
                    *c -= d * zk;
                    *b -= d * yk;
                    *a -= d * xk;
                }
            }
            let width = if last { 2 } else { 3 };
            for i in l..=nn.min(k + 3) {
                let cols = &mut h[i * n + k..i * n + k + width];
                let mut d = xk * cols[0] + yk * cols[1];
                if !last {
                    d += zk * cols[2];
                    cols[2] -= d * rk;
                }
                cols[1] -= d * qk;
                cols[0] -= d;
            }
        }
    }
}

/// Work space of [`Hessenberg::eigenvector`], kept between calls.
#[derive(Debug, Default)]
pub struct Scratch {
    re: Vec<f64>,
    im: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use rand::{RngExt, SeedableRng};

    fn random(n: usize, seed: u64) -> DMatrix<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5)
    }

    #[test]
    fn the_reduction_is_a_similarity_to_a_hessenberg_matrix() {
        for n in [1, 2, 3, 7, 24] {
            let a = random(n, n as u64);
            let hess = Hessenberg::new(n, |r, c| a[(r, c)]);
            let h = DMatrix::from_fn(n, n, |r, c| hess.at(r, c));
            for r in 0..n {
                for c in 0..r.saturating_sub(1) {
                    assert_eq!(h[(r, c)], 0.0, "n {n}: ({r}, {c}) below the subdiagonal");
                }
            }
            // P from the identity's rows: A·P = P·H.
            let mut rows: Vec<Vec<f64>> = (0..n)
                .map(|r| (0..n).map(|c| f64::from(u8::from(r == c))).collect())
                .collect();
            hess.times_basis(&mut rows);
            let p = DMatrix::from_fn(n, n, |r, c| rows[r][c]);
            let residual = (&a * &p - &p * &h).amax();
            assert!(residual < 1e-13 * n as f64, "n {n}: {residual}");
        }
    }

    #[test]
    fn eigenvalues_match_nalgebras_over_a_sweep_of_sizes() {
        for (n, seed) in [(1, 1), (2, 2), (3, 3), (4, 4), (9, 5), (30, 6), (80, 7)] {
            let a = random(n, seed);
            let mut ours = Hessenberg::new(n, |r, c| a[(r, c)]).eigenvalues().unwrap();
            let mut theirs: Vec<C> = a.complex_eigenvalues().iter().copied().collect();
            let key = |v: &C| (v.re, v.im);
            ours.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
            theirs.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
            assert_eq!(ours.len(), n);
            for (x, y) in ours.iter().zip(&theirs) {
                assert!((x - y).norm() < 1e-10, "n {n}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn eigenvectors_solve_the_eigenproblem_of_the_original_matrix() {
        let n = 40;
        let a = random(n, 11);
        let hess = Hessenberg::new(n, |r, c| a[(r, c)]);
        let complex: Vec<C> = hess
            .eigenvalues()
            .unwrap()
            .into_iter()
            .filter(|v| v.im > 0.0)
            .collect();
        assert!(complex.len() >= 5, "the test wants several complex pairs");
        // v = P·y, taking P's rows through `times_basis` on the identity.
        let mut rows: Vec<Vec<f64>> = (0..n)
            .map(|r| (0..n).map(|c| f64::from(u8::from(r == c))).collect())
            .collect();
        hess.times_basis(&mut rows);
        for mu in complex {
            let y = hess.eigenvector(mu, &mut Scratch::default());
            let v: Vec<C> = rows
                .iter()
                .map(|row| row.iter().zip(&y).map(|(p, yc)| yc * *p).sum())
                .collect();
            let norm = v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
            for r in 0..n {
                let av: C = (0..n).map(|c| v[c] * a[(r, c)]).sum();
                assert!((av - mu * v[r]).norm() < 1e-10 * norm, "μ {mu}, row {r}");
            }
        }
    }

    #[test]
    fn a_rotation_block_gives_its_exact_pair() {
        // Eigenvalues 0.9 ± 0.3i and 0.5 of a matrix with a known answer.
        let a = DMatrix::from_row_slice(3, 3, &[0.9, -0.3, 0.0, 0.3, 0.9, 0.0, 0.2, 0.1, 0.5]);
        let values = Hessenberg::new(3, |r, c| a[(r, c)]).eigenvalues().unwrap();
        for want in [C::new(0.9, 0.3), C::new(0.9, -0.3), C::new(0.5, 0.0)] {
            assert!(
                values.iter().any(|v| (v - want).norm() < 1e-14),
                "{want} in {values:?}"
            );
        }
    }
}
