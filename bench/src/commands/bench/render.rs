//! Stereo pairs per second, alone and with physics (`bench render`).

use super::*;

/// Rendering benchmark: stereo pairs per second alone, and physics + rendering at the frame rate.
pub(super) fn run(args: &crate::cli::BenchRenderArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::Scenario;
    use bumpstop_sensors::Simulation;
    use bumpstop_sensors::sim::render::StereoRenderer;
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(gl) = args.gl {
        scenario.render.gl = gl.into();
    }
    if !(args.seconds.is_finite()
        && args.seconds > 0.0
        && args.rate_hz.is_finite()
        && args.rate_hz > 0.0)
    {
        anyhow::bail!("--seconds and --rate-hz: expected numbers > 0");
    }
    let mut sim = Simulation::new(&scenario)?;
    let mut renderer = StereoRenderer::new(&sim)?;
    // The first frames compile shaders and upload textures: not part of the rate.
    for _ in 0..5 {
        renderer.render(&mut sim)?;
    }
    let pairs = 40;
    let start = Instant::now();
    for _ in 0..pairs {
        renderer.render(&mut sim)?;
    }
    let pair_s = start.elapsed().as_secs_f64() / pairs as f64;
    drop(renderer);
    // What `bumpstop sim` does per step, short of the bus: physics, IMU, truth, frames at the
    // rate, every message encoded.
    scenario.duration_s = args.seconds;
    let mut source = bumpstop_sensors::sim::source::SimSource::new(
        &scenario,
        bumpstop_transport::topics::Topics::new("bench"),
        args.rate_hz,
        true,
    )
    .map_err(|e| anyhow::anyhow!("--rate-hz: {e}"))?;
    let mut messages = Vec::new();
    let start = Instant::now();
    while source.next_step(&mut messages)? {
        messages.clear();
    }
    let wall = start.elapsed().as_secs_f64();
    let rtf = source.time_s() / wall;
    let frames = source.frames;
    let [w, h] = scenario.camera.resolution;
    let gl = format!("{:?}", scenario.render.gl).to_lowercase();
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "gl": gl, "width": w, "height": h, "pairs_per_s": 1.0 / pair_s, "ms_per_pair": pair_s * 1e3, "frame_rate_hz": args.rate_hz, "frames": frames, "real_time_factor_with_rendering": rtf, "target_pairs_per_s": 45.0 })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "offscreen stereo rendering ({gl}), {w}x{h} per eye, scenario {}",
        scenario.name
    )?;
    writeln!(
        out,
        "  stereo pairs:                    {:8.1} /s ({:.1} ms a pair; target 45 /s: ratio {:.2})",
        1.0 / pair_s,
        pair_s * 1e3,
        1.0 / pair_s / 45.0
    )?;
    writeln!(
        out,
        "  physics + pairs at {:.0} Hz:        {:8.2} x real time ({frames} pairs in {:.2} s, messages encoded)",
        args.rate_hz, rtf, wall
    )?;
    Ok(())
}
