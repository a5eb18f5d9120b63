//! IMU noise specifications: per triad (gyro, accelerometer) the white noise density, the bias
//! instability and the bias random walk, in the units of Allan-variance analysis; three profiles
//! (`ideal`, `consumer`, `tactical`) and per-key overrides in a scenario's `[imu]` table.
//!
//! Profile values are typical of their class, not of a particular part: `consumer` is an
//! automotive/phone MEMS IMU (gyro 0.014 °/s/√Hz, 8 °/h; accelerometer 120 µg/√Hz, 40 µg),
//! `tactical` a navigation-grade unit (gyro 0.1 °/√h, 1 °/h; accelerometer 30 µg/√Hz, 10 µg).

use serde::{Deserialize, Serialize};

use crate::ModelError;

/// Noise of one sensor triad; every axis gets independent noise with these parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriadNoise {
    /// White noise density N (gyro: rad/s/√Hz, angle random walk; accelerometer: m/s²/√Hz,
    /// velocity random walk). Per sample at rate f the standard deviation is N·√f.
    pub noise_density: f64,
    /// Bias instability B (gyro: rad/s; accelerometer: m/s²): the Allan-deviation floor, made by a
    /// first-order Gauss–Markov bias of correlation time `bias_correlation_s` and standard
    /// deviation B / 0.664.
    pub bias_instability: f64,
    /// Bias random walk K (gyro: rad/s²/√Hz, rate random walk; accelerometer: m/s³/√Hz).
    pub bias_random_walk: f64,
    /// Correlation time of the bias-instability process, seconds.
    pub bias_correlation_s: f64,
}

impl TriadNoise {
    /// No noise and no bias.
    pub const ZERO: TriadNoise = TriadNoise {
        noise_density: 0.0,
        bias_instability: 0.0,
        bias_random_walk: 0.0,
        bias_correlation_s: 100.0,
    };

    /// Whether the triad adds no noise: density, bias instability and bias random walk all 0.
    pub fn is_zero(&self) -> bool {
        self.noise_density == 0.0 && self.bias_instability == 0.0 && self.bias_random_walk == 0.0
    }
}

/// The named noise classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImuProfile {
    /// No noise.
    Ideal,
    /// Automotive/phone-grade MEMS.
    Consumer,
    /// Navigation-grade.
    Tactical,
}

impl ImuProfile {
    /// (gyro, accelerometer) noise of the profile.
    pub fn triads(self) -> (TriadNoise, TriadNoise) {
        let deg = std::f64::consts::PI / 180.0;
        let g = crate::vehicle::GRAVITY_M_PER_S2;
        match self {
            ImuProfile::Ideal => (TriadNoise::ZERO, TriadNoise::ZERO),
            ImuProfile::Consumer => (
                TriadNoise {
                    noise_density: 0.014 * deg,
                    bias_instability: 8.0 * deg / 3600.0,
                    bias_random_walk: 2e-5,
                    bias_correlation_s: 100.0,
                },
                TriadNoise {
                    noise_density: 120e-6 * g,
                    bias_instability: 40e-6 * g,
                    bias_random_walk: 4e-4,
                    bias_correlation_s: 100.0,
                },
            ),
            ImuProfile::Tactical => (
                TriadNoise {
                    noise_density: 0.1 * deg / 60.0,
                    bias_instability: 1.0 * deg / 3600.0,
                    bias_random_walk: 1e-6,
                    bias_correlation_s: 300.0,
                },
                TriadNoise {
                    noise_density: 30e-6 * g,
                    bias_instability: 10e-6 * g,
                    bias_random_walk: 4e-5,
                    bias_correlation_s: 300.0,
                },
            ),
        }
    }
}

/// The `[imu]` table as written: a profile, a seed, and optional `[imu.gyro]`/`[imu.accel]` keys.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuFile {
    /// Base profile; `ideal` when absent.
    pub profile: Option<ImuProfile>,
    /// Seed of the pseudo-random noise; 1 when absent.
    pub seed: Option<u64>,
    /// Per-key overrides of the profile's gyro noise.
    pub gyro: Option<TriadOverrides>,
    /// Per-key overrides of the profile's accelerometer noise.
    pub accel: Option<TriadOverrides>,
}

/// The keys of `[imu.gyro]` or `[imu.accel]` that replace the profile's values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriadOverrides {
    /// Replaces [`TriadNoise::noise_density`]; ≥ 0.
    pub noise_density: Option<f64>,
    /// Replaces [`TriadNoise::bias_instability`]; ≥ 0.
    pub bias_instability: Option<f64>,
    /// Replaces [`TriadNoise::bias_random_walk`]; ≥ 0.
    pub bias_random_walk: Option<f64>,
    /// Replaces [`TriadNoise::bias_correlation_s`], s; > 0.
    pub bias_correlation_s: Option<f64>,
}

/// A checked IMU noise specification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImuNoiseSpec {
    /// The profile the noise is based on.
    pub profile: ImuProfile,
    /// Gyro triad noise.
    pub gyro: TriadNoise,
    /// Accelerometer triad noise.
    pub accel: TriadNoise,
    /// Seed of the pseudo-random noise.
    pub seed: u64,
}

impl Default for ImuNoiseSpec {
    fn default() -> Self {
        Self {
            profile: ImuProfile::Ideal,
            gyro: TriadNoise::ZERO,
            accel: TriadNoise::ZERO,
            seed: 1,
        }
    }
}

impl ImuNoiseSpec {
    /// The profile's noise with the file's overrides applied, checked; `origin` names the file.
    pub fn from_file(file: &ImuFile, origin: &str) -> Result<Self, ModelError> {
        let profile = file.profile.unwrap_or(ImuProfile::Ideal);
        let (mut gyro, mut accel) = profile.triads();
        for (name, triad, o) in [
            ("gyro", &mut gyro, file.gyro),
            ("accel", &mut accel, file.accel),
        ] {
            let Some(o) = o else { continue };
            for (key, slot, value) in [
                ("noise_density", &mut triad.noise_density, o.noise_density),
                (
                    "bias_instability",
                    &mut triad.bias_instability,
                    o.bias_instability,
                ),
                (
                    "bias_random_walk",
                    &mut triad.bias_random_walk,
                    o.bias_random_walk,
                ),
                (
                    "bias_correlation_s",
                    &mut triad.bias_correlation_s,
                    o.bias_correlation_s,
                ),
            ] {
                if let Some(v) = value {
                    let ok = if key == "bias_correlation_s" {
                        v.is_finite() && v > 0.0
                    } else {
                        v.is_finite() && v >= 0.0
                    };
                    if !ok {
                        return Err(ModelError::invalid(
                            origin,
                            &format!("imu.{name}.{key}"),
                            format!(
                                "expected a number {} 0, got {v}",
                                if key == "bias_correlation_s" {
                                    ">"
                                } else {
                                    ">="
                                }
                            ),
                        ));
                    }
                    *slot = v;
                }
            }
        }
        Ok(Self {
            profile,
            gyro,
            accel,
            seed: file.seed.unwrap_or(1),
        })
    }

    /// The attitude filter's tilt (pitch, roll) accuracy the IMU states in its messages, rad:
    /// ideal 1e-5 rad (exact but for interpolation), otherwise 0.5°, which covers the onboard
    /// filter's pitch error over the 70 mm bump at 5–20 km/h for the consumer and the tactical
    /// figures alike: the accelerations the accelerometer feels at the bump (the rig's lever arm
    /// to the pitch centre), not the sensor's grade, make it (the measurement:
    /// docs/results/2026-12-22-constants.md#the-imus-stated-tilt).
    pub fn tilt_sigma_rad(&self) -> f64 {
        if self.is_ideal() {
            1e-5
        } else {
            0.5 * std::f64::consts::PI / 180.0
        }
    }

    /// Whether neither triad adds noise.
    pub fn is_ideal(&self) -> bool {
        self.gyro.is_zero() && self.accel.is_zero()
    }
}
