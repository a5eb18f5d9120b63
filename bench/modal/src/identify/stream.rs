//! Correlations of a record, computed in one pass or streamed in blocks, and the checks on its
//! rate and length.

use super::*;

/// The spectral accumulator of the road-model fit for `names` at `rate_hz`, if `cfg` knows the
/// road and the window is long enough to mean anything.
pub fn spectral_accumulator(
    names: &[String],
    rate_hz: f64,
    cfg: &IdentifyConfig,
) -> Option<SpectralAccumulator> {
    cfg.road?;
    let segment = (cfg.model_segment_s * rate_hz).round() as usize;
    (segment >= 16).then(|| {
        SpectralAccumulator::new(
            rate_hz,
            segment,
            names
                .iter()
                .map(|n| differences_for(ChannelRole::from_name(n)))
                .collect(),
            cfg.model_band_hz,
            cfg.jackknife_groups,
        )
    })
}

/// The highest sample rate a record may have, Hz (chosen: a thousand times a vehicle record's
/// 100 Hz, ten times a fast IMU's). A record whose time steps imply a higher rate is refused,
/// never given segment buffers sized for it.
pub const MAX_RATE_HZ: f64 = 100_000.0;

/// Samples per ACS segment at `rate_hz`, checked against the block rows asked for.
pub fn segment_samples(rate_hz: f64, cfg: &IdentifyConfig) -> Result<usize, ModalError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
        return Err(ModalError::Params(format!(
            "a sample rate of {rate_hz} Hz: expected one above 0 and at most {MAX_RATE_HZ} Hz \
             (are the time stamps in seconds?)"
        )));
    }
    let segment = (cfg.segment_s * rate_hz).round() as usize;
    let needed = 2 * cfg.ssi.block_rows + 1;
    if cfg.segment_s.is_nan() || cfg.segment_s <= 0.0 || segment <= needed {
        return Err(ModalError::Params(format!(
            "{} s segments at {rate_hz} Hz hold {segment} samples: {} block rows need more than {needed}",
            cfg.segment_s, cfg.ssi.block_rows
        )));
    }
    Ok(segment)
}

/// The largest correlation lag any pass of `cfg` reads at `rate_hz`.
pub fn max_lag(rate_hz: f64, channels: usize, cfg: &IdentifyConfig) -> Result<usize, ModalError> {
    let mut plans = plain_plan(rate_hz, cfg);
    if let Some(road) = cfg.road {
        plans.extend(corrected_plan(rate_hz, channels, cfg, road)?);
    }
    Ok(plans
        .iter()
        .map(|p| p.ssi.lag_offset + 2 * p.ssi.block_rows)
        .max()
        .expect("a plan"))
}

/// Refuses a channel that is constant (`lo`..`hi` its range).
pub fn check_varies(name: &str, lo: f64, hi: f64) -> Result<(), ModalError> {
    if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
        return Err(ModalError::Channel {
            channel: name.to_string(),
            message: "is constant, expected a varying signal".into(),
        });
    }
    Ok(())
}

/// Refuses a record without one whole segment.
pub fn check_enough(
    samples: usize,
    segments: usize,
    rate_hz: f64,
    segment_s: f64,
) -> Result<(), ModalError> {
    if segments == 0 {
        return Err(ModalError::Record(format!(
            "{samples} samples at {rate_hz} Hz: expected at least one whole {segment_s} s segment"
        )));
    }
    Ok(())
}

/// Takes a record's samples one row at a time and accumulates what an identification needs (the
/// segments' correlations, the road-model fit's spectra), holding one segment: memory does not
/// grow with the record. Checks every sample is finite, and on [`Self::finish`] that every
/// channel varies and one whole segment came.
#[allow(missing_debug_implementations)]
pub struct CorrelationStream {
    names: Vec<String>,
    rate_hz: f64,
    segment_s: f64,
    segment_len: usize,
    segment: Vec<Vec<f64>>,
    corr: SegmentedCorrelations,
    spectra: Option<SpectralAccumulator>,
    range: Vec<(f64, f64)>,
    samples: usize,
    /// One row for the spectral accumulator (reused).
    row: Vec<f64>,
}

impl CorrelationStream {
    /// A stream of the channels `names` sampled at `rate_hz`, to identify as `cfg` says; refuses no
    /// channels, and a rate or segment length `cfg`'s block rows cannot use.
    pub fn new(names: &[String], rate_hz: f64, cfg: &IdentifyConfig) -> Result<Self, ModalError> {
        if names.is_empty() {
            return Err(ModalError::Record("no channels".into()));
        }
        let l = names.len();
        let segment_len = segment_samples(rate_hz, cfg)?;
        Ok(Self {
            names: names.to_vec(),
            rate_hz,
            segment_s: cfg.segment_s,
            segment_len,
            segment: vec![Vec::with_capacity(segment_len); l],
            corr: SegmentedCorrelations::new(l, max_lag(rate_hz, l, cfg)?, cfg.jackknife_groups),
            spectra: spectral_accumulator(names, rate_hz, cfg),
            range: vec![(f64::MAX, f64::MIN); l],
            samples: 0,
            row: vec![0.0; l],
        })
    }

    /// One sample of every channel, in the order of the names.
    pub fn push(&mut self, row: &[f64]) -> Result<(), ModalError> {
        let columns: Vec<&[f64]> = row.iter().map(std::slice::from_ref).collect();
        self.extend(&columns)
    }

    /// Equally long runs of samples, one per channel in the order of the names (a whole
    /// in-memory record at once: column by column rather than row by row).
    pub fn extend(&mut self, columns: &[&[f64]]) -> Result<(), ModalError> {
        let n = columns[0].len();
        for (k, c) in columns.iter().enumerate() {
            if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                return Err(ModalError::Channel {
                    channel: self.names[k].clone(),
                    message: format!(
                        "sample {} is {}, expected a finite number",
                        self.samples + i,
                        c[i]
                    ),
                });
            }
            self.range[k] = c
                .iter()
                .fold(self.range[k], |(lo, hi), &v| (lo.min(v), hi.max(v)));
        }
        if let Some(acc) = self.spectra.as_mut() {
            for t in 0..n {
                self.row
                    .iter_mut()
                    .zip(columns)
                    .for_each(|(r, c)| *r = c[t]);
                acc.push(&self.row);
            }
        }
        let mut t = 0;
        while t < n {
            let take = (self.segment_len - self.segment[0].len()).min(n - t);
            for (s, c) in self.segment.iter_mut().zip(columns) {
                s.extend_from_slice(&c[t..t + take]);
            }
            t += take;
            if self.segment[0].len() == self.segment_len {
                self.corr.add_segment(&self.segment);
                self.segment.iter_mut().for_each(Vec::clear);
            }
        }
        self.samples += n;
        Ok(())
    }

    /// The correlations (and spectra) accumulated; refuses a constant channel, and a record without
    /// one whole segment.
    pub fn finish(self) -> Result<CorrelationInput, ModalError> {
        for (name, (lo, hi)) in self.names.iter().zip(&self.range) {
            check_varies(name, *lo, *hi)?;
        }
        check_enough(
            self.samples,
            self.corr.segments,
            self.rate_hz,
            self.segment_s,
        )?;
        Ok(CorrelationInput {
            names: self.names,
            rate_hz: self.rate_hz,
            corr: self.corr,
            spectra: self.spectra.map(SpectralAccumulator::finish),
        })
    }
}

/// Checks an in-memory record (equal lengths, finite, varying, long enough) and accumulates its
/// correlations segment by segment.
pub fn correlations_of(
    record: &ChannelRecord,
    cfg: &IdentifyConfig,
) -> Result<CorrelationInput, ModalError> {
    if record.names.is_empty() {
        return Err(ModalError::Record("no channels".into()));
    }
    let n = record.data[0].len();
    for (name, d) in record.names.iter().zip(&record.data) {
        if d.len() != n {
            return Err(ModalError::Channel {
                channel: name.clone(),
                message: format!(
                    "has {} samples, expected {n} like `{}`",
                    d.len(),
                    record.names[0]
                ),
            });
        }
    }
    let mut stream = CorrelationStream::new(&record.names, record.rate_hz, cfg)?;
    let columns: Vec<&[f64]> = record.data.iter().map(Vec::as_slice).collect();
    stream.extend(&columns)?;
    stream.finish()
}
