//! Road inputs: ISO 8608 random profiles (two tracks) and the rectangular bump, and the
//! rigid-wheel envelope through which a tire sees them.
//!
//! A profile is a function of the distance along the road, so a rear wheel at x − wheelbase sees
//! the front wheel's track delayed by wheelbase/speed without any bookkeeping.

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub mod classify;
pub mod crg;
pub mod profile_file;

/// ISO 8608 reference spatial frequency n0, cycles/m.
pub const N0_CYCLES_PER_M: f64 = 0.1;
/// ISO 8608's band of spatial frequencies, 0.011–2.83 cycles/m; profiles follow Gd(n) over it.
pub const BAND_CYCLES_PER_M: (f64, f64) = (0.011, 2.83);

/// ISO 8608 road class, A (best) to H.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RoadClass {
    /// Class A, the smoothest: Gd(n0) = 16e-6 m³.
    A,
    /// Class B: Gd(n0) = 64e-6 m³.
    B,
    /// Class C: Gd(n0) = 256e-6 m³.
    C,
    /// Class D: Gd(n0) = 1024e-6 m³.
    D,
    /// Class E: Gd(n0) = 4096e-6 m³.
    E,
    /// Class F: Gd(n0) = 16384e-6 m³.
    F,
    /// Class G: Gd(n0) = 65536e-6 m³.
    G,
    /// Class H, the roughest: Gd(n0) = 262144e-6 m³.
    H,
}

impl RoadClass {
    /// All eight classes, A to H.
    pub const ALL: [RoadClass; 8] = [
        Self::A,
        Self::B,
        Self::C,
        Self::D,
        Self::E,
        Self::F,
        Self::G,
        Self::H,
    ];

    /// Geometric mean of the class's displacement PSD at n0, m³ (A 16e-6, each class ×4).
    pub fn gd_n0_m3(self) -> f64 {
        16e-6 * 4f64.powi(self as i32)
    }

    /// The displacement PSD Gd(n) = Gd(n0)·(n/n0)⁻², m³, for n in cycles/m.
    pub fn psd_m3(self, n_cycles_per_m: f64) -> f64 {
        self.gd_n0_m3() * (n_cycles_per_m / N0_CYCLES_PER_M).powi(-2)
    }
}

/// The shape of a profile's displacement PSD: ISO 8608's Gd(n) = Gd(n0)·(n/n0)^−w with w = 2 by
/// default, or what measured roads show — another waviness, two slopes meeting at a break, a
/// generator's cut at the band's upper edge. The level Gd(n0) is the class's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSpectrum {
    /// Waviness w (above the break, if there are two slopes); ISO 8608: 2.
    pub waviness: f64,
    /// Two slopes: the waviness below `break_cycles_per_m` (measured roads: often steeper).
    pub waviness_low: Option<f64>,
    /// Where the two slopes meet, cycles/m; the level stays Gd(n0) at n0 whichever side of it.
    pub break_cycles_per_m: f64,
    /// No roughness above this spatial frequency, cycles/m (many generators cut at 2.83).
    pub cut_cycles_per_m: Option<f64>,
}

impl Default for RoadSpectrum {
    fn default() -> Self {
        Self {
            waviness: 2.0,
            waviness_low: None,
            break_cycles_per_m: N0_CYCLES_PER_M,
            cut_cycles_per_m: None,
        }
    }
}

impl RoadSpectrum {
    /// ISO 8608's own shape: one slope, w = 2, no cut (the generator's AR(1) path).
    pub fn is_iso(&self) -> bool {
        self.waviness == 2.0 && self.waviness_low.is_none() && self.cut_cycles_per_m.is_none()
    }

    /// The shape relative to the level at n0: Gd(n)/Gd(n0). Below the ISO band's lower edge
    /// (0.011 cycles/m) the density is held flat, so the profile's variance stays finite.
    pub fn shape(&self, n_cycles_per_m: f64) -> f64 {
        if self.cut_cycles_per_m.is_some_and(|c| n_cycles_per_m > c) {
            return 0.0;
        }
        let n = n_cycles_per_m.max(BAND_CYCLES_PER_M.0);
        let (n0, b, high) = (N0_CYCLES_PER_M, self.break_cycles_per_m, self.waviness);
        let Some(low) = self.waviness_low else {
            return (n / n0).powf(-high);
        };
        // Continuous at the break, the level set at n0 on whichever slope n0 lies.
        match (n >= b, n0 >= b) {
            (true, true) => (n / n0).powf(-high),
            (false, false) => (n / n0).powf(-low),
            (false, true) => (b / n0).powf(-high) * (n / b).powf(-low),
            (true, false) => (b / n0).powf(-low) * (n / b).powf(-high),
        }
    }
}

/// One of the two wheel tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Track {
    /// The left wheels' track.
    Left,
    /// The right wheels' track.
    Right,
}

/// A two-track profile sampled on a regular grid, linear between samples: a seeded ISO 8608
/// one, or one read from a file (`[road] file`: its class as classified — A where it is too
/// short to classify — seed 0, the ISO spectrum's default shape).
#[derive(Debug, Clone, PartialEq)]
pub struct RandomProfile {
    /// Road class: the level Gd(n0).
    pub class: RoadClass,
    /// Shape of the displacement PSD.
    pub spectrum: RoadSpectrum,
    /// Seed of the ChaCha8 stream the profile was drawn from.
    pub seed: u64,
    /// Distance along the road of the first sample, m.
    pub start_m: f64,
    /// Sample spacing, m.
    pub step_m: f64,
    /// Left-track heights, one per sample, m.
    pub left_m: Vec<f64>,
    /// Right-track heights, one per sample, m.
    pub right_m: Vec<f64>,
    /// The file it was read from (`[road] file`); none for a generated one.
    pub file: Option<std::path::PathBuf>,
}

/// Distance over which a profile fades in from flat, so a car settled on flat ground starts smoothly.
const FADE_IN_M: f64 = 5.0;

impl RandomProfile {
    /// Generates `length_m` of road from `start_m` with samples every `step_m`. Each track is
    /// spatially filtered white noise, dh/dx = −a·h + b·ξ(x), whose one-sided PSD
    /// 2·b² / (a² + 4π²n²) is Gd(n0)·(n/n0)⁻² for n ≫ a/2π with b² = 2π²·Gd(n0)·n0²; the corner
    /// a/2π is the ISO band's lower edge, 0.011 cycles/m (−5 % at 0.05 cycles/m). Sampled exactly
    /// (an AR(1) recursion with the process's own step correlation), from a ChaCha8 stream seeded
    /// by `seed` (left and right independent). Unlike a sum of harmonics cut at the band's upper
    /// edge, the spectrum has no brick wall: a rational spectrum, like a real road's roughness
    /// continuing to short wavelengths, which the tire envelope then filters.
    pub fn generate(class: RoadClass, seed: u64, start_m: f64, length_m: f64, step_m: f64) -> Self {
        let n = samples(length_m, step_m);
        let a = 2.0 * PI * BAND_CYCLES_PER_M.0;
        let b2 = 2.0 * PI * PI * class.gd_n0_m3() * N0_CYCLES_PER_M * N0_CYCLES_PER_M;
        let phi = (-a * step_m).exp();
        let stationary_sd = (b2 / (2.0 * a)).sqrt();
        let innovation_sd = stationary_sd * (1.0 - phi * phi).sqrt();
        let track = |stream: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(stream);
            // Start in the stationary distribution, then fade in from flat.
            let mut h = stationary_sd * gauss(&mut rng);
            (0..n)
                .map(|i| {
                    let v = h * fade_in(i as f64 * step_m);
                    h = phi * h + innovation_sd * gauss(&mut rng);
                    v
                })
                .collect::<Vec<f64>>()
        };
        Self {
            class,
            spectrum: RoadSpectrum::default(),
            seed,
            start_m,
            step_m,
            left_m: track(1),
            right_m: track(2),
            file: None,
        }
    }

    /// A profile of any [`RoadSpectrum`]: ISO 8608's shape by [`Self::generate`] (so its seeds
    /// keep their roads), any other by spectral synthesis — each track's Fourier coefficients
    /// complex Gaussian with variance Gd(n)·Δn on a grid of twice the length (the profile is one
    /// period of it, so its two ends are unrelated), inverse FFT, the same 5 m fade-in.
    pub fn generate_shaped(
        class: RoadClass,
        spectrum: RoadSpectrum,
        seed: u64,
        start_m: f64,
        length_m: f64,
        step_m: f64,
    ) -> Self {
        if spectrum.is_iso() {
            return Self::generate(class, seed, start_m, length_m, step_m);
        }
        let n = samples(length_m, step_m);
        let grid = (2 * n).next_power_of_two();
        let dn = 1.0 / (grid as f64 * step_m);
        let ifft = rustfft::FftPlanner::new().plan_fft_inverse(grid);
        let track = |stream: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(stream);
            let mut coefficients = vec![rustfft::num_complex::Complex::new(0.0, 0.0); grid];
            for (k, c) in coefficients.iter_mut().enumerate().take(grid / 2).skip(1) {
                let g = class.gd_n0_m3() * spectrum.shape(k as f64 * dn);
                // Re(Σ c_k e^{iωx}) with c_k ~ CN(0, 2·G·Δn): variance G·Δn per line.
                let sd = (g * dn).sqrt();
                *c = rustfft::num_complex::Complex::new(sd * gauss(&mut rng), sd * gauss(&mut rng));
            }
            ifft.process(&mut coefficients);
            coefficients
                .iter()
                .take(n)
                .enumerate()
                .map(|(i, c)| c.re * fade_in(i as f64 * step_m))
                .collect::<Vec<f64>>()
        };
        Self {
            class,
            spectrum,
            seed,
            start_m,
            step_m,
            left_m: track(1),
            right_m: track(2),
            file: None,
        }
    }

    /// The same kind of road (class, spectrum, extent, sampling) from another seed.
    pub fn reseeded(&self, seed: u64) -> Self {
        Self::generate_shaped(
            self.class,
            self.spectrum,
            seed,
            self.start_m,
            self.end_m() - self.start_m,
            self.step_m,
        )
    }

    /// End of the sampled stretch; beyond it (and before `start_m`) the road is flat.
    pub fn end_m(&self) -> f64 {
        self.start_m + (self.left_m.len() - 1) as f64 * self.step_m
    }

    /// Height of `track` at distance `x_m`, m: linear between samples, 0 outside the samples.
    pub fn height_m(&self, track: Track, x_m: f64) -> f64 {
        let samples = match track {
            Track::Left => &self.left_m,
            Track::Right => &self.right_m,
        };
        let u = (x_m - self.start_m) / self.step_m;
        if u < 0.0 || u >= (samples.len() - 1) as f64 {
            return 0.0;
        }
        // u ≥ 0: truncation is the floor, without a call to libm's.
        let i = u as usize;
        let w = u - i as f64;
        samples[i] * (1.0 - w) + samples[i + 1] * w
    }
}

/// Samples of a profile `length_m` long at `step_m` (at least 16).
fn samples(length_m: f64, step_m: f64) -> usize {
    ((length_m / step_m).ceil() as usize + 1).max(16)
}

/// A standard normal from two uniforms (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(f64::MIN_POSITIVE), rng.random());
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

fn fade_in(distance_m: f64) -> f64 {
    if distance_m >= FADE_IN_M {
        1.0
    } else {
        0.5 - 0.5 * (PI * distance_m / FADE_IN_M).cos()
    }
}

/// The rectangular speed bump across the whole road (paper §4.1: 70 mm high).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    /// Height of the bump, m.
    pub height_m: f64,
    /// Extent along the road.
    pub length_m: f64,
    /// Distance of the bump's leading edge ahead of the front axle's start position.
    pub position_m: f64,
}

impl Bump {
    fn height_at(&self, x_m: f64) -> f64 {
        if x_m >= self.position_m && x_m <= self.position_m + self.length_m {
            self.height_m
        } else {
            0.0
        }
    }
}

/// Everything under the wheels: an optional random profile plus an optional bump.
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// The random profile, if any.
    pub profile: Option<RandomProfile>,
    /// The bump, if any.
    pub bump: Option<Bump>,
    /// Radius of the rigid wheel whose envelope filters the surface.
    pub wheel_radius_m: f64,
}

impl Road {
    /// Height of the random profile alone (no bump) along `track` at distance `x_m`.
    pub fn profile_height_m(&self, track: Track, x_m: f64) -> f64 {
        self.profile
            .as_ref()
            .map_or(0.0, |p| p.height_m(track, x_m))
    }

    /// Height of the visible surface (what the cameras see) at distance `x_m`.
    pub fn surface_height_m(&self, track: Track, x_m: f64) -> f64 {
        self.profile_height_m(track, x_m) + self.bump.map_or(0.0, |b| b.height_at(x_m))
    }

    /// Vertical input to the tire spring at wheel-centre distance `x_m`: how far a rigid wheel of
    /// radius R resting on the surface is lifted, max over |p − x| ≤ R of h(p) + √(R² − (p − x)²) − R.
    /// A point follower of this height is the tire/road interaction of both the MuJoCo model and
    /// the reference; over a rectangular bump the wheel climbs the edge on a circular arc.
    pub fn wheel_input_m(&self, track: Track, x_m: f64) -> f64 {
        let r = self.wheel_radius_m;
        let lift = |p: f64| {
            let d = p - x_m;
            self.surface_height_m(track, p) + (r * r - d * d).max(0.0).sqrt() - r
        };
        let samples = 64;
        let mut best = (0..=samples)
            .map(|i| lift(x_m - r + 2.0 * r * i as f64 / samples as f64))
            .fold(f64::MIN, f64::max);
        if let Some(b) = self.bump {
            // The bump's corners are where the envelope is decided; sample them exactly.
            for edge in [b.position_m, b.position_m + b.length_m] {
                if (edge - x_m).abs() <= r {
                    let d = edge - x_m;
                    let on_edge = self
                        .profile
                        .as_ref()
                        .map_or(0.0, |p| p.height_m(track, edge))
                        + b.height_m;
                    best = best.max(on_edge + (r * r - d * d).sqrt() - r);
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustfft::{FftPlanner, num_complex::Complex};

    /// Welch estimate of the one-sided PSD of `x` (spacing `dx`) with Hann windows, 50 % overlap.
    fn welch_psd(x: &[f64], dx: f64, segment: usize) -> Vec<(f64, f64)> {
        let window: Vec<f64> = (0..segment)
            .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / segment as f64).cos())
            .collect();
        let power: f64 = window.iter().map(|w| w * w).sum();
        let fft = FftPlanner::new().plan_fft_forward(segment);
        let mut acc = vec![0.0; segment / 2];
        let mut count = 0;
        let mut start = 0;
        while start + segment <= x.len() {
            let mut buf: Vec<Complex<f64>> = (0..segment)
                .map(|i| Complex::new(x[start + i] * window[i], 0.0))
                .collect();
            fft.process(&mut buf);
            for (k, a) in acc.iter_mut().enumerate() {
                *a += 2.0 * buf[k].norm_sqr() * dx / power;
            }
            count += 1;
            start += segment / 2;
        }
        acc.iter()
            .enumerate()
            .map(|(k, a)| (k as f64 / (segment as f64 * dx), a / count as f64))
            .collect()
    }

    /// Checks both tracks' Welch PSD against `expected` in octave bands from 0.05 cycles/m up to
    /// `top`: each band averages enough lines that the Welch scatter is a few per cent, so ±20 %
    /// is a genuine spectral check.
    fn assert_spectrum(p: &RandomProfile, top: f64, expected: impl Fn(f64) -> f64) {
        let dx = p.step_m;
        for track in [&p.left_m, &p.right_m] {
            let psd = welch_psd(&track[(FADE_IN_M / dx) as usize..], dx, 4096);
            let mut lo = 0.05;
            while lo < top {
                let hi = (lo * 2.0f64).min(top);
                let band: Vec<_> = psd.iter().filter(|(n, _)| *n >= lo && *n < hi).collect();
                let measured = band.iter().map(|(_, g)| g).sum::<f64>() / band.len() as f64;
                let model = band.iter().map(|(n, _)| expected(*n)).sum::<f64>() / band.len() as f64;
                let ratio = measured / model;
                assert!(
                    (0.8..1.25).contains(&ratio),
                    "band {lo:.3}-{hi:.3} cycles/m: measured/expected = {ratio:.3}"
                );
                lo = hi;
            }
        }
    }

    #[test]
    fn class_b_profile_has_the_iso_8608_spectrum() {
        // The generator's corner at 0.011 cycles/m costs 5 % at the lowest band's edge.
        let p = RandomProfile::generate(RoadClass::B, 7, 0.0, 8000.0, 0.05);
        assert_spectrum(&p, 2.0, |n| RoadClass::B.psd_m3(n));
    }

    #[test]
    fn shaped_profiles_have_their_waviness_slopes_and_cut() {
        let level = RoadClass::C.gd_n0_m3();
        for w in [1.5, 2.5, 3.0] {
            let spectrum = RoadSpectrum {
                waviness: w,
                ..RoadSpectrum::default()
            };
            let p = RandomProfile::generate_shaped(RoadClass::C, spectrum, 3, 0.0, 8000.0, 0.05);
            assert_spectrum(&p, 4.0, |n| level * (n / N0_CYCLES_PER_M).powf(-w));
        }
        // Two slopes (w 3 below 0.2 cycles/m, 2 above, level at n0 on the steep one) and a cut:
        // nothing above it, the slopes below.
        let spectrum = RoadSpectrum {
            waviness: 2.0,
            waviness_low: Some(3.0),
            break_cycles_per_m: 0.2,
            cut_cycles_per_m: Some(2.83),
        };
        let p = RandomProfile::generate_shaped(RoadClass::C, spectrum, 4, 0.0, 8000.0, 0.05);
        let expected = |n: f64| {
            let at_break = level * 2f64.powf(-3.0);
            if n < 0.2 {
                level * (n / N0_CYCLES_PER_M).powf(-3.0)
            } else {
                at_break * (n / 0.2).powf(-2.0)
            }
        };
        assert_spectrum(&p, 2.8, expected);
        let psd = welch_psd(&p.left_m[100..], 0.05, 4096);
        let above: f64 = psd.iter().filter(|(n, _)| *n > 3.0).map(|(_, g)| g).sum();
        let below: f64 = psd
            .iter()
            .filter(|(n, _)| (2.0..2.6).contains(n))
            .map(|(_, g)| g)
            .sum();
        assert!(
            above < 1e-3 * below,
            "cut: {above:e} above 3 cycles/m vs {below:e}"
        );
        // ISO's own shape through the shaped entry point is the AR(1) road of the same seed.
        assert_eq!(
            RandomProfile::generate_shaped(
                RoadClass::B,
                RoadSpectrum::default(),
                5,
                0.0,
                50.0,
                0.05
            ),
            RandomProfile::generate(RoadClass::B, 5, 0.0, 50.0, 0.05)
        );
    }

    #[test]
    fn profiles_are_seeded_and_tracks_differ() {
        let a = RandomProfile::generate(RoadClass::C, 3, 0.0, 100.0, 0.02);
        let b = RandomProfile::generate(RoadClass::C, 3, 0.0, 100.0, 0.02);
        let c = RandomProfile::generate(RoadClass::C, 4, 0.0, 100.0, 0.02);
        assert_eq!(a, b);
        assert_ne!(a.left_m, c.left_m);
        assert_ne!(a.left_m, a.right_m);
        assert_eq!(
            a.height_m(Track::Left, 0.0),
            0.0,
            "profiles fade in from flat"
        );
    }

    #[test]
    fn wheel_climbs_the_bump_edge_on_an_arc() {
        let road = Road {
            profile: None,
            bump: Some(Bump {
                height_m: 0.07,
                length_m: 1.0,
                position_m: 10.0,
            }),
            wheel_radius_m: 0.3,
        };
        assert_eq!(road.wheel_input_m(Track::Left, 9.0), 0.0);
        assert!((road.wheel_input_m(Track::Left, 10.5) - 0.07).abs() < 1e-12);
        // Wheel centre 0.1 m before the edge: the corner touches the tire at 0.3 m radius.
        let expected = 0.07 + (0.09f64 - 0.01).sqrt() - 0.3;
        assert!((road.wheel_input_m(Track::Right, 9.9) - expected).abs() < 1e-12);
        // The edge contact begins where the arc meets the ground: √(R² − (R − H)²) before it.
        let onset = (0.09f64 - 0.23f64.powi(2)).sqrt();
        assert!(road.wheel_input_m(Track::Left, 10.0 - onset - 1e-3) < 1e-9);
        assert!(road.wheel_input_m(Track::Left, 10.0 - onset + 1e-2) > 1e-4);
    }
}
