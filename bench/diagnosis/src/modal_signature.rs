//! The paper's modal signature: the body modes' changes as ACS-SSI identifies them, mapped to a
//! part and a degree through the reference model, with MAC against the baseline's shapes.

use super::*;
use crate::errors::bail;

/// Frequencies then damping ratios of the body modes (NaN where a mode is missing).
pub(super) fn modal_features(modes: &[bumpstop_models::Mode]) -> Option<DVector<f64>> {
    let found: Vec<&bumpstop_models::Mode> = BODY_MODES
        .iter()
        .map(|l| modes.iter().find(|m| m.label == *l))
        .collect::<Option<_>>()?;
    Some(DVector::from_fn(6, |i, _| {
        let m = found[i % 3];
        if i < 3 {
            m.frequency_hz
        } else {
            m.damping_ratio
        }
    }))
}

/// The modal-signature verdict (the paper's): ACS-SSI's body modes against the baseline's,
/// mapped to a part through the reference model.
pub fn modal_verdict(
    drive: &Drive,
    baseline: &Baseline,
    options: &DiagnosisOptions,
) -> Result<Verdict> {
    const METHOD: &str = "modal";
    let Some(pass) = drive.ssi() else {
        return Ok(Verdict::unknown(
            METHOD,
            options,
            "no ACS-SSI pass ran".into(),
        ));
    };
    let mut changes = Vec::new();
    let mut y = DVector::zeros(6);
    let mut var = DVector::from_element(6, f64::INFINITY);
    let mut missing = Vec::new();
    for (i, label) in BODY_MODES.iter().enumerate() {
        // A mode ACS-SSI did not find, or the baseline lacks, says nothing: its features are
        // left out (pitch and roll 0.03 Hz apart at ζ 0.2 are often one cluster on the road).
        let found = pass.modes.iter().find(|m| m.label == Some(*label));
        let (Some(m), Some(b)) = (found, baseline.mode(*label)) else {
            missing.push(label.name());
            continue;
        };
        y[i] = m.frequency_hz - b.frequency_hz;
        y[3 + i] = m.damping_ratio - b.damping_ratio;
        var[i] = m.frequency_std_hz.powi(2) + b.frequency_std_hz.powi(2);
        var[3 + i] = m.damping_std.powi(2) + b.damping_std.powi(2);
        changes.push(ModeChange {
            label: label.name(),
            frequency_hz: m.frequency_hz,
            baseline_frequency_hz: b.frequency_hz,
            damping_ratio: m.damping_ratio,
            baseline_damping_ratio: b.damping_ratio,
            mac: if b.shape.is_empty() {
                m.mac_to_reference
            } else {
                shape_mac(&m.shape, &b.shape)
            },
        });
    }
    if changes.is_empty() {
        return Ok(Verdict::unknown(
            METHOD,
            options,
            format!(
                "ACS-SSI found none of the body modes the baseline has ({})",
                missing.join(", ")
            ),
        ));
    }
    // An uncertainty the identification could not give says nothing about that feature.
    for v in var.iter_mut() {
        if !v.is_finite() || *v <= 0.0 {
            *v = f64::INFINITY;
        }
    }
    let weighted = Weighted::new(&Departure {
        d: y,
        covariance: DMatrix::from_diagonal(&var),
    });
    let healthy: FullCar = baseline.car()?;
    let Some(base) = healthy.try_modes().as_deref().and_then(modal_features) else {
        bail!("the baseline's car has an over-damped body mode");
    };
    let candidates = (0..12)
        .filter_map(|k| {
            let response = |delta: f64| {
                let mut p = [0.0; 12];
                p[k] = delta;
                let car = scaled_car(&healthy, &p);
                Some(modal_features(&car.try_modes()?)? - &base)
            };
            let t = weighted.test(&response)?;
            let h = 1e-4;
            let column = (response(h)? - response(0.0)?) / h;
            Some((candidate(k, t), column))
        })
        .collect();
    let mut verdict = decide(METHOD, options, &weighted, candidates, None);
    verdict.modes = changes;
    verdict.missing_modes = missing;
    Ok(verdict)
}

/// MAC of two shapes given on the same channels (matched by name).
pub(super) fn shape_mac(
    a: &[bumpstop_modal::identify::ShapeComponent],
    b: &[bumpstop_modal::identify::ShapeComponent],
) -> Option<f64> {
    use nalgebra::Complex;
    let (x, y): (Vec<Complex<f64>>, Vec<Complex<f64>>) = a
        .iter()
        .filter_map(|x| {
            let y = b.iter().find(|y| y.channel == x.channel)?;
            Some((Complex::new(x.re, x.im), Complex::new(y.re, y.im)))
        })
        .unzip();
    (!x.is_empty()).then(|| bumpstop_modal::ssi::mac(&x, &y))
}
