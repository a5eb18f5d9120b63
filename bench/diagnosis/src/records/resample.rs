//! Irregular stamped series onto a regular grid: linear interpolation, gaps refused.

use super::*;
use crate::errors::{Context, bail, err};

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
                err!(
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
pub(super) struct Resampler {
    pub(super) start_ns: u64,
    pub(super) step_ns: f64,
    pub(super) n: usize,
    pub(super) next: usize,
    pub(super) previous: Option<(u64, f64)>,
    pub(super) ready: std::collections::VecDeque<f64>,
}

impl Resampler {
    pub(super) fn new(start_ns: u64, step_ns: f64, n: usize) -> Self {
        Self {
            start_ns,
            step_ns,
            n,
            next: 0,
            previous: None,
            ready: std::collections::VecDeque::new(),
        }
    }

    pub(super) fn grid_ns(&self, k: usize) -> u64 {
        self.start_ns + (k as f64 * self.step_ns).round() as u64
    }

    /// A sample at `t` no earlier than the previous one (a repeated stamp keeps the first); on a
    /// gap that a grid point falls in, the gap's ends.
    pub(super) fn push(&mut self, t: u64, v: f64) -> std::result::Result<(), (u64, u64)> {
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
    pub(super) fn finish(&mut self) {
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
pub(super) struct Span {
    pub(super) count: usize,
    pub(super) first_ns: u64,
    pub(super) last_ns: u64,
    /// Stamps never go back.
    pub(super) ordered: bool,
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
    pub(super) fn add(&mut self, t: u64) {
        if self.count > 0 && t < self.last_ns {
            self.ordered = false;
        }
        self.count += 1;
        self.first_ns = self.first_ns.min(t);
        self.last_ns = self.last_ns.max(t);
    }
}
