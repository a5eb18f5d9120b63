//! CSV channel records: read in one streamed pass into correlations, and written. A column
//! [`SPEED_COLUMN`] is the car's speed, not a channel.

use super::*;
use crate::errors::{Context, bail, err};

/// The column of a CSV record that holds the car's forward speed, m/s (optional; not a
/// channel).
pub const SPEED_COLUMN: &str = "speed_mps";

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
    let (_, header) = open_csv(path)?;
    if header.first().map(String::as_str) != Some("time") {
        bail!(
            "{file}:1: expected the first column to be `time` (seconds), got {:?}",
            header.first().map(String::as_str).unwrap_or("")
        );
    }
    if header.len() < 2 {
        bail!("{file}:1: expected at least one channel column after `time`");
    }
    // Channel columns: all after `time` but the speed.
    let channel_columns: Vec<usize> = (1..header.len())
        .filter(|&c| header[c] != SPEED_COLUMN)
        .collect();
    if channel_columns.is_empty() {
        bail!("{file}:1: expected at least one channel column after `time`");
    }
    let available: Vec<&str> = channel_columns
        .iter()
        .map(|&c| header[c].as_str())
        .collect();
    let columns: Vec<usize> = pick_channels(channels, &available, &file)?
        .into_iter()
        .map(|i| channel_columns[i])
        .collect();
    let names: Vec<String> = columns.iter().map(|&c| header[c].clone()).collect();
    let modal = |e: bumpstop_modal::ModalError| err!("{file}: {e}");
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
                    err!(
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
                s.push(&picked).map_err(|e| err!("{file}:{line}: {e}"))?;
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

/// A CSV file's reader, and its header's names trimmed.
fn open_csv(path: &Path) -> Result<(csv::Reader<std::fs::File>, Vec<String>)> {
    let file = path.display();
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("{file}: cannot read"))?;
    let header = reader
        .headers()
        .with_context(|| format!("{file}: cannot read the header"))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    Ok((reader, header))
}

/// A speed column's samples, (stamp ns from the record's first time, m/s), and the record's
/// span, (first, last) ns.
pub type SpeedSamples = (Vec<(u64, f64)>, (u64, u64));

/// The car's speed in a CSV record's [`SPEED_COLUMN`]; `None` where it has no such column.
pub fn csv_speeds(path: &Path) -> Result<Option<SpeedSamples>> {
    let file = path.display();
    let (mut reader, header) = open_csv(path)?;
    let Some(column) = header.iter().position(|h| h == SPEED_COLUMN) else {
        return Ok(None);
    };
    let mut samples = Vec::new();
    let mut first: Option<f64> = None;
    let mut last_ns = 0;
    for (i, row) in reader.records().enumerate() {
        let line = i + 2;
        let row = row.with_context(|| format!("{file}:{line}: malformed row"))?;
        let cell = |c: usize| -> Result<f64> {
            let text = row.get(c).unwrap_or("").trim();
            text.parse().map_err(|_| {
                err!(
                    "{file}:{line}: column `{}`: expected a number, got {text:?}",
                    header[c]
                )
            })
        };
        let t = cell(0)?;
        let t0 = *first.get_or_insert(t);
        let ns = ((t - t0).max(0.0) * 1e9).round() as u64;
        last_ns = ns;
        let v = cell(column)?;
        if !v.is_finite() {
            bail!("{file}:{line}: column `{SPEED_COLUMN}`: expected a finite speed, got {v}");
        }
        samples.push((ns, v));
    }
    Ok(Some((samples, (0, last_ns))))
}

/// First and last time of a CSV record and its number of rows.
#[derive(Debug, Default)]
pub(super) struct CsvSpan {
    pub(super) first_s: f64,
    pub(super) last_s: f64,
    pub(super) rows: usize,
}

/// Indices into `available` of the `--channels` asked for (empty: all of them).
pub(super) fn pick_channels<S: AsRef<str>>(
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
                    err!(
                        "channels: `{c}` is not a channel of {file} (channels: {})",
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
        .map_err(|e| err!("{}: {e}", path.display()))?;
    crate::output::write_atomically(path, &bytes)
}
