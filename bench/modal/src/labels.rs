//! Labels for identified modes: MAC against the reference model's exact shapes projected onto
//! the measured channels, and rigid-body shapes projected onto the four body corners.
//!
//! Rule: a cluster and an exact mode are candidates if their MAC is at least [`MIN_LABEL_MAC`]
//! and their frequencies are within a factor [`MAX_FREQUENCY_RATIO`] of each other (faults move
//! modes by up to a few tens of per cent); candidate pairs are taken best score first, score =
//! MAC − 2·|ln(f/f_exact)|, one label per mode. Frequency weighs in because shapes alone cannot
//! tell the modes of this car apart: on the body corners the wheel-hop shapes are nearly
//! collinear with the body modes' (MAC ≈ 0.99 between roll and an anti-phase hop mode), and
//! pitch and roll, 1.3 % apart in frequency, come out of finite records as mixtures of the two.
//! A cluster without a candidate stays unlabelled.

use bumpstop_models::channels::ChannelRole;
use bumpstop_models::{FullCar, Mode, ModeLabel};
use nalgebra::Complex;

use super::ssi::mac;

/// Least MAC of a cluster with an exact mode for the pair to be candidates.
pub const MIN_LABEL_MAC: f64 = 0.6;
/// Largest ratio of a cluster's and an exact mode's frequencies, either way, for the pair to be
/// candidates.
pub const MAX_FREQUENCY_RATIO: f64 = 1.35;

/// Geometry needed to put 7-DOF shapes on channels: the car and the camera's x from the CG.
#[derive(Debug, Clone)]
pub struct Projection {
    /// The reference car (its corners' positions place the corner channels).
    pub car: FullCar,
    /// The camera's position forward of the centre of gravity, m.
    pub camera_x_m: f64,
}

impl Projection {
    /// Shape of an exact mode on the channels (`None` if a channel has no known meaning).
    /// Accelerations differ from displacements by λ², a common factor MAC ignores.
    pub fn on_channels(&self, mode: &Mode, roles: &[ChannelRole]) -> Option<Vec<Complex<f64>>> {
        let [z, th, ph] = [mode.shape[0], mode.shape[1], mode.shape[2]];
        roles
            .iter()
            .map(|r| match r {
                ChannelRole::CornerAcceleration(c) => {
                    let p = &self.car.corners[c.index()];
                    Some(z - th * p.x_m + ph * p.y_m)
                }
                ChannelRole::CameraZ => Some(z - th * self.camera_x_m),
                ChannelRole::Pitch => Some(th),
                ChannelRole::Roll => Some(ph),
                // A rate is the angle times λ: not a common factor where displacements sit
                // beside it.
                ChannelRole::PitchRate => Some(th * mode.eigenvalue),
                ChannelRole::RollRate => Some(ph * mode.eigenvalue),
                ChannelRole::Other => None,
            })
            .collect()
    }

    /// Vertical motion of the four body corners (FL, FR, RL, RR) from a shape measured on
    /// rigid-body channels (z at the camera, pitch or its rate, roll or its rate) of a mode with
    /// eigenvalue `lambda`; `None` if those are not all present.
    pub fn corners_from_rigid_body(
        &self,
        shape: &[Complex<f64>],
        roles: &[ChannelRole],
        lambda: Complex<f64>,
    ) -> Option<[Complex<f64>; 4]> {
        let find = |want: ChannelRole| roles.iter().position(|r| *r == want).map(|i| shape[i]);
        let angle = |angle: ChannelRole, rate: ChannelRole| {
            find(angle).or_else(|| find(rate).map(|v| v / lambda))
        };
        let (z, th, ph) = (
            find(ChannelRole::CameraZ)?,
            angle(ChannelRole::Pitch, ChannelRole::PitchRate)?,
            angle(ChannelRole::Roll, ChannelRole::RollRate)?,
        );
        Some(std::array::from_fn(|i| {
            let p = &self.car.corners[i];
            z - th * (p.x_m - self.camera_x_m) + ph * p.y_m
        }))
    }
}

/// For each identified shape (with its frequency), the label and MAC it gets, or `None`.
pub fn assign(
    identified: &[(f64, Vec<Complex<f64>>)],
    exact: &[Mode],
    projected: &[Vec<Complex<f64>>],
) -> Vec<Option<(ModeLabel, f64)>> {
    let mut pairs = Vec::new();
    for (i, (f, shape)) in identified.iter().enumerate() {
        for (j, m) in exact.iter().enumerate() {
            let log_ratio = (f / m.frequency_hz).ln().abs();
            let value = mac(shape, &projected[j]);
            if value >= MIN_LABEL_MAC && log_ratio <= MAX_FREQUENCY_RATIO.ln() {
                pairs.push((value - 2.0 * log_ratio, value, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out = vec![None; identified.len()];
    let mut taken = vec![false; exact.len()];
    for (_, value, i, j) in pairs {
        if out[i].is_none() && !taken[j] {
            out[i] = Some((exact[j].label, value));
            taken[j] = true;
        }
    }
    out
}
