//! Channel records: CSV files (a `time` column in seconds, then one column per channel,
//! named by role (`acc_FL` … `acc_RR`, `z`, `pitch`, `roll`, see
//! [`bumpstop_models::channels::ChannelRole`]). Rows must be equally spaced in time.

use std::path::Path;

use anyhow::{Context, Result, bail};
use bumpstop_models::channels::ChannelRecord;

use bumpstop_modal::identify::{CorrelationInput, CorrelationStream, IdentifyConfig};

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
    regular_file(path)?;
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
    let columns: Vec<usize> = pick_channels(channels, &header[1..], &file)?
        .into_iter()
        .map(|i| i + 1)
        .collect();
    let names: Vec<String> = columns.iter().map(|&c| header[c].clone()).collect();
    let modal = |e: bumpstop_modal::ModalError| anyhow::anyhow!("{file}: {e}");
    // Two passes: the first finds the sample rate from the whole span (the first step alone,
    // rounded to the file's decimals, can be 1e-4 off: at 300 Hz with six decimals a 40 s
    // window then misses the record's end by a sample), the second streams the samples.
    let rows_of = |stream: Option<&mut CorrelationStream>, dt: f64| -> Result<CsvSpan> {
        let mut reader =
            csv::Reader::from_path(path).with_context(|| format!("{file}: cannot read"))?;
        let mut stream = stream;
        let mut span = CsvSpan::default();
        let mut picked = vec![0.0; names.len()];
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
            // The first pass needs the times only; the second reads (and checks) every cell.
            let cells = if stream.is_some() { row.len() } else { 1 };
            for (c, cell) in row.iter().enumerate().take(cells) {
                values[c] = cell.trim().parse().map_err(|_| {
                    anyhow::anyhow!(
                        "{file}:{line}: column `{}`: expected a number, got {cell:?}",
                        header[c]
                    )
                })?;
            }
            let t = values[0];
            if span.rows == 0 {
                span.first_s = t;
            } else if !(t > span.last_s && t.is_finite()) {
                bail!(
                    "{file}:{line}: column `time`: expected increasing times, got {} then {t}",
                    span.last_s
                );
            } else if dt > 0.0 && ((t - span.last_s) / dt - 1.0).abs() > 1e-3 {
                bail!(
                    "{file}:{line}: column `time`: expected equal steps of {dt} s, got {} s",
                    t - span.last_s
                );
            }
            span.last_s = t;
            span.rows += 1;
            if let Some(s) = stream.as_mut() {
                picked
                    .iter_mut()
                    .zip(&columns)
                    .for_each(|(p, &c)| *p = values[c]);
                s.push(&picked)
                    .map_err(|e| anyhow::anyhow!("{file}:{line}: {e}"))?;
            }
        }
        Ok(span)
    };
    let span = rows_of(None, 0.0)?;
    if span.rows < 2 {
        bail!(
            "{file}: expected at least two rows of samples, got {}",
            span.rows
        );
    }
    let dt = (span.last_s - span.first_s) / (span.rows - 1) as f64;
    let mut stream = CorrelationStream::new(&names, 1.0 / dt, cfg).map_err(modal)?;
    if rows_of(Some(&mut stream), dt)?.rows != span.rows {
        bail!("{file}: changed while being read");
    }
    stream.finish().map_err(modal)
}

/// First and last time of a CSV record and its number of rows.
#[derive(Debug, Default)]
struct CsvSpan {
    first_s: f64,
    last_s: f64,
    rows: usize,
}

/// Indices into `available` of the `--channels` asked for (empty: all of them).
fn pick_channels<S: AsRef<str>>(
    wanted: &[String],
    available: &[S],
    file: &std::path::Display,
) -> Result<Vec<usize>> {
    if wanted.is_empty() {
        return Ok((0..available.len()).collect());
    }
    wanted
        .iter()
        .map(|c| {
            available
                .iter()
                .position(|a| a.as_ref() == c)
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--channels: `{c}` is not a channel of {file} (channels: {})",
                        available
                            .iter()
                            .map(AsRef::as_ref)
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })
        })
        .collect()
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
    crate::output::write_atomically(path, &bytes)
}

/// Where the `z` channel of a record read from an MCAP recording comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
    pub fn method(self) -> Option<&'static str> {
        match self {
            Self::Exact => Some("exact"),
            Self::Vision => Some("vision"),
            Self::Paper => Some("paper"),
            Self::Truth => None,
        }
    }
}

/// How to read a channel record's channels: for MCAP recordings where z comes from, the grid's
/// rate and the topics' namespace; for both, the channels picked (empty: the default set).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordRead {
    pub z_source: ZSource,
    pub rate_hz: f64,
    pub namespace: String,
    pub channels: Vec<String>,
}

/// A channel record's correlations and spectra, from an MCAP recording or a CSV record (told
/// apart by their first bytes).
pub fn correlations(
    path: &Path,
    read: &RecordRead,
    cfg: &IdentifyConfig,
) -> Result<CorrelationInput> {
    regular_file(path)?;
    if is_mcap(path) {
        mcap_correlations(
            path,
            &read.namespace,
            read.z_source,
            read.rate_hz,
            &read.channels,
            cfg,
        )
    } else {
        csv_correlations(path, &read.channels, cfg)
    }
}

/// Refuses a path that is not a regular file: records are read twice (a CSV's first pass finds
/// its sample rate, an MCAP's each channel's span) and their first bytes say which they are, so
/// a pipe would be half consumed.
pub fn regular_file(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(_) => bail!(
            "{}: expected a regular file (records are read twice); save the stream to a file first",
            path.display()
        ),
        Err(e) => bail!("{}: cannot read: {e}", path.display()),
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
fn pitch_roll(q: &bumpstop_transport::messages::Quaternion) -> Option<(f64, f64)> {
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
fn mcap_picked(channels: &[String], file: &std::path::Display) -> Result<Vec<usize>> {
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
        bail!("--rate-hz: expected a rate > 0, got {rate_hz}");
    }
    let mut stream =
        CorrelationStream::new(&names, rate_hz, cfg).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    resample_mcap(path, namespace, z_source, rate_hz, &picked, &mut |row| {
        stream.push(row).map_err(|e| anyhow::anyhow!("{file}: {e}"))
    })?;
    stream.finish().map_err(|e| anyhow::anyhow!("{file}: {e}"))
}

/// Resamples in-memory time series (each sorted by stamp, stamps in ns; `names` name them in
/// errors) onto one grid at `rate_hz` over `[start_ns, end_ns]`, handing each row to `row` —
/// the same linear interpolation as [`resample_mcap`], and the same refusal of gaps longer than
/// [`MAX_MCAP_GAP_S`]. Each series must cover the span.
pub fn resample_series(
    series: &[&[(u64, f64)]],
    names: &[&str],
    rate_hz: f64,
    (start_ns, end_ns): (u64, u64),
    row: &mut dyn FnMut(&[f64]) -> Result<()>,
) -> Result<()> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("rate: expected a rate > 0, got {rate_hz}");
    }
    if end_ns <= start_ns {
        bail!("an empty span: {start_ns}–{end_ns} ns");
    }
    let step_ns = 1e9 / rate_hz;
    let n = ((end_ns - start_ns) as f64 / step_ns).floor() as usize + 1;
    let mut grids: Vec<Resampler> = series
        .iter()
        .map(|_| Resampler::new(start_ns, step_ns, n))
        .collect();
    for ((g, s), name) in grids.iter_mut().zip(series).zip(names) {
        let (Some(first), Some(last)) = (s.first(), s.last()) else {
            bail!("channel `{name}`: no samples");
        };
        if first.0 > start_ns || last.0 < end_ns {
            bail!(
                "channel `{name}`: its samples span {:.3}–{:.3} s, expected {:.3}–{:.3} s",
                first.0 as f64 * 1e-9,
                last.0 as f64 * 1e-9,
                start_ns as f64 * 1e-9,
                end_ns as f64 * 1e-9
            );
        }
        for &(t, v) in s.iter() {
            g.push(t, v).map_err(|(t0, t1)| {
                anyhow::anyhow!(
                    "channel `{name}`: no sample between {:.3} s and {:.3} s, expected gaps under {MAX_MCAP_GAP_S} s",
                    t0 as f64 * 1e-9,
                    t1 as f64 * 1e-9
                )
            })?;
        }
        g.finish();
    }
    let mut values = vec![0.0; grids.len()];
    for _ in 0..n {
        for (v, g) in values.iter_mut().zip(grids.iter_mut()) {
            *v = g
                .ready
                .pop_front()
                .context("a grid point short (a bug: please report it)")?;
        }
        row(&values)?;
    }
    Ok(())
}

/// One channel's samples as they arrive, linearly interpolated onto the grid start + k·step,
/// k < n; what is interpolated waits in `ready` until the other channels reach it.
struct Resampler {
    start_ns: u64,
    step_ns: f64,
    n: usize,
    next: usize,
    previous: Option<(u64, f64)>,
    ready: std::collections::VecDeque<f64>,
}

impl Resampler {
    fn new(start_ns: u64, step_ns: f64, n: usize) -> Self {
        Self {
            start_ns,
            step_ns,
            n,
            next: 0,
            previous: None,
            ready: std::collections::VecDeque::new(),
        }
    }

    fn grid_ns(&self, k: usize) -> u64 {
        self.start_ns + (k as f64 * self.step_ns).round() as u64
    }

    /// A sample at `t` no earlier than the previous one (a repeated stamp keeps the first); on a
    /// gap that a grid point falls in, the gap's ends.
    fn push(&mut self, t: u64, v: f64) -> std::result::Result<(), (u64, u64)> {
        if let Some((t0, v0)) = self.previous {
            if t <= t0 {
                return Ok(());
            }
            while self.next < self.n && self.grid_ns(self.next) < t {
                if (t - t0) as f64 * 1e-9 > MAX_MCAP_GAP_S {
                    return Err((t0, t));
                }
                let w = (self.grid_ns(self.next) - t0) as f64 / (t - t0) as f64;
                self.ready.push_back(v0 + (v - v0) * w);
                self.next += 1;
            }
        }
        self.previous = Some((t, v));
        Ok(())
    }

    /// The grid points at the last sample's stamp.
    fn finish(&mut self) {
        if let Some((t0, v0)) = self.previous {
            while self.next < self.n && self.grid_ns(self.next) <= t0 {
                self.ready.push_back(v0);
                self.next += 1;
            }
        }
    }
}

/// What the first pass learns of a channel.
#[derive(Debug, Clone, Copy)]
struct Span {
    count: usize,
    first_ns: u64,
    last_ns: u64,
    /// Stamps never go back.
    ordered: bool,
}

impl Default for Span {
    fn default() -> Self {
        Self {
            count: 0,
            first_ns: u64::MAX,
            last_ns: 0,
            ordered: true,
        }
    }
}

impl Span {
    fn add(&mut self, t: u64) {
        if self.count > 0 && t < self.last_ns {
            self.ordered = false;
        }
        self.count += 1;
        self.first_ns = self.first_ns.min(t);
        self.last_ns = self.last_ns.max(t);
    }
}

/// Calls `f(channel, stamp_ns, value)` for every sample of [`MCAP_CHANNELS`] in file order
/// (`z` from `z_topic`; pitch, roll and the gyro's rates from each IMU message); returns how
/// many messages on those topics were malformed or had a non-finite value of a channel in
/// `needed` (indices into [`MCAP_CHANNELS`]).
fn mcap_samples(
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
        let m = m.map_err(|e| anyhow::anyhow!("{file}: not a readable MCAP file: {e}"))?;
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
        bail!("--rate-hz: expected a rate > 0, got {rate_hz}");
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
    let mut spans = vec![Span::default(); n_picked];
    let refused = mcap_samples(path, &topics, &z_topic, z_source, picked, &mut |c, t, _| {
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
        let i = z_slot.expect("z is picked");
        spans[i] = Span::default();
        z.iter().for_each(|p| spans[i].add(p.0));
        z_memory = Some(z);
    }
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
            anyhow::anyhow!(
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
        let mut series: Vec<Series> = vec![Series::new(); MCAP_CHANNELS.len()];
        mcap_samples(path, &topics, &z_topic, z_source, picked, &mut |c, t, v| {
            if slot[c].is_some() {
                series[c].push((t, v));
            }
            Ok(())
        })?;
        if let Some(z) = z_memory.take() {
            series[0] = z;
        }
        for (c, s) in series.iter_mut().enumerate() {
            s.sort_by_key(|p| p.0);
            for &(t, v) in s.iter() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_transport::messages::{Header, Imu, Point, PointStamped, Quaternion, Time};
    use bumpstop_transport::recording::Recorder;

    /// IMU at 400 Hz pitching as 0.01·sin(t), z at 30 Hz as sin(2t); `z_last` writes every z
    /// message after all IMU ones and in reverse (a recorder that flushed a topic late).
    fn write(path: &Path, z_last: bool) {
        let mut rec = Recorder::create(path).unwrap();
        let z: Vec<(Time, PointStamped)> = (0..300u64)
            .map(|k| {
                let t = Time::from_nanoseconds(k * 33_333_333);
                let header = Header {
                    stamp: t,
                    frame_id: "camera".into(),
                };
                let point = Point {
                    x: 0.0,
                    y: 0.0,
                    z: (2.0 * t.nanoseconds() as f64 * 1e-9).sin(),
                };
                (t, PointStamped { header, point })
            })
            .collect();
        let mut next_z = 0;
        for k in 0..4000u64 {
            let t = Time::from_nanoseconds(k * 2_500_000);
            while !z_last && next_z < z.len() && z[next_z].0.nanoseconds() <= t.nanoseconds() {
                rec.write(
                    "bumpstop/monitor/exact/displacement",
                    z[next_z].0,
                    &z[next_z].1,
                )
                .unwrap();
                next_z += 1;
            }
            let half = 0.005 * (t.nanoseconds() as f64 * 1e-9).sin();
            let mut imu = Imu::level(Header {
                stamp: t,
                frame_id: "imu".into(),
            });
            imu.orientation = Quaternion {
                w: half.cos(),
                x: 0.0,
                y: half.sin(),
                z: 0.0,
            };
            imu.angular_velocity.y = 0.01 * (t.nanoseconds() as f64 * 1e-9).cos();
            rec.write("bumpstop/imu/data", t, &imu).unwrap();
        }
        if z_last {
            for (t, p) in z.iter().rev() {
                rec.write("bumpstop/monitor/exact/displacement", *t, p)
                    .unwrap();
            }
        }
        rec.finish().unwrap();
    }

    /// Found by fuzzing (`fuzz/run.sh csv`): time stamps 3·10⁻¹¹ s apart made the reader ask
    /// for 2.6 TB of segment buffers and abort; now a rate it refuses, naming the file.
    #[test]
    fn a_record_at_terahertz_is_refused_not_allocated() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz-csv-rate-of-terahertz.csv");
        let Err(e) = csv_correlations(&path, &[], &IdentifyConfig::default()) else {
            panic!("a record at terahertz read");
        };
        let e = e.to_string();
        assert!(e.contains("fuzz-csv-rate-of-terahertz.csv"), "{e}");
        assert!(e.contains("Hz"), "{e}");
    }

    #[test]
    fn a_csv_rate_comes_from_the_whole_span_not_its_rounded_first_step() {
        // 120 s at 300 Hz with six-decimal stamps: the first step reads 0.003333 s (300.03 Hz),
        // which would make a 40 s window 12 001 samples and leave room for four, not five.
        let dir = std::env::temp_dir().join(format!("bumpstop-csv-rate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r300.csv");
        let mut text = String::from("time,z,pitch\n");
        for k in 0..36_000u32 {
            let t = f64::from(k) / 300.0;
            let hash = |m: u32| f64::from(k.wrapping_mul(m) % 1000) / 1000.0;
            text += &format!(
                "{t:.6},{},{}\n",
                (3.0 * t).sin() + hash(7919),
                hash(104_729)
            );
        }
        std::fs::write(&path, text).unwrap();
        let cfg = IdentifyConfig {
            road: Some(bumpstop_modal::road::RoadKinematics {
                speed_mps: 20.0 / 3.6,
                wheelbase_m: 2.46,
            }),
            ..IdentifyConfig::default()
        };
        let input = csv_correlations(&path, &[], &cfg).unwrap();
        assert!((input.rate_hz - 300.0).abs() < 1e-6, "{}", input.rate_hz);
        assert_eq!(input.spectra.unwrap().windows, 5);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mcap_channels_are_interpolated_onto_the_grid_whatever_the_file_order() {
        let dir = std::env::temp_dir().join(format!("bumpstop-records-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (ordered, late) = (dir.join("ordered.mcap"), dir.join("late.mcap"));
        write(&ordered, false);
        write(&late, true);
        let all = MCAP_CHANNELS;
        let a = read_mcap(&ordered, "bumpstop", ZSource::Exact, 100.0, &all).unwrap();
        let b = read_mcap(&late, "bumpstop", ZSource::Exact, 100.0, &all).unwrap();
        assert_eq!(a, b);
        // The span all three cover: z ends at 299/30 s, the IMU at 3999/400 s.
        assert_eq!(a.len(), 997);
        for k in (0..a.len()).step_by(13) {
            let t = a.start_s + k as f64 / 100.0;
            // Linear interpolation of sin(2t) between samples 1/30 s apart: error ≤ 4·h²/8.
            assert!((a.data[0][k] - (2.0 * t).sin()).abs() < 6e-4, "z at {t}");
            assert!((a.data[1][k] - 0.01 * t.sin()).abs() < 1e-6, "pitch at {t}");
            assert!(a.data[2][k].abs() < 1e-12, "roll at {t}");
            // The gyro's rates, linear between samples 2.5 ms apart.
            assert!(
                (a.data[3][k] - 0.01 * t.cos()).abs() < 1e-7,
                "pitch rate at {t}"
            );
            assert_eq!(a.data[4][k], 0.0, "roll rate at {t}");
        }
        // By default: the displacement and the gyro's rates.
        let rates = read_mcap(&late, "bumpstop", ZSource::Exact, 100.0, &[]).unwrap();
        assert_eq!(rates.names, ["z", "pitch_rate", "roll_rate"]);
        assert_eq!(rates.data[1], a.data[3]);
        // `--channels` picks and orders them; a constant one and an unknown one are refused.
        let cfg = IdentifyConfig {
            segment_s: 2.0,
            ..IdentifyConfig::default()
        };
        let pick = |names: &[&str]| {
            let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
            mcap_correlations(&late, "bumpstop", ZSource::Exact, 100.0, &names, &cfg)
        };
        let input = pick(&["pitch", "z"]).unwrap();
        assert_eq!(input.names, ["pitch", "z"]);
        assert_eq!(input.corr.segments, 4);
        let err = pick(&["z", "roll"]).err().unwrap().to_string();
        assert!(err.contains("late.mcap") && err.contains("`roll`") && err.contains("constant"));
        let err = pick(&["zz"]).err().unwrap().to_string();
        assert!(err.contains("`zz` is not a channel") && err.contains("z, pitch, roll"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
