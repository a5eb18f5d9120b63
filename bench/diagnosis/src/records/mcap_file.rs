//! MCAP recordings as channel records: the monitor's displacement (recorded, or the monitor run
//! over the file), the truth, the IMU's angles and rates, resampled onto one grid.

use super::*;
use crate::errors::{Context, bail, err};

/// Longest stretch without a sample that resampling bridges by interpolation.
pub const MAX_MCAP_GAP_S: f64 = 0.1;

/// A time series of one channel: (stamp in ns, value).
pub(super) type Series = Vec<(u64, f64)>;

/// Pitch and roll of an attitude world ← body built as pitch about y, then roll about x (the
/// scene's hinge order; a heading about z in front of them changes neither).
pub(super) fn pitch_roll(q: &bumpstop_transport::messages::Quaternion) -> Option<(f64, f64)> {
    let q = nalgebra::Quaternion::new(q.w, q.x, q.y, q.z);
    let n = q.norm();
    if !(n.is_finite() && n > 0.5 && n < 2.0) {
        return None;
    }
    let r = nalgebra::UnitQuaternion::from_quaternion(q).to_rotation_matrix();
    let m = r.matrix();
    Some((
        (-m[(2, 0)]).clamp(-1.0, 1.0).asin(),
        m[(2, 1)].atan2(m[(2, 2)]),
    ))
}

/// The channels an MCAP recording can give: `z` (from a [`ZSource`]), `pitch` and `roll` (from
/// the IMU's orientation: its onboard attitude filter), `pitch_rate` and `roll_rate` (the IMU's
/// gyro, rad/s about its y and x axes: the motion without the filter's tilt corrections, which
/// on a pitching body follow the accelerometer's lever-arm accelerations).
pub const MCAP_CHANNELS: [&str; 5] = ["z", "pitch", "roll", "pitch_rate", "roll_rate"];

/// What an MCAP recording gives when `--channels` names none: the displacement and the gyro's
/// rates ([`bumpstop_models::channels::CAMERA_WITH_RATES`]).
pub const DEFAULT_MCAP_CHANNELS: [&str; 3] = bumpstop_models::channels::CAMERA_WITH_RATES;

/// Indices into [`MCAP_CHANNELS`] of `channels` (empty: [`DEFAULT_MCAP_CHANNELS`]).
pub(super) fn mcap_picked(channels: &[String], file: &std::path::Display) -> Result<Vec<usize>> {
    let wanted: Vec<String> = if channels.is_empty() {
        DEFAULT_MCAP_CHANNELS
            .iter()
            .map(|c| c.to_string())
            .collect()
    } else {
        channels.to_vec()
    };
    pick_channels(&wanted, &MCAP_CHANNELS, file)
}

/// Reads channels of an MCAP recording (`channels`: names of [`MCAP_CHANNELS`]; empty:
/// [`DEFAULT_MCAP_CHANNELS`]) into memory; see [`resample_mcap`].
pub fn read_mcap(
    path: &Path,
    namespace: &str,
    z_source: ZSource,
    rate_hz: f64,
    channels: &[&str],
) -> Result<ChannelRecord> {
    let wanted: Vec<String> = channels.iter().map(|c| c.to_string()).collect();
    let picked = mcap_picked(&wanted, &path.display())?;
    let mut data = vec![Vec::new(); picked.len()];
    let start_s = resample_mcap(path, namespace, z_source, rate_hz, &picked, &mut |row| {
        data.iter_mut().zip(row).for_each(|(d, &v)| d.push(v));
        Ok(())
    })?;
    Ok(ChannelRecord {
        rate_hz,
        start_s,
        names: picked
            .iter()
            .map(|&i| MCAP_CHANNELS[i].to_string())
            .collect(),
        data,
    })
}

/// Streams channels of an MCAP recording (`channels` picks some of [`MCAP_CHANNELS`]; empty:
/// [`DEFAULT_MCAP_CHANNELS`]) through the identification's accumulation: with time-ordered
/// topics memory does not grow with the recording (see [`resample_mcap`]).
pub fn mcap_correlations(
    path: &Path,
    namespace: &str,
    z_source: ZSource,
    rate_hz: f64,
    channels: &[String],
    cfg: &IdentifyConfig,
) -> Result<CorrelationInput> {
    let file = path.display();
    let picked = mcap_picked(channels, &file)?;
    let names: Vec<String> = picked
        .iter()
        .map(|&i| MCAP_CHANNELS[i].to_string())
        .collect();
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("rate_hz: expected a rate > 0, got {rate_hz}");
    }
    let mut stream =
        CorrelationStream::new(&names, rate_hz, cfg).map_err(|e| err!("{file}: {e}"))?;
    resample_mcap(path, namespace, z_source, rate_hz, &picked, &mut |row| {
        stream.push(row).map_err(|e| err!("{file}: {e}"))
    })?;
    stream.finish().map_err(|e| err!("{file}: {e}"))
}

/// Calls `f(channel, stamp_ns, value)` for every sample of [`MCAP_CHANNELS`] in file order
/// (`z` from `z_topic`; pitch, roll and the gyro's rates from each IMU message); returns how
/// many messages on those topics were malformed or had a non-finite value of a channel in
/// `needed` (indices into [`MCAP_CHANNELS`]).
pub(super) fn mcap_samples(
    path: &Path,
    topics: &bumpstop_transport::topics::Topics,
    z_topic: &str,
    z_source: ZSource,
    needed: &[usize],
    f: &mut dyn FnMut(usize, u64, f64) -> Result<()>,
) -> Result<u64> {
    use bumpstop_transport::messages::{Imu, PointStamped, PoseStamped, decode};
    let file = path.display();
    let reader = std::fs::File::open(path).with_context(|| format!("{file}: cannot read"))?;
    let imu_topic = topics.imu();
    let mut refused = 0u64;
    for m in bumpstop_transport::recording::message_reader(std::io::BufReader::with_capacity(
        1 << 20,
        reader,
    )) {
        let m = m.map_err(|e| err!("{file}: not a readable MCAP file: {e}"))?;
        let topic = &m.channel.topic;
        if *topic == imu_topic {
            let Ok(imu) = decode::<Imu>(&m.data) else {
                refused += 1;
                continue;
            };
            let t = imu.header.stamp.nanoseconds();
            let angles = pitch_roll(&imu.orientation);
            let w = imu.angular_velocity;
            let rates = [w.x, w.y]
                .iter()
                .all(|v| v.is_finite())
                .then_some((w.y, w.x));
            for (c, value) in [(1, angles.map(|a| a.0)), (2, angles.map(|a| a.1))]
                .into_iter()
                .chain([(3, rates.map(|r| r.0)), (4, rates.map(|r| r.1))])
            {
                if let Some(v) = value {
                    f(c, t, v)?;
                }
            }
            let missing = |c: usize| needed.contains(&c);
            if (angles.is_none() && (missing(1) || missing(2)))
                || (rates.is_none() && (missing(3) || missing(4)))
            {
                refused += 1;
            }
        } else if topic == z_topic {
            let sample = match z_source {
                ZSource::Truth => decode::<PoseStamped>(&m.data)
                    .ok()
                    .map(|p| (p.header.stamp.nanoseconds(), p.pose.position.z)),
                _ => decode::<PointStamped>(&m.data)
                    .ok()
                    .map(|p| (p.header.stamp.nanoseconds(), p.point.z)),
            };
            match sample.filter(|s| s.1.is_finite()) {
                Some((t, v)) => f(0, t, v)?,
                None => refused += 1,
            }
        }
    }
    Ok(refused)
}

/// Resamples the channels `picked` (indices into [`MCAP_CHANNELS`]: `z` from `z_source`, the
/// others from the IMU) of an MCAP recording onto a common grid at `rate_hz` by linear
/// interpolation over the span they all cover, handing each row (in `picked`'s order) to `row`;
/// returns the grid's start in seconds. When `z_source` is a monitor method and the recording holds no
/// monitor output, the monitor runs over the recording first (its output is held in memory).
///
/// Two passes over the file: the first finds each channel's span; the second interpolates as the
/// messages come, so memory holds only what one topic runs ahead of another in the file. A
/// channel whose stamps go back somewhere is read whole and sorted instead. Errors name the file,
/// the channel and the topic; a gap longer than [`MAX_MCAP_GAP_S`] is refused.
pub fn resample_mcap(
    path: &Path,
    namespace: &str,
    z_source: ZSource,
    rate_hz: f64,
    picked: &[usize],
    row: &mut dyn FnMut(&[f64]) -> Result<()>,
) -> Result<f64> {
    use bumpstop_transport::topics::Topics;
    let file = path.display();
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("rate_hz: expected a rate > 0, got {rate_hz}");
    }
    let topics = Topics::new(namespace);
    let z_topic = match z_source.method() {
        Some(m) => topics.displacement(m),
        None => topics.camera_pose(),
    };
    let topic_of = |c: usize| {
        if c == 0 {
            z_topic.clone()
        } else {
            topics.imu()
        }
    };
    // Position in `picked` of each MCAP channel, if picked.
    let slot: Vec<Option<usize>> = (0..MCAP_CHANNELS.len())
        .map(|c| picked.iter().position(|&p| p == c))
        .collect();
    let n_picked = picked.len();
    let (spans, mut z_memory) =
        first_pass(path, namespace, &topics, &z_topic, z_source, picked, &slot)?;
    let (start, end) = overlap(&spans, picked, &file, &topic_of)?;
    let step_ns = 1e9 / rate_hz;
    let n = ((end - start) as f64 / step_ns).floor() as usize + 1;
    let mut grids: Vec<Resampler> = (0..n_picked)
        .map(|_| Resampler::new(start, step_ns, n))
        .collect();
    let mut emitted = 0usize;
    // `c` is an MCAP channel; one not picked is passed over.
    let feed = |grids: &mut [Resampler], c: usize, t: u64, v: f64| -> Result<()> {
        let Some(i) = slot[c] else {
            return Ok(());
        };
        grids[i].push(t, v).map_err(|(t0, t1)| {
            err!(
                "{file}: channel `{}` (`{}`): no sample between {:.3} s and {:.3} s, expected gaps under {MAX_MCAP_GAP_S} s",
                MCAP_CHANNELS[c],
                topic_of(c),
                t0 as f64 * 1e-9,
                t1 as f64 * 1e-9
            )
        })
    };
    let mut values = vec![0.0; n_picked];
    let mut drain = |grids: &mut [Resampler]| -> Result<()> {
        while grids.iter().all(|g| !g.ready.is_empty()) {
            for (v, g) in values.iter_mut().zip(grids.iter_mut()) {
                *v = g.ready.pop_front().expect("ready");
            }
            row(&values)?;
            emitted += 1;
        }
        Ok(())
    };
    if spans.iter().all(|s| s.ordered) {
        let mut z_next = 0;
        mcap_samples(path, &topics, &z_topic, z_source, picked, &mut |c, t, v| {
            if let Some(z) = &z_memory {
                while z_next < z.len() && z[z_next].0 <= t {
                    feed(&mut grids, 0, z[z_next].0, z[z_next].1)?;
                    z_next += 1;
                }
            }
            feed(&mut grids, c, t, v)?;
            drain(&mut grids)
        })?;
        for &(t, v) in z_memory.iter().flatten().skip(z_next) {
            feed(&mut grids, 0, t, v)?;
        }
    } else {
        let series = read_sorted(path, &topics, &z_topic, z_source, picked, z_memory.take())?;
        for (c, s) in series.iter().enumerate() {
            for &(t, v) in s {
                feed(&mut grids, c, t, v)?;
            }
        }
    }
    grids.iter_mut().for_each(Resampler::finish);
    drain(&mut grids)?;
    if emitted != n {
        bail!("{file}: resampled {emitted} of {n} grid points (a bug: please report it)");
    }
    Ok(start as f64 * 1e-9)
}

/// The first pass over the file: each picked channel's span, in `picked`'s order; and, when
/// z is a monitor method the recording holds no output of, z from a run of the monitor over
/// the recording (held in memory).
fn first_pass(
    path: &Path,
    namespace: &str,
    topics: &bumpstop_transport::topics::Topics,
    z_topic: &str,
    z_source: ZSource,
    picked: &[usize],
    slot: &[Option<usize>],
) -> Result<(Vec<Span>, Option<Series>)> {
    let file = path.display();
    let mut spans = vec![Span::default(); picked.len()];
    let refused = mcap_samples(path, topics, z_topic, z_source, picked, &mut |c, t, _| {
        if let Some(i) = slot[c] {
            spans[i].add(t);
        }
        Ok(())
    })?;
    if refused > 0 {
        eprintln!("{file}: {refused} malformed or non-finite messages skipped");
    }
    // z from the monitor run over the recording, when the recording has none.
    let mut z_memory: Option<Series> = None;
    let z_slot = slot[0];
    if z_slot.is_some_and(|i| spans[i].count == 0) && z_source != ZSource::Truth {
        let method = z_source.method().expect("a monitor method");
        eprintln!("{file}: no `{z_topic}` recorded; running the monitor over the recording");
        let z = monitor_z(path, namespace, method)?;
        let i = z_slot.expect("z is picked");
        spans[i] = Span::default();
        z.iter().for_each(|p| spans[i].add(p.0));
        z_memory = Some(z);
    }
    Ok((spans, z_memory))
}

/// Every picked channel's samples, read whole and sorted by stamp: for recordings whose stamps
/// go back somewhere. `z`, when given, stands for channel 0.
fn read_sorted(
    path: &Path,
    topics: &bumpstop_transport::topics::Topics,
    z_topic: &str,
    z_source: ZSource,
    picked: &[usize],
    z: Option<Series>,
) -> Result<Vec<Series>> {
    let mut series: Vec<Series> = vec![Series::new(); MCAP_CHANNELS.len()];
    mcap_samples(path, topics, z_topic, z_source, picked, &mut |c, t, v| {
        if picked.contains(&c) {
            series[c].push((t, v));
        }
        Ok(())
    })?;
    if let Some(z) = z {
        series[0] = z;
    }
    for s in &mut series {
        s.sort_by_key(|p| p.0);
    }
    Ok(series)
}

/// The given monitor method's displacement from a run of the monitor over the recording, by
/// stamp.
fn monitor_z(path: &Path, namespace: &str, method: &str) -> Result<Series> {
    let (samples, _, _) = bumpstop_monitor::recording::run_recording(
        path,
        namespace,
        bumpstop_monitor::MonitorOptions::default(),
    )?;
    let mut z: Series = samples
        .iter()
        .filter_map(|s| {
            let v = match method {
                "exact" => s.exact_m,
                "vision" => s.vision_m,
                _ => s.paper_m,
            };
            v.map(|v| (s.stamp_ns, v))
        })
        .collect();
    z.sort_by_key(|p| p.0);
    z.dedup_by_key(|p| p.0);
    Ok(z)
}

/// The span every picked channel covers, `(first, last)` stamps in ns: each channel needs two
/// samples, and the spans must overlap.
fn overlap(
    spans: &[Span],
    picked: &[usize],
    file: &std::path::Display<'_>,
    topic_of: &dyn Fn(usize) -> String,
) -> Result<(u64, u64)> {
    for (span, &c) in spans.iter().zip(picked) {
        if span.count < 2 {
            bail!(
                "{file}: channel `{}`: expected samples on `{}`, found {}",
                MCAP_CHANNELS[c],
                topic_of(c),
                span.count
            );
        }
    }
    let start = spans
        .iter()
        .map(|s| s.first_ns)
        .max()
        .context("no channels picked")?;
    let end = spans
        .iter()
        .map(|s| s.last_ns)
        .min()
        .context("no channels picked")?;
    if end <= start {
        let names: Vec<&str> = picked.iter().map(|&c| MCAP_CHANNELS[c]).collect();
        bail!(
            "{file}: the channels {} do not overlap in time",
            names.join(", ")
        );
    }
    Ok((start, end))
}
