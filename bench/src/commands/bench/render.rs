//! Stereo pairs per second, alone and with physics (`bench render`).

use super::*;

/// Rendering benchmark: stereo pairs per second alone, and physics + rendering at the frame rate.
pub(super) fn run(args: &crate::cli::BenchRenderArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::Scenario;
    use bumpstop_sensors::Simulation;
    use bumpstop_sensors::sim::render::{RenderTimes, StereoRenderer};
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
    let sim = Simulation::new(&scenario)?;
    let mut renderer = StereoRenderer::new(&sim)?;
    // The first frames compile shaders and upload textures: not part of the rate.
    for _ in 0..5 {
        renderer.render(&sim)?;
    }
    let pairs = 40;
    let before = renderer.times();
    let start = Instant::now();
    // As `sim` draws them: a frame submitted while the one before it is still drawing.
    for _ in 0..pairs {
        if !renderer.can_submit() {
            renderer.collect()?;
        }
        renderer.submit(&sim)?;
    }
    while renderer.in_flight() > 0 {
        renderer.collect()?;
    }
    let pair_s = start.elapsed().as_secs_f64() / pairs as f64;
    let alone = stages(&before, &renderer.times());
    let gl_renderer = renderer.gl_renderer().to_string();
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
    let looped = source.render_times().unwrap_or_default();
    let rendering_s = looped.wall.as_secs_f64();
    // The rest of a frame period: physics, IMU, truth and encoding the messages.
    let rest_ms = (wall - rendering_s) / looped.pairs.max(1) as f64 * 1e3;
    let in_loop = stages(&RenderTimes::default(), &looped);
    let frames = source.frames;
    let [w, h] = scenario.camera.resolution;
    let gl = format!("{:?}", scenario.render.gl).to_lowercase();
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "gl": gl, "gl_renderer": gl_renderer, "width": w, "height": h, "pairs_per_s": 1.0 / pair_s, "ms_per_pair": pair_s * 1e3, "stages_ms_per_pair": alone, "frame_rate_hz": args.rate_hz, "frames": frames, "real_time_factor_with_rendering": rtf, "stages_ms_per_pair_with_physics": in_loop, "physics_and_encoding_ms_per_pair": rest_ms, "target_pairs_per_s": args.rate_hz })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "offscreen stereo rendering ({gl}: {gl_renderer}), {w}x{h} per eye, scenario {}",
        scenario.name
    )?;
    writeln!(
        out,
        "  stereo pairs:                    {:8.1} /s ({:.1} ms a pair; target {:.0} /s, the camera's rate: ratio {:.2})",
        1.0 / pair_s,
        pair_s * 1e3,
        args.rate_hz,
        1.0 / pair_s / args.rate_hz
    )?;
    writeln!(
        out,
        "    per pair, the eyes' threads together: scene {:.2} ms, draw {:.2} ms, read back {:.2} ms",
        alone.scene, alone.draw, alone.read
    )?;
    writeln!(
        out,
        "  physics + pairs at {:.0} Hz:        {:8.2} x real time ({frames} pairs in {:.2} s, messages encoded)",
        args.rate_hz, rtf, wall
    )?;
    writeln!(
        out,
        "    per pair, the eyes' threads together: scene {:.2} ms, draw {:.2} ms, read back {:.2} ms; on the main thread, physics, IMU, truth and encoding {:.2} ms",
        in_loop.scene, in_loop.draw, in_loop.read, rest_ms
    )?;
    Ok(())
}

/// Milliseconds per pair in each stage between two readings of a renderer's times.
#[derive(Debug, Clone, Copy, serde::Serialize)]
struct Stages {
    scene: f64,
    draw: f64,
    read: f64,
}

fn stages(
    before: &bumpstop_sensors::sim::render::RenderTimes,
    after: &bumpstop_sensors::sim::render::RenderTimes,
) -> Stages {
    let pairs = (after.pairs - before.pairs).max(1) as f64;
    let ms = |a: std::time::Duration, b: std::time::Duration| (a - b).as_secs_f64() * 1e3 / pairs;
    Stages {
        scene: ms(after.scene, before.scene),
        draw: ms(after.draw, before.draw),
        read: ms(after.read, before.read),
    }
}
