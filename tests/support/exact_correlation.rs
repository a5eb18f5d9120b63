//! Exact output correlations of the reference car driven over a road whose rear wheels repeat
//! the front wheels' input: ground truth for the road correction, free of estimation noise.
//!
//! The car is discretised at `dt` (zero-order hold); each track's input is discrete white noise
//! hitting the front wheel at once and the rear wheel `delay` samples later, carried by a delay
//! line in an augmented state. The state covariance P solves P = A·P·Aᵀ + B·Bᵀ (by doubling), and
//! R_k = C·A^k·P·Cᵀ for the body-corner vertical displacements.

use bumpstop_models::FullCar;
use bumpstop_models::reference::NDOF;
use nalgebra::DMatrix;

/// R_0 … R_max_lag (4 × 4 each) for body-corner displacements FL, FR, RL, RR.
pub fn delayed_road_correlations(
    car: &FullCar,
    dt: f64,
    delay: usize,
    max_lag: usize,
) -> Vec<DMatrix<f64>> {
    let (phi, gamma) = car.state_space().discretise(dt);
    let n = 2 * NDOF;
    let na = n + 2 * delay;
    let mut a = DMatrix::<f64>::zeros(na, na);
    let mut b = DMatrix::<f64>::zeros(na, 2);
    a.view_mut((0, 0), (n, n)).copy_from(&phi);
    for side in 0..2 {
        let line = n + side * delay;
        for i in 0..n {
            // Front wheel of this side: the input now; rear wheel: the delay line's oldest value.
            b[(i, side)] = gamma[(i, side)];
            a[(i, line + delay - 1)] = gamma[(i, side + 2)];
        }
        b[(line, side)] = 1.0;
        for j in 1..delay {
            a[(line + j, line + j - 1)] = 1.0;
        }
    }
    let mut c = DMatrix::<f64>::zeros(4, na);
    for (i, p) in car.corners.iter().enumerate() {
        let [lz, lt, lr] = p.body_lever();
        c[(i, 0)] = lz;
        c[(i, 1)] = lt;
        c[(i, 2)] = lr;
    }
    let mut p = &b * b.transpose();
    let mut power = a.clone();
    for _ in 0..40 {
        p = &p + &power * &p * power.transpose();
        power = &power * &power;
    }
    let mut out = Vec::with_capacity(max_lag + 1);
    let mut ap = p;
    for _ in 0..=max_lag {
        out.push(&c * &ap * c.transpose());
        ap = &a * &ap;
    }
    out
}
