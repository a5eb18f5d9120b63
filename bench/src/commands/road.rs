//! `bumpstop road FILE`: a road profile classified per ISO 8608, track by track.

use std::io::Write;

use anyhow::Result;
use bumpstop_models::road::classify::{TrackClass, classify};
use bumpstop_models::road::profile_file::ProfileFile;

use crate::cli::RoadArgs;

pub fn run(args: &RoadArgs, out: &mut dyn Write) -> Result<()> {
    let file = args.file.display().to_string();
    let track_m = match args.track_m {
        Some(t) => crate::commands::positive("--track-m", t)?,
        None => bumpstop_models::VehicleParams::preset_in("default", "--track-m")?.track_m,
    };
    let profile = ProfileFile::read_for(&args.file, track_m)?;
    let track = |name: &str, h: &[f64]| -> Result<TrackClass> {
        classify(h, profile.step_m).map_err(|e| anyhow::anyhow!("{file}: {name} track: {e}"))
    };
    let tracks = [
        ("left", track("left", &profile.left_m)?),
        ("right", track("right", &profile.right_m)?),
    ];
    if let Some(plot) = &args.plot {
        let pairs: Vec<(&str, &TrackClass)> = tracks.iter().map(|(n, t)| (*n, t)).collect();
        bumpstop_harness::plots::road_psd(plot, &pairs)?;
    }
    if args.json {
        let json = serde_json::json!({
            "file": file,
            "samples": profile.left_m.len(),
            "step_m": profile.step_m,
            "length_m": profile.step_m * (profile.left_m.len() - 1) as f64,
            "tracks": tracks.iter().map(|(name, t)| serde_json::json!({
                "track": name,
                "class": format!("{:?}", t.class),
                "gd_n0_m3": t.reported().gd_n0_m3,
                "waviness": t.reported().waviness,
                "waviness_low": t.reported().waviness_low,
                "one_slope": t.fit,
                "two_slopes": t.two_slopes,
                "band_cycles_per_m": t.band_cycles_per_m,
                "psd": t.psd,
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "{file}: {} samples every {} m ({:.0} m); ISO 8608, Gd(n) = Gd(n0)·(n/n0)^-w, n0 = 0.1 cycles/m",
        profile.left_m.len(),
        profile.step_m,
        profile.step_m * (profile.left_m.len() - 1) as f64
    )?;
    writeln!(
        out,
        "{:<6} {:>5} {:>14} {:>9} {:>14} {:>20}",
        "track", "class", "Gd(n0) 1e-6m3", "waviness", "below n0", "band, cycles/m"
    )?;
    for (name, t) in &tracks {
        let s = t.reported();
        writeln!(
            out,
            "{:<6} {:>5} {:>14.1} {:>9.2} {:>14} {:>9.3} – {:<6.3}",
            name,
            format!("{:?}", t.class),
            s.gd_n0_m3 * 1e6,
            s.waviness,
            s.waviness_low
                .map_or("one slope".to_string(), |w| format!("{w:.2}")),
            t.band_cycles_per_m[0],
            t.band_cycles_per_m[1]
        )?;
    }
    if let Some(plot) = &args.plot {
        writeln!(out, "wrote {}", plot.display())?;
    }
    Ok(())
}
