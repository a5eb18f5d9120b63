//! `[road]` of a scenario file: a random ISO 8608 profile from its class and seed, or a measured
//! one from its file.

use std::path::Path;

use serde::Deserialize;

use super::positive;
use crate::ModelError;
use crate::road::{RandomProfile, RoadClass, RoadSpectrum};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RoadSpec {
    class: Option<RoadClass>,
    seed: Option<u64>,
    /// A measured profile (CSV: `distance_m,left_m,right_m`, or an OpenCRG `.crg` surface)
    /// instead of a random one; relative to the scenario file's folder.
    file: Option<std::path::PathBuf>,
    #[serde(default = "default_road_step")]
    step_m: f64,
    #[serde(default = "default_waviness")]
    waviness: f64,
    waviness_low: Option<f64>,
    #[serde(default = "default_break")]
    break_cycles_per_m: f64,
    cut_cycles_per_m: Option<f64>,
}

fn default_waviness() -> f64 {
    RoadSpectrum::default().waviness
}

fn default_break() -> f64 {
    RoadSpectrum::default().break_cycles_per_m
}

fn default_road_step() -> f64 {
    0.05
}

/// The road's profile, `length` m of it at least: generated from its class and seed, or read
/// from its file.
pub(super) fn road_profile(
    r: &RoadSpec,
    length: f64,
    track_m: f64,
    origin: &str,
) -> Result<RandomProfile, ModelError> {
    match (&r.file, r.class, r.seed) {
        (Some(file), None, None) => file_profile(file, length, track_m, origin),
        (None, Some(class), Some(seed)) => random_profile(r, class, seed, length, origin),
        (Some(_), _, _) => Err(ModelError::invalid(
            origin,
            "road.file",
            "a measured profile has no class or seed: give road.file alone, or road.class and \
             road.seed",
        )),
        (None, _, _) => Err(ModelError::invalid(
            origin,
            "road",
            "expected road.class and road.seed (a random road) or road.file (a measured profile)",
        )),
    }
}

/// A measured profile from `file` (relative to the scenario's folder; CSV, or OpenCRG with
/// the tracks `track_m` apart about its reference line): both tracks from its
/// first sample on, each less its first height (the car starts level, on the first sample);
/// it must cover `length` m, be sampled at most every 0.1 m.
pub(super) fn file_profile(
    file: &std::path::Path,
    length: f64,
    track_m: f64,
    origin: &str,
) -> Result<RandomProfile, ModelError> {
    let path = match Path::new(origin).parent() {
        Some(dir) if file.is_relative() && Path::new(origin).is_file() => dir.join(file),
        _ => file.to_path_buf(),
    };
    let invalid = |what: String| ModelError::invalid(origin, "road.file", what);
    let p = crate::road::profile_file::ProfileFile::read_for(&path, track_m)
        .map_err(|e| invalid(e.to_string()))?;
    let covered = p.step_m * (p.left_m.len() - 1) as f64;
    if covered < length {
        return Err(invalid(format!(
            "{}: {covered:.1} m of profile; the drive needs {length:.1} m (speed × duration, and \
             60 m for the car and the cameras' view)",
            path.display()
        )));
    }
    if p.step_m > 0.1 {
        return Err(invalid(format!(
            "{}: samples every {} m; expected at most 0.1 m (the ISO band reaches 2.83 cycles/m)",
            path.display(),
            p.step_m
        )));
    }
    let level = |h: &[f64]| h.iter().map(|v| v - h[0]).collect::<Vec<f64>>();
    let (left_m, right_m) = (level(&p.left_m), level(&p.right_m));
    let class =
        crate::road::classify::classify(&left_m, p.step_m).map_or(RoadClass::A, |c| c.class);
    Ok(RandomProfile {
        class,
        spectrum: RoadSpectrum::default(),
        seed: 0,
        start_m: 0.0,
        step_m: p.step_m,
        left_m,
        right_m,
        file: Some(path),
    })
}

/// Checks the random road's settings and generates `length` m of it.
fn random_profile(
    r: &RoadSpec,
    class: RoadClass,
    seed: u64,
    length: f64,
    origin: &str,
) -> Result<RandomProfile, ModelError> {
    positive(origin, "road.step_m", r.step_m)?;
    if r.step_m > 0.1 {
        return Err(ModelError::invalid(
            origin,
            "road.step_m",
            format!(
                "expected at most 0.1 m (the ISO band reaches 2.83 cycles/m), got {}",
                r.step_m
            ),
        ));
    }
    for (key, w) in [
        ("road.waviness", Some(r.waviness)),
        ("road.waviness_low", r.waviness_low),
    ] {
        if let Some(w) = w.filter(|w| !(0.5..=5.0).contains(w)) {
            return Err(ModelError::invalid(
                origin,
                key,
                format!("expected a waviness within 0.5–5 (ISO 8608: 2), got {w}"),
            ));
        }
    }
    positive(origin, "road.break_cycles_per_m", r.break_cycles_per_m)?;
    if let Some(cut) = r.cut_cycles_per_m {
        positive(origin, "road.cut_cycles_per_m", cut)?;
        let nyquist = 0.5 / r.step_m;
        if cut > nyquist {
            return Err(ModelError::invalid(
                origin,
                "road.cut_cycles_per_m",
                format!(
                    "expected at most the profile's Nyquist frequency 0.5/step_m = \
                     {nyquist} cycles/m, got {cut}"
                ),
            ));
        }
    }
    let spectrum = RoadSpectrum {
        waviness: r.waviness,
        waviness_low: r.waviness_low,
        break_cycles_per_m: r.break_cycles_per_m,
        cut_cycles_per_m: r.cut_cycles_per_m,
    };
    Ok(RandomProfile::generate_shaped(
        class, spectrum, seed, 0.0, length, r.step_m,
    ))
}
