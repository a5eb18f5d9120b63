//! The monitor on rendered frames, one core (`bench monitor`).

use super::*;

/// Monitor benchmark: rendered bump frames (with their IMU and camera info) fed to the monitor
/// on one core, then full-frame SGBM on the same pairs.
pub(super) fn run(args: &crate::cli::BenchMonitorArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::Scenario;
    use bumpstop_sensors::sim::source::SimSource;
    use bumpstop_transport::topics::Topics;

    if args.pairs == 0 {
        anyhow::bail!("--pairs: expected at least 1");
    }
    opencv::core::set_num_threads(1)?;
    let mut scenario = Scenario::builtin("bump-10kmh").expect("built-in");
    // From 3 s: the car close to the bump, cones in view.
    let topics = Topics::new("bench");
    let start_s = 3.0;
    scenario.duration_s = start_s + args.pairs as f64 / 90.0;
    let mut source = SimSource::new(&scenario, topics.clone(), 90.0, true)?;
    let mut messages = Vec::new();
    let mut all = Vec::new();
    while source.next_step(&mut messages)? {
        for m in messages.drain(..) {
            if m.stamp.seconds() >= start_s - 0.5 {
                all.push(m);
            }
        }
    }
    let mut monitor = bumpstop_monitor::Monitor::new(topics.clone());
    let begin = Instant::now();
    let mut samples = 0;
    for m in &all {
        samples += monitor.feed(&m.topic, &m.bytes).len();
    }
    samples += monitor.finish().len();
    let wall = begin.elapsed().as_secs_f64();
    let pairs = monitor.counts.pairs as f64;
    let (n_sgbm, sgbm_ms) = sgbm(&all, &topics, args.sgbm_pairs)?;
    let pairs_per_s = pairs / wall;
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "pairs": pairs, "samples": samples, "pairs_per_s": pairs_per_s, "ms_per_pair": 1e3 / pairs_per_s, "target_pairs_per_s": 500.0, "sgbm_pairs": n_sgbm, "sgbm_ms_per_pair": (n_sgbm > 0).then_some(sgbm_ms) })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "monitor on one core, 640x480 rgb8 pairs from the 10 km/h bump (decode, cones, stereo, tracking, decoupling)"
    )?;
    writeln!(
        out,
        "  monitor:            {pairs_per_s:8.1} pairs/s ({:.2} ms a pair; target 500 /s: ratio {:.2})",
        1e3 / pairs_per_s,
        pairs_per_s / 500.0
    )?;
    if n_sgbm > 0 {
        writeln!(
            out,
            "  full-frame SGBM:    {:8.1} pairs/s ({sgbm_ms:.1} ms a pair, 64 disparities, 5x5 blocks; disparity only)",
            1e3 / sgbm_ms
        )?;
    }
    Ok(())
}

/// Full-frame SGBM (grey, 64 disparities, 5x5 blocks) on the first `sgbm_pairs` stereo pairs
/// of `all`: how many it ran on and the mean time a pair, ms.
fn sgbm(
    all: &[bumpstop_transport::messages::Encoded],
    topics: &bumpstop_transport::topics::Topics,
    sgbm_pairs: usize,
) -> Result<(usize, f64)> {
    use std::time::Instant;

    use bumpstop_models::Eye;
    use bumpstop_transport::messages::{Image, decode};
    use opencv::calib3d::{StereoSGBM, StereoSGBM_MODE_SGBM};
    use opencv::core::Mat;
    use opencv::prelude::*;

    let images: Vec<Image> = all
        .iter()
        .filter(|m| m.topic == topics.image(Eye::Left) || m.topic == topics.image(Eye::Right))
        .take(2 * sgbm_pairs)
        .map(|m| decode::<Image>(&m.bytes))
        .collect::<Result<_, _>>()?;
    let mut sgbm = StereoSGBM::create(
        0,
        64,
        5,
        8 * 25,
        32 * 25,
        1,
        63,
        10,
        100,
        32,
        StereoSGBM_MODE_SGBM,
    )?;
    let grey = |i: &Image| -> Result<Mat> {
        let rgb = Mat::new_rows_cols_with_data(i.height as i32, (i.width * 3) as i32, &i.data)?;
        let rgb = rgb.reshape(3, i.height as i32)?;
        let mut g = Mat::default();
        opencv::imgproc::cvt_color_def(&rgb, &mut g, opencv::imgproc::COLOR_RGB2GRAY)?;
        Ok(g)
    };
    let begin = Instant::now();
    let mut n_sgbm: usize = 0;
    for pair in images.chunks_exact(2) {
        let (l, r) = (grey(&pair[0])?, grey(&pair[1])?);
        let mut disparity = Mat::default();
        sgbm.compute(&l, &r, &mut disparity)?;
        n_sgbm += 1;
    }
    let sgbm_ms = begin.elapsed().as_secs_f64() * 1e3 / n_sgbm.max(1) as f64;
    Ok((n_sgbm, sgbm_ms))
}
