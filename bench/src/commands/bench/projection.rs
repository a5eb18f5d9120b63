//! How far rendered cone tips lie from their projection (`bench projection`).

use super::*;

/// How far rendered cone tips (the detector's centroids) lie from the `projected` mode's
/// noiseless tips in the same frames: the pixel noise the projected mode adds.
pub(super) fn run(args: &crate::cli::BenchProjectionArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_models::Scenario;
    use bumpstop_sensors::Simulation;
    use bumpstop_sensors::sim::projector::Projector;
    use bumpstop_sensors::sim::render::StereoRenderer;

    use bumpstop_monitor::vision::{MarkerSettings, detect};

    if args.frames == 0 {
        anyhow::bail!("--frames: expected at least 1");
    }
    let scenario = Scenario::load(&args.scenario)?;
    let mut sim = Simulation::new(&scenario)?;
    let mut renderer = StereoRenderer::new(&sim)?;
    let mut projector = Projector::new(&sim, 1);
    let steps = (1.0 / (90.0 * scenario.sim.timestep_s)).round() as usize;
    let settings = MarkerSettings::default();
    let mut residuals: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for _ in 0..args.frames {
        let frame = renderer.render(&sim)?;
        let tips = projector.project(&mut sim, true)?;
        let (w, h) = (frame.width as u32, frame.height as u32);
        for (rgb, tips) in [(&frame.left, &tips[0]), (&frame.right, &tips[1])] {
            let blobs = detect(rgb, w, h, &settings)?;
            for t in tips {
                let nearest = blobs
                    .iter()
                    .map(|b| (b.u - t.u, b.v - t.v))
                    .min_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)));
                if let Some((du, dv)) = nearest.filter(|d| d.0.hypot(d.1) < 2.0) {
                    residuals[0].push(du);
                    residuals[1].push(dv);
                }
            }
        }
        for _ in 0..steps {
            sim.step(&mut Vec::new())?;
        }
    }
    let stats = |r: &[f64]| bumpstop_modal::stats::mean_and_sd(r.iter().copied());
    let ((mu, su), (mv, sv)) = (stats(&residuals[0]), stats(&residuals[1]));
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "tips": residuals[0].len(), "u_mean_px": mu, "u_sd_px": su, "v_mean_px": mv, "v_sd_px": sv })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "projected vs rendered cone tips, {} frames of {}: {} tips matched",
        args.frames,
        scenario.name,
        residuals[0].len()
    )?;
    writeln!(out, "  u: mean {mu:+.3} px, sd {su:.3} px")?;
    writeln!(out, "  v: mean {mv:+.3} px, sd {sv:.3} px")?;
    Ok(())
}
