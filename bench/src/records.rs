//! Channel records: CSV files (a `time` column in seconds, then one column per channel,
//! named by role (`acc_FL` … `acc_RR`, `z`, `pitch`, `roll`, see
//! [`bumpstop_models::channels::ChannelRole`]). Rows must be equally spaced in time.

use std::path::Path;

use anyhow::{Context, Result, bail};
use bumpstop_models::channels::ChannelRecord;

use crate::modal::correlation::SegmentedCorrelations;
use crate::modal::identify::{
    CorrelationInput, IdentifyConfig, check_enough, check_varies, max_lag, segment_samples,
    spectral_accumulator,
};

/// Streams a record's rows through ACS-SSI's correlation accumulation, one segment in memory at
/// a time: memory does not grow with the record (an hour at 100 Hz reads like two minutes).
/// `channels` picks columns (empty: all). Errors name the file, the line and the column or
/// channel.
pub fn csv_correlations(
    path: &Path,
    channels: &[String],
    cfg: &IdentifyConfig,
) -> Result<CorrelationInput> {
    let file = path.display();
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("{file}: cannot read"))?;
    let header: Vec<String> = reader
        .headers()
        .with_context(|| format!("{file}: cannot read the header"))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    if header.first().map(String::as_str) != Some("time") {
        bail!(
            "{file}:1: expected the first column to be `time` (seconds), got {:?}",
            header.first().map(String::as_str).unwrap_or("")
        );
    }
    if header.len() < 2 {
        bail!("{file}:1: expected at least one channel column after `time`");
    }
    let columns: Vec<usize> = if channels.is_empty() {
        (1..header.len()).collect()
    } else {
        channels
            .iter()
            .map(|c| {
                header[1..]
                    .iter()
                    .position(|h| h == c)
                    .map(|i| i + 1)
                    .ok_or_else(|| {
                        anyhow::anyhow!(
                            "--channels: `{c}` is not a column of {file} (columns: {})",
                            header[1..].join(", ")
                        )
                    })
            })
            .collect::<Result<_>>()?
    };
    let names: Vec<String> = columns.iter().map(|&c| header[c].clone()).collect();
    let l = names.len();
    let modal = |e: crate::modal::ModalError| anyhow::anyhow!("{file}: {e}");
    let mut range = vec![(f64::MAX, f64::MIN); l];
    let mut segment: Vec<Vec<f64>> = vec![Vec::new(); l];
    let (mut first_time, mut previous, mut dt): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut corr: Option<(SegmentedCorrelations, usize)> = None;
    let mut spectra: Option<crate::modal::spectra::SpectralAccumulator> = None;
    let mut first_row: Vec<f64> = Vec::new();
    let mut picked = vec![0.0; l];
    let mut samples = 0usize;
    let mut values = vec![0.0; header.len()];
    for (i, row) in reader.records().enumerate() {
        let line = i + 2;
        let row = row.with_context(|| format!("{file}:{line}: malformed row"))?;
        if row.len() != header.len() {
            bail!(
                "{file}:{line}: expected {} columns like the header, got {}",
                header.len(),
                row.len()
            );
        }
        for (c, cell) in row.iter().enumerate() {
            values[c] = cell.trim().parse().map_err(|_| {
                anyhow::anyhow!(
                    "{file}:{line}: column `{}`: expected a number, got {cell:?}",
                    header[c]
                )
            })?;
        }
        let t = values[0];
        match samples {
            0 => first_time = t,
            1 => {
                dt = t - first_time;
                if !(dt > 0.0 && dt.is_finite()) {
                    bail!(
                        "{file}:{line}: column `time`: expected increasing times, got {first_time} then {t}"
                    );
                }
                let rate = 1.0 / dt;
                let seg = segment_samples(rate, cfg).map_err(modal)?;
                let lags = max_lag(rate, l, cfg).map_err(modal)?;
                corr = Some((
                    SegmentedCorrelations::new(l, lags, cfg.jackknife_groups),
                    seg,
                ));
                spectra = spectral_accumulator(&names, rate, cfg);
                if let Some(acc) = spectra.as_mut() {
                    acc.push(&first_row);
                }
            }
            _ => {
                if ((t - previous) / dt - 1.0).abs() > 1e-3 {
                    bail!(
                        "{file}:{line}: column `time`: expected equal steps of {dt} s, got {} s",
                        t - previous
                    );
                }
            }
        }
        previous = t;
        for (k, &c) in columns.iter().enumerate() {
            let v = values[c];
            if !v.is_finite() {
                bail!(
                    "{file}:{line}: channel `{}`: sample {samples} is {v}, expected a finite number",
                    names[k]
                );
            }
            range[k] = (range[k].0.min(v), range[k].1.max(v));
            segment[k].push(v);
            picked[k] = v;
        }
        match spectra.as_mut() {
            Some(acc) => acc.push(&picked),
            None if samples == 0 => first_row = picked.clone(),
            None => {}
        }
        samples += 1;
        if let Some((corr, seg)) = corr.as_mut()
            && segment[0].len() == *seg
        {
            corr.add_segment(&segment);
            segment.iter_mut().for_each(Vec::clear);
        }
    }
    let Some((corr, _)) = corr else {
        bail!("{file}: expected at least two rows of samples, got {samples}");
    };
    for (name, (lo, hi)) in names.iter().zip(&range) {
        check_varies(name, *lo, *hi).map_err(modal)?;
    }
    check_enough(samples, corr.segments, 1.0 / dt, cfg).map_err(modal)?;
    Ok(CorrelationInput {
        names,
        rate_hz: 1.0 / dt,
        corr,
        spectra: spectra.map(crate::modal::spectra::SpectralAccumulator::finish),
    })
}

/// Writes a record atomically.
pub fn write_csv(path: &Path, record: &ChannelRecord) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["time".to_string()];
    header.extend(record.names.iter().cloned());
    w.write_record(&header)?;
    for k in 0..record.len() {
        let mut row = vec![format!("{:.6}", record.start_s + k as f64 / record.rate_hz)];
        row.extend(record.data.iter().map(|c| format!("{:e}", c[k])));
        w.write_record(&row)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    crate::commands::write_atomically(path, &bytes)
}

/// Where the `z` channel of a record read from an MCAP recording comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ZSource {
    /// The monitor's `exact` displacement (recorded, or computed by running the monitor)
    Exact,
    /// The monitor's `vision` displacement
    Vision,
    /// The monitor's `paper` displacement
    Paper,
    /// The simulator's true camera pose (`truth/camera_pose`)
    Truth,
}

impl ZSource {
    fn method(self) -> Option<&'static str> {
        match self {
            Self::Exact => Some("exact"),
            Self::Vision => Some("vision"),
            Self::Paper => Some("paper"),
            Self::Truth => None,
        }
    }
}

/// Whether a file starts with the MCAP magic bytes.
pub fn is_mcap(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && magic == *b"\x89MCAP0\r\n"
}

/// Longest stretch without a sample that resampling bridges by interpolation.
pub const MAX_MCAP_GAP_S: f64 = 0.1;

/// A time series of one channel: (stamp in ns, value).
type Series = Vec<(u64, f64)>;

/// Pitch and roll of an attitude world ← body built as pitch about y, then roll about x (the
/// scene's hinge order; a heading about z in front of them changes neither).
fn pitch_roll(q: &bumpstop_sensors::messages::Quaternion) -> Option<(f64, f64)> {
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

/// Reads the rigid-body channels `z` (from `z_source`), `pitch`, `roll` (from the IMU's
/// orientation) of an MCAP recording, resampled onto a common grid at `rate_hz` by linear
/// interpolation over the span all three cover. When `z_source` is a monitor method and the
/// recording holds no monitor output, the monitor runs over the recording first. Errors name the
/// file, the channel and the topic; a gap longer than [`MAX_MCAP_GAP_S`] is refused.
pub fn read_mcap(
    path: &Path,
    namespace: &str,
    z_source: ZSource,
    rate_hz: f64,
) -> Result<ChannelRecord> {
    use bumpstop_sensors::messages::{Imu, PointStamped, PoseStamped, decode};
    use bumpstop_sensors::topics::Topics;
    let file = path.display();
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("--rate-hz: expected a rate > 0, got {rate_hz}");
    }
    let topics = Topics::new(namespace);
    let z_topic = match z_source.method() {
        Some(m) => topics.displacement(m),
        None => topics.camera_pose(),
    };
    let reader = std::fs::File::open(path).with_context(|| format!("{file}: cannot read"))?;
    let (mut z, mut pitch, mut roll): (Series, Series, Series) = Default::default();
    let mut refused = 0u64;
    for m in mcap::io::MessageReader::new(std::io::BufReader::with_capacity(1 << 20, reader)) {
        let m = m.map_err(|e| anyhow::anyhow!("{file}: not a readable MCAP file: {e}"))?;
        let topic = &m.channel.topic;
        if *topic == topics.imu() {
            match decode::<Imu>(&m.data).ok().and_then(|imu| {
                pitch_roll(&imu.orientation).map(|a| (imu.header.stamp.nanoseconds(), a))
            }) {
                Some((t, (p, r))) => {
                    pitch.push((t, p));
                    roll.push((t, r));
                }
                None => refused += 1,
            }
        } else if *topic == z_topic {
            let sample = match z_source {
                ZSource::Truth => decode::<PoseStamped>(&m.data)
                    .ok()
                    .map(|p| (p.header.stamp.nanoseconds(), p.pose.position.z)),
                _ => decode::<PointStamped>(&m.data)
                    .ok()
                    .map(|p| (p.header.stamp.nanoseconds(), p.point.z)),
            };
            match sample.filter(|s| s.1.is_finite()) {
                Some(s) => z.push(s),
                None => refused += 1,
            }
        }
    }
    if refused > 0 {
        eprintln!("{file}: {refused} malformed or non-finite messages skipped");
    }
    if z.is_empty() && z_source != ZSource::Truth {
        let method = z_source.method().expect("a monitor method");
        eprintln!("{file}: no `{z_topic}` recorded; running the monitor over the recording");
        let (samples, _, _) = crate::commands::monitor::run_recording(
            path,
            namespace,
            crate::monitor::MarkerHeights::default(),
            false,
        )?;
        z = samples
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
    }
    let mut channels = [
        ("z", z, z_topic),
        ("pitch", pitch, topics.imu()),
        ("roll", roll, topics.imu()),
    ];
    for (name, s, topic) in &mut channels {
        if s.len() < 2 {
            bail!(
                "{file}: channel `{name}`: expected samples on `{topic}`, found {}",
                s.len()
            );
        }
        s.sort_by_key(|p| p.0);
        s.dedup_by_key(|p| p.0);
    }
    let start = channels
        .iter()
        .map(|c| c.1[0].0)
        .max()
        .expect("three channels");
    let end = channels
        .iter()
        .map(|c| c.1[c.1.len() - 1].0)
        .min()
        .expect("three channels");
    if end <= start {
        bail!("{file}: the channels z, pitch and roll do not overlap in time");
    }
    let step_ns = 1e9 / rate_hz;
    let n = ((end - start) as f64 / step_ns).floor() as usize + 1;
    let mut data = Vec::with_capacity(3);
    for (name, s, topic) in &channels {
        let mut out = Vec::with_capacity(n);
        let mut j = 0;
        for k in 0..n {
            let t = start + (k as f64 * step_ns).round() as u64;
            while j + 2 < s.len() && s[j + 1].0 <= t {
                j += 1;
            }
            let ((t0, v0), (t1, v1)) = (s[j], s[j + 1]);
            if (t1 - t0) as f64 * 1e-9 > MAX_MCAP_GAP_S {
                bail!(
                    "{file}: channel `{name}` (`{topic}`): no sample between {:.3} s and {:.3} s, expected gaps under {MAX_MCAP_GAP_S} s",
                    t0 as f64 * 1e-9,
                    t1 as f64 * 1e-9
                );
            }
            let w = (t.min(t1) - t0.min(t)) as f64 / (t1 - t0) as f64;
            out.push(v0 + (v1 - v0) * w);
        }
        data.push(out);
    }
    Ok(ChannelRecord {
        rate_hz,
        start_s: start as f64 * 1e-9,
        names: channels.iter().map(|c| c.0.to_string()).collect(),
        data,
    })
}
