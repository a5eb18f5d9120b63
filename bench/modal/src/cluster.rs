//! Automatic clustering of stable poles into physical modes.
//!
//! Rule: walking the stable poles from low to high model order, a pole joins the cluster whose
//! median frequency is within `frequency_tol` (relative) and whose representative shape has
//! MAC ≥ `min_mac` with it, else it starts a cluster (pitch and roll of a car are 1.3 % apart in
//! frequency: the shape, not the frequency, tells them apart). A cluster is a physical mode if
//! poles from at least `min_share` of the diagram's orders joined it; smaller clusters are
//! noise or computational modes and are dropped.

use nalgebra::Complex;
use serde::Serialize;

use super::ssi::{Pole, mac};
use super::stats::{median, sample_sd};

/// How stable poles are clustered into modes (see the module notes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClusterRule {
    /// Largest distance of a pole's frequency from a cluster's median, relative to the median.
    pub frequency_tol: f64,
    /// Least MAC of a pole's shape with the cluster's first pole's.
    pub min_mac: f64,
    /// Least share of the diagram's orders a cluster must hold poles of to be a mode.
    pub min_share: f64,
}

impl Default for ClusterRule {
    fn default() -> Self {
        Self {
            frequency_tol: 0.03,
            min_mac: 0.9,
            min_share: 0.3,
        }
    }
}

/// A cluster of stable poles: one physical mode.
#[derive(Debug, Clone, PartialEq)]
pub struct PoleCluster {
    /// The member poles, at most one per model order.
    pub poles: Vec<Pole>,
    /// Median frequency of the poles, Hz.
    pub frequency_hz: f64,
    /// Sample standard deviation of their frequencies, Hz.
    pub frequency_spread_hz: f64,
    /// Median damping ratio of the poles.
    pub damping_ratio: f64,
    /// Sample standard deviation of their damping ratios.
    pub damping_spread: f64,
    /// Shape of the member at the median frequency (the lower middle one for an even count).
    pub shape: Vec<Complex<f64>>,
}

impl PoleCluster {
    /// The continuous-time eigenvalue of the cluster's frequency and damping ratio.
    pub fn lambda(&self) -> Complex<f64> {
        let w = 2.0 * std::f64::consts::PI * self.frequency_hz;
        let z = self.damping_ratio;
        Complex::new(-z * w, w * (1.0 - z * z).max(0.0).sqrt())
    }
}

/// Clusters `stable` poles from a diagram of `orders` model orders.
pub fn cluster(stable: &[Pole], orders: usize, rule: &ClusterRule) -> Vec<PoleCluster> {
    let mut sorted: Vec<&Pole> = stable.iter().collect();
    sorted.sort_by(|a, b| {
        a.order
            .cmp(&b.order)
            .then(a.frequency_hz.total_cmp(&b.frequency_hz))
    });
    let mut groups: Vec<Vec<&Pole>> = Vec::new();
    for p in sorted {
        let fits = |g: &Vec<&Pole>| {
            let f = median(g.iter().map(|q| q.frequency_hz).collect());
            (p.frequency_hz - f).abs() <= rule.frequency_tol * f
                && mac(&g[0].shape, &p.shape) >= rule.min_mac
        };
        let best = groups.iter_mut().filter(|g| fits(g)).min_by(|a, b| {
            let d = |g: &Vec<&Pole>| {
                (median(g.iter().map(|q| q.frequency_hz).collect()) - p.frequency_hz).abs()
            };
            d(a).total_cmp(&d(b))
        });
        match best {
            // One pole per order: a second one from the same order stays out.
            Some(g) if g.iter().all(|q| q.order != p.order) => g.push(p),
            Some(_) => {}
            None => groups.push(vec![p]),
        }
    }
    let mut out: Vec<PoleCluster> = groups
        .into_iter()
        .filter(|g| g.len() as f64 >= rule.min_share * orders as f64)
        .map(|g| {
            let freqs: Vec<f64> = g.iter().map(|p| p.frequency_hz).collect();
            let damps: Vec<f64> = g.iter().map(|p| p.damping_ratio).collect();
            let f = median(freqs.clone());
            // The pole at the median (the lower of the middle two for an even count): the one
            // nearest the median would be a tie there, broken by rounding.
            let mut by_frequency = g.clone();
            by_frequency.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
            let rep = by_frequency[(by_frequency.len() - 1) / 2];
            PoleCluster {
                frequency_hz: f,
                frequency_spread_hz: sample_sd(&freqs),
                damping_ratio: median(damps.clone()),
                damping_spread: sample_sd(&damps),
                shape: rep.shape.clone(),
                poles: g.into_iter().cloned().collect(),
            }
        })
        .collect();
    out.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    out
}
