//! A family of bumps run per IMU grade and summed up: each figure's median and worst seed, the
//! targets met, and how often the camera mount's interval covers the drawn tilt.

use super::*;

/// What to run: seeds `first_seed … first_seed + cases − 1`, each with every IMU grade.
#[derive(Debug, Clone)]
pub struct FamilyRequest {
    /// The first case's seed.
    pub first_seed: u64,
    /// How many cases, on consecutive seeds (at least 1).
    pub cases: u64,
    /// The IMU profiles (grades) every case is driven with.
    pub imus: Vec<String>,
    /// `rendered` or `projected`.
    pub camera: String,
    /// The camera's mount drawn up to this tilt against the IMU, degrees (0: level).
    pub camera_tilt_deg: f64,
}

/// A target over one IMU grade's bumps: how many met it.
#[derive(Debug, Clone, Serialize)]
pub struct Target {
    /// The IMU grade the target is for.
    pub imu: &'static str,
    /// The target, in words (e.g. `exact ≤ 1 mm RMS`).
    pub what: &'static str,
    /// Bumps that met it.
    pub met: usize,
    /// Bumps of this grade run.
    pub of: usize,
}

/// How often one grade's mount estimate covered the drawn tilt (both angles).
#[derive(Debug, Clone, Serialize)]
pub struct MountCoverage {
    /// The IMU grade.
    pub imu: String,
    /// Bumps inside the 90 % and the 99.9 % interval, of those estimated; none when the IMU
    /// states its tilt too coarsely for an estimate.
    pub inside: Option<(usize, usize, usize)>,
}

/// One figure's name and its spread over the bumps (none where no bump has it).
pub type Figure = (String, Option<Spread>);

/// A target: the grade it is for, what it asks, and the test of one run.
type TargetTest<'a> = (&'static str, &'static str, &'a dyn Fn(&BumpRun) -> bool);

/// The family's runs and what they say.
#[derive(Debug, Clone)]
pub struct Family {
    /// The cases drawn, in seed order.
    pub cases: Vec<BumpCase>,
    /// One run per IMU grade and case, grade by grade.
    pub runs: Vec<BumpRun>,
    /// Per IMU grade, each figure's spread over the bumps.
    pub figures: Vec<(String, Vec<Figure>)>,
    /// The targets, for the grades run.
    pub targets: Vec<Target>,
    /// Per IMU grade, when the mount was tilted.
    pub mount: Vec<MountCoverage>,
}

/// Runs the family `request` describes; `progress` hears each finished run.
pub fn run_family(request: &FamilyRequest, progress: &mut dyn FnMut()) -> Result<Family, String> {
    if request.cases == 0 {
        return Err("cases: expected at least 1".into());
    }
    let tilt = request.camera_tilt_deg;
    if !(tilt.is_finite() && (0.0..=10.0).contains(&tilt)) {
        return Err(format!(
            "camera_tilt_deg: expected 0 to 10 degrees, got {tilt}"
        ));
    }
    let seeds = request.first_seed..request.first_seed.saturating_add(request.cases);
    let cases: Vec<BumpCase> = seeds
        .map(|seed| BumpCase::seeded(seed).tilted(tilt))
        .collect();
    let mut runs: Vec<BumpRun> = Vec::new();
    for imu in &request.imus {
        for c in &cases {
            runs.push(run_case(c, imu, &request.camera)?);
            progress();
        }
    }
    let figures = request
        .imus
        .iter()
        .map(|imu| (imu.clone(), figures(&runs, imu, tilt > 0.0)))
        .collect();
    let mount = if tilt > 0.0 {
        request
            .imus
            .iter()
            .map(|imu| mount_coverage(&runs, imu))
            .collect()
    } else {
        Vec::new()
    };
    Ok(Family {
        targets: targets(&runs),
        cases,
        runs,
        figures,
        mount,
    })
}

/// One grade's figures: RMS and peak errors of `exact` and `vision`, `vision` against `exact`,
/// and with a tilted mount, its estimate's errors.
fn figures(runs: &[BumpRun], imu: &str, tilted: bool) -> Vec<Figure> {
    let mine: Vec<BumpRun> = runs.iter().filter(|r| r.imu == imu).cloned().collect();
    let figure =
        |name: &str, f: &dyn Fn(&BumpRun) -> Option<f64>| (name.to_string(), spread(&mine, f));
    let mut rows = vec![
        figure("exact RMS", &|r| r.exact.map(|e| e.rms_error_mm)),
        figure("exact |peak|", &|r| r.exact.map(|e| e.peak_error_mm.abs())),
        figure("vision RMS", &|r| r.vision.map(|e| e.rms_error_mm)),
        figure("vision |peak|", &|r| {
            r.vision.map(|e| e.peak_error_mm.abs())
        }),
        figure("vision − exact RMS", &|r| {
            Some(r.vision?.rms_error_mm - r.exact?.rms_error_mm)
        }),
    ];
    if tilted {
        let mount = |i: usize, sigmas: bool| {
            move |r: &BumpRun| {
                r.mount_error()
                    .map(|(e, z)| if sigmas { z[i].abs() } else { e[i].abs() })
            }
        };
        rows.extend([
            (
                "mount pitch |err| mrad".to_string(),
                spread(&mine, mount(0, false)),
            ),
            (
                "mount roll |err| mrad".to_string(),
                spread(&mine, mount(1, false)),
            ),
            (
                "mount pitch |err| σ".to_string(),
                spread(&mine, mount(0, true)),
            ),
            (
                "mount roll |err| σ".to_string(),
                spread(&mine, mount(1, true)),
            ),
        ]);
    }
    rows
}

/// The family's targets: ideal IMU ≤ 1 mm RMS for `exact` and `vision`, `vision` never worse
/// than `exact` by more than 1 mm, and consumer `vision` ≤ 5 mm RMS; grades not run are left out.
fn targets(runs: &[BumpRun]) -> Vec<Target> {
    let within = |e: Option<MethodErrors>, mm: f64| e.is_some_and(|e| e.rms_error_mm <= mm);
    let targets: [TargetTest<'_>; 4] = [
        ("ideal", "exact ≤ 1 mm RMS", &|r| within(r.exact, 1.0)),
        ("ideal", "vision ≤ 1 mm RMS", &|r| within(r.vision, 1.0)),
        (
            "ideal",
            "vision − exact ≤ 1 mm RMS",
            &|r| matches!((r.vision, r.exact), (Some(v), Some(e)) if v.rms_error_mm - e.rms_error_mm <= 1.0),
        ),
        ("consumer", "vision ≤ 5 mm RMS", &|r| {
            within(r.vision, 5.0)
        }),
    ];
    targets
        .into_iter()
        .filter_map(|(imu, what, pass)| {
            let mine: Vec<&BumpRun> = runs.iter().filter(|r| r.imu == imu).collect();
            let met = mine.iter().filter(|r| pass(r)).count();
            (!mine.is_empty()).then_some(Target {
                imu,
                what,
                met,
                of: mine.len(),
            })
        })
        .collect()
}

/// The mount's interval: covering the drawn tilt (90 % interval) and none outside its own
/// 99.9 % one.
fn mount_coverage(runs: &[BumpRun], imu: &str) -> MountCoverage {
    let z: Vec<f64> = runs
        .iter()
        .filter(|r| r.imu == imu)
        .filter_map(|r| r.mount_error())
        .map(|(_, z)| z[0].abs().max(z[1].abs()))
        .collect();
    let within = |k: f64| z.iter().filter(|z| **z <= k).count();
    MountCoverage {
        imu: imu.to_string(),
        inside: (!z.is_empty()).then(|| (within(1.645), within(3.29), z.len())),
    }
}
