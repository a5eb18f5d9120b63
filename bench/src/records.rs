//! Channel records as CSV files: a `time` column in seconds, then one column per channel,
//! named by role (`acc_FL` … `acc_RR`, `z`, `pitch`, `roll`, see
//! [`bumpstop_models::channels::ChannelRole`]). Rows must be equally spaced in time.

use std::path::Path;

use anyhow::{Context, Result, bail};
use bumpstop_models::channels::ChannelRecord;

/// Reads a record; errors name the file, the line and the column.
pub fn read_csv(path: &Path) -> Result<ChannelRecord> {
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
    let mut time = Vec::new();
    let mut data = vec![Vec::new(); header.len() - 1];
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
            let v: f64 = cell.trim().parse().map_err(|_| {
                anyhow::anyhow!(
                    "{file}:{line}: column `{}`: expected a number, got {cell:?}",
                    header[c]
                )
            })?;
            if c == 0 {
                time.push(v)
            } else {
                data[c - 1].push(v)
            }
        }
    }
    if time.len() < 2 {
        bail!(
            "{file}: expected at least two rows of samples, got {}",
            time.len()
        );
    }
    let dt = (time[time.len() - 1] - time[0]) / (time.len() - 1) as f64;
    if !(dt > 0.0 && dt.is_finite()) {
        bail!(
            "{file}: column `time`: expected increasing times, got {} … {}",
            time[0],
            time[time.len() - 1]
        );
    }
    if let Some(k) = (1..time.len()).find(|&k| ((time[k] - time[k - 1]) / dt - 1.0).abs() > 1e-3) {
        bail!(
            "{file}:{}: column `time`: expected equal steps of {dt} s, got {} s",
            k + 2,
            time[k] - time[k - 1]
        );
    }
    Ok(ChannelRecord {
        rate_hz: 1.0 / dt,
        start_s: time[0],
        names: header[1..].to_vec(),
        data,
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
