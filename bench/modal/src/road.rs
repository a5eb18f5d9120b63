//! Road excitation is not white: the correction.
//!
//! Covariance SSI assumes the outputs are driven by white noise, so that every output correlation
//! R(t), t > 0, is a sum of decaying modes Φ_k·e^{λ_k t}·G_k (the factorisation T = O·Γ of the
//! Toeplitz matrix). A road drives the rear wheels with the front wheels' input delayed by
//! τ = wheelbase / speed. Writing h_f, h_r for the responses to the front and rear inputs,
//! R(t) = R_ff(t) + R_rr(t) + R_fr(t + τ) + R_rf(t − τ), and the last term, for 0 ≤ t < τ, is
//! the mirror image R_fr(τ − t)ᵀ of a decay: a correlation growing towards lag τ, with left and
//! right shapes swapped. SSI fits it with wrong poles — on the reference model at 20 km/h the
//! plain estimates of pitch and roll land 15–20 % high and stay there however long the record.
//!
//! For t ≥ τ every term is a proper modal decay again, so the road-corrected pass builds its
//! Toeplitz matrix from lags ≥ τ only ([`super::ssi::SsiParams::lag_offset`] = ⌈τ·fs⌉), where the
//! factorisation T = O·A^{offset}·Γ holds. (Below τ the correlations are also exactly those of a
//! linear system, one with every pole λ and its mirror −λ*: SSI at twice the order finds both.)
//!
//! Checked on exact correlations of the reference car with a delayed rear input
//! (`tests/road_correction.rs`): plain SSI errs by 15 % on the body modes, lags ≥ τ give every
//! mode to 1e-6. On estimated correlations the price is variance: the correlations beyond τ are
//! weaker, and on 120 s records the corrected pass does not yet find the body modes reliably.
//! Measured on ISO 8608 responses, a second departure from whiteness remains: the band-limited
//! road spectrum (0.011–2.83 cycles/m, a brick wall at 15.7 Hz at 20 km/h) seen through the
//! rigid-wheel envelope is not rational, and SSI answers it with lightly damped spurious poles.

/// What the bench knows about the excitation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadKinematics {
    /// The car's speed, m/s.
    pub speed_mps: f64,
    /// The car's wheelbase, m.
    pub wheelbase_m: f64,
}

impl RoadKinematics {
    /// Delay between the front and the rear wheels' inputs, seconds.
    pub fn delay_s(&self) -> f64 {
        self.wheelbase_m / self.speed_mps
    }
}
