//! `bench road`: the ISO 8608 classification on seeded families of generated profiles.

use bumpstop_models::road::classify::classify;
use bumpstop_models::road::{RandomProfile, RoadClass, RoadSpectrum};

use super::*;

/// The shapes drawn: (waviness, waviness below n0).
const SHAPES: [(f64, Option<f64>); 6] = [
    (1.5, None),
    (2.0, None),
    (2.5, None),
    (3.0, None),
    (3.5, None),
    (2.0, Some(3.0)),
];
/// The classes drawn.
const CLASSES: [RoadClass; 5] = [
    RoadClass::A,
    RoadClass::B,
    RoadClass::C,
    RoadClass::D,
    RoadClass::E,
];

/// Each class × shape × seed generated and classified, both tracks.
pub(super) fn run(args: &crate::cli::BenchRoadArgs, out: &mut dyn Write) -> Result<()> {
    if args.seeds == 0 {
        anyhow::bail!("--seeds 0: nothing would run; give at least 1");
    }
    let length = crate::commands::positive("--length-m", args.length_m)?;
    let mut rows = Vec::new();
    for &(w, low) in &SHAPES {
        let (mut right, mut tracks, mut errors, mut low_errors, mut split) =
            (0, 0, Vec::new(), Vec::new(), 0);
        for &class in &CLASSES {
            for seed in args.first_seed..args.first_seed + args.seeds {
                let spectrum = RoadSpectrum {
                    waviness: w,
                    waviness_low: low,
                    ..RoadSpectrum::default()
                };
                let p = RandomProfile::generate_shaped(class, spectrum, seed, 0.0, length, 0.05);
                for h in [&p.left_m, &p.right_m] {
                    let c = classify(h, p.step_m)?;
                    tracks += 1;
                    right += (c.class == class) as usize;
                    let s = c.reported();
                    errors.push(s.waviness - w);
                    split += s.waviness_low.is_some() as usize;
                    if let (Some(want), Some(got)) = (low, s.waviness_low) {
                        low_errors.push(got - want);
                    }
                }
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let worst = |v: &[f64]| v.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
        rows.push(serde_json::json!({
            "waviness": w,
            "waviness_low": low,
            "tracks": tracks,
            "class_right": right,
            "waviness_error_mean": mean(&errors),
            "waviness_error_worst": worst(&errors),
            "within_0_1": errors.iter().filter(|e| e.abs() <= 0.1).count(),
            "two_slopes_found": split,
            "waviness_low_error_mean": (!low_errors.is_empty()).then(|| mean(&low_errors)),
            "waviness_low_error_worst": (!low_errors.is_empty()).then(|| worst(&low_errors)),
        }));
    }
    let json = serde_json::json!({
        "classes": CLASSES.map(|c| format!("{c:?}")),
        "seeds": [args.first_seed, args.first_seed + args.seeds - 1],
        "length_m": length,
        "step_m": 0.05,
        "shapes": rows,
    });
    if args.json {
        writeln!(out, "{json}")?;
        return Ok(());
    }
    writeln!(
        out,
        "bench road: classes A–E × seeds {}–{}, {length} m at 0.05 m, both tracks",
        args.first_seed,
        args.first_seed + args.seeds - 1
    )?;
    writeln!(
        out,
        "{:<16} {:>7} {:>12} {:>11} {:>11} {:>11} {:>12}",
        "shape", "tracks", "class right", "w err mean", "w err worst", "w within .1", "two slopes"
    )?;
    for r in &rows {
        let shape = match r["waviness_low"].as_f64() {
            Some(low) => format!("w {} / {} below", r["waviness"], low),
            None => format!("w {}", r["waviness"]),
        };
        writeln!(
            out,
            "{:<16} {:>7} {:>12} {:>+11.3} {:>11.3} {:>11} {:>12}",
            shape,
            r["tracks"].as_u64().unwrap_or(0),
            r["class_right"].as_u64().unwrap_or(0),
            r["waviness_error_mean"].as_f64().unwrap_or(f64::NAN),
            r["waviness_error_worst"].as_f64().unwrap_or(f64::NAN),
            r["within_0_1"].as_u64().unwrap_or(0),
            r["two_slopes_found"].as_u64().unwrap_or(0)
        )?;
    }
    Ok(())
}
