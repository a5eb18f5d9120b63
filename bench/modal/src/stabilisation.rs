//! The stabilisation diagram: which poles of which model orders repeat from order to order.
//!
//! Criteria (a pole at order n against the poles at the previous order):
//! * admissible: 0 < ζ < [`StabilityCriteria::max_damping`] and f inside the band of interest;
//! * stable: some pole at the previous order within `frequency_tol` (relative) in frequency,
//!   `damping_tol` (relative) in damping ratio, with MAC ≥ `min_mac` between their shapes.

use serde::Serialize;

use super::ssi::{Pole, SsiResult, mac};

/// When a pole is admissible and when stable (see the module notes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StabilityCriteria {
    /// Largest frequency difference from a pole at the previous order, relative to the pole's.
    pub frequency_tol: f64,
    /// Largest damping-ratio difference from that pole, relative to the pole's.
    pub damping_tol: f64,
    /// Least MAC between the two poles' shapes.
    pub min_mac: f64,
    /// Damping ratio at and above which a pole is rejected.
    pub max_damping: f64,
    /// The band of interest, (low, high) Hz: a pole outside is rejected.
    pub band_hz: (f64, f64),
}

impl Default for StabilityCriteria {
    fn default() -> Self {
        Self {
            frequency_tol: 0.02,
            damping_tol: 0.1,
            min_mac: 0.95,
            max_damping: 0.7,
            band_hz: (0.3, 40.0),
        }
    }
}

/// How a pole fares in the diagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stability {
    /// Outside the band or physically inadmissible (negative or excessive damping).
    Rejected,
    /// Admissible but not repeated at the previous order.
    New,
    /// Repeated in frequency only.
    Frequency,
    /// Repeated in frequency, damping and shape.
    Stable,
}

/// One pole of the stabilisation diagram.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiagramPoint {
    /// Its model order.
    pub order: usize,
    /// Its frequency, Hz.
    pub frequency_hz: f64,
    /// Its damping ratio.
    pub damping_ratio: f64,
    /// How it fares.
    pub stability: Stability,
}

/// Classifies every pole; returns the diagram and the stable poles.
pub fn stabilise(result: &SsiResult, c: &StabilityCriteria) -> (Vec<DiagramPoint>, Vec<Pole>) {
    let mut diagram = Vec::new();
    let mut stable = Vec::new();
    let mut previous: &[Pole] = &[];
    for (order, poles) in &result.orders {
        for p in poles {
            let admissible = p.damping_ratio > 0.0
                && p.damping_ratio < c.max_damping
                && p.frequency_hz >= c.band_hz.0
                && p.frequency_hz <= c.band_hz.1;
            let stability = if !admissible {
                Stability::Rejected
            } else {
                let near = |q: &&Pole| {
                    (q.frequency_hz - p.frequency_hz).abs() <= c.frequency_tol * p.frequency_hz
                };
                if previous.iter().filter(near).any(|q| {
                    (q.damping_ratio - p.damping_ratio).abs() <= c.damping_tol * p.damping_ratio
                        && mac(&q.shape, &p.shape) >= c.min_mac
                }) {
                    Stability::Stable
                } else if previous.iter().any(|q| near(&q)) {
                    Stability::Frequency
                } else {
                    Stability::New
                }
            };
            if stability == Stability::Stable {
                stable.push(p.clone());
            }
            diagram.push(DiagramPoint {
                order: *order,
                frequency_hz: p.frequency_hz,
                damping_ratio: p.damping_ratio,
                stability,
            });
        }
        previous = poles;
    }
    (diagram, stable)
}
