//! A real IMU's errors on top of the simulator's ideal readings: white noise, Gauss–Markov bias
//! instability and bias random walk per axis (parameters in [`ImuNoiseSpec`]), and an onboard
//! attitude filter, as a real unit reports orientation from its own noisy gyro and
//! accelerometer rather than the truth.
//!
//! Attitude filter: complementary (Mahony-type, proportional only). The gyro is integrated and
//! the tilt pulled towards the measured gravity direction with gain [`TILT_GAIN_PER_S`] (time
//! constant 5 s: the car's 1–2 Hz pitching stays in the gyro's hands, the bias drift does not
//! accumulate in roll and pitch). Yaw has no reference and drifts with the gyro bias. The filter
//! starts aligned with the truth (a unit levelled at rest before the run).

use bumpstop_models::imu::{ImuNoiseSpec, TriadNoise};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[cfg(feature = "sim")]
use crate::ImuSample;

/// Gain of the attitude filter's tilt correction, 1/s.
pub const TILT_GAIN_PER_S: f64 = 0.2;

#[derive(Debug, Clone)]
struct Triad {
    noise: TriadNoise,
    markov: [f64; 3],
    walk: [f64; 3],
}

/// Noise state of one IMU.
#[derive(Debug, Clone)]
pub struct ImuNoise {
    rate_hz: f64,
    rng: ChaCha8Rng,
    gyro: Triad,
    accel: Triad,
    attitude: Option<UnitQuaternion<f64>>,
    ideal: bool,
}

impl ImuNoise {
    /// Noise for samples at `rate_hz`. The bias-instability processes start in their stationary
    /// distribution (a unit switched on long ago); the random walks start at zero.
    pub fn new(spec: &ImuNoiseSpec, rate_hz: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let mut start = |n: &TriadNoise| -> [f64; 3] {
            std::array::from_fn(|_| n.bias_instability / 0.664 * gauss(&mut rng))
        };
        let gyro = Triad {
            noise: spec.gyro,
            markov: start(&spec.gyro),
            walk: [0.0; 3],
        };
        let accel = Triad {
            noise: spec.accel,
            markov: start(&spec.accel),
            walk: [0.0; 3],
        };
        Self {
            rate_hz,
            rng,
            gyro,
            accel,
            attitude: None,
            ideal: spec.is_ideal(),
        }
    }

    /// One reading of a triad: truth + Gauss–Markov bias + random-walk bias + white noise.
    fn triad(rng: &mut ChaCha8Rng, t: &mut Triad, truth: [f64; 3], rate_hz: f64) -> [f64; 3] {
        let dt = 1.0 / rate_hz;
        let n = t.noise;
        let decay = (-dt / n.bias_correlation_s).exp();
        let markov_sd = n.bias_instability / 0.664 * (1.0 - decay * decay).sqrt();
        std::array::from_fn(|k| {
            t.markov[k] = decay * t.markov[k] + markov_sd * gauss(rng);
            t.walk[k] += n.bias_random_walk * dt.sqrt() * gauss(rng);
            truth[k] + t.markov[k] + t.walk[k] + n.noise_density * rate_hz.sqrt() * gauss(rng)
        })
    }

    /// Noisy gyro and accelerometer readings for the true ones; the orientation output of the
    /// onboard filter (initialised from `true_orientation` (w, x, y, z) on the first call).
    pub fn apply_parts(
        &mut self,
        gyro: [f64; 3],
        accel: [f64; 3],
        true_orientation: [f64; 4],
    ) -> ([f64; 3], [f64; 3], [f64; 4]) {
        if self.ideal {
            return (gyro, accel, true_orientation);
        }
        let g = Self::triad(&mut self.rng, &mut self.gyro, gyro, self.rate_hz);
        let a = Self::triad(&mut self.rng, &mut self.accel, accel, self.rate_hz);
        let q = match self.attitude {
            None => UnitQuaternion::from_quaternion(Quaternion::new(
                true_orientation[0],
                true_orientation[1],
                true_orientation[2],
                true_orientation[3],
            )),
            Some(q) => tilt_filter_step(q, g, a, self.rate_hz),
        };
        self.attitude = Some(q);
        (g, a, [q.w, q.i, q.j, q.k])
    }

    /// A noisy sample for an ideal one.
    #[cfg(feature = "sim")]
    pub fn apply(&mut self, truth: &ImuSample) -> ImuSample {
        let (gyro_rad_per_s, accel_m_per_s2, orientation) = self.apply_parts(
            truth.gyro_rad_per_s,
            truth.accel_m_per_s2,
            truth.orientation,
        );
        ImuSample {
            time_s: truth.time_s,
            gyro_rad_per_s,
            accel_m_per_s2,
            orientation,
        }
    }
}

/// One step of the onboard attitude filter at `rate_hz`: the gyro integrated over a sample, the
/// tilt pulled
/// towards the measured gravity direction with gain [`TILT_GAIN_PER_S`]. Real sources that get
/// no orientation from their unit run the same filter.
pub fn tilt_filter_step(
    q: UnitQuaternion<f64>,
    gyro_rad_per_s: [f64; 3],
    accel_m_per_s2: [f64; 3],
    rate_hz: f64,
) -> UnitQuaternion<f64> {
    let measured_up = Vector3::from(accel_m_per_s2);
    let predicted_up = q.inverse() * Vector3::z();
    let correction = match measured_up.try_normalize(1e-9) {
        Some(up) => up.cross(&predicted_up) * TILT_GAIN_PER_S,
        None => Vector3::zeros(),
    };
    let omega = Vector3::from(gyro_rad_per_s) + correction;
    q * UnitQuaternion::from_scaled_axis(omega / rate_hz)
}

/// A diagonal covariance of one reading of white noise of `density` (per √Hz) sampled at
/// `rate_hz`.
pub fn reading_covariance(density: f64, rate_hz: f64) -> [f64; 9] {
    let v = (density * density * rate_hz).max(1e-12);
    [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]
}

pub(crate) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller: two uniforms give one standard normal.
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(f64::MIN_POSITIVE), rng.random());
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Allan deviation of a rate signal sampled at `rate_hz`, at averaging time `tau_s`
/// (non-overlapping clusters): √(½·⟨(ȳ_{k+1} − ȳ_k)²⟩).
pub fn allan_deviation(samples: &[f64], rate_hz: f64, tau_s: f64) -> f64 {
    let m = ((tau_s * rate_hz).round() as usize).max(1);
    let means: Vec<f64> = samples
        .chunks_exact(m)
        .map(|c| c.iter().sum::<f64>() / m as f64)
        .collect();
    let n = means.len().saturating_sub(1).max(1);
    (0.5 * means.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>() / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_models::imu::ImuProfile;

    const RATE: f64 = 400.0;

    fn gyro_x(spec: ImuNoiseSpec, seconds: f64) -> Vec<f64> {
        let mut noise = ImuNoise::new(&spec, RATE);
        (0..(seconds * RATE) as usize)
            .map(|_| {
                noise
                    .apply_parts([0.0; 3], [0.0, 0.0, 9.81], [1.0, 0.0, 0.0, 0.0])
                    .0[0]
            })
            .collect()
    }

    fn only(gyro: TriadNoise) -> ImuNoiseSpec {
        ImuNoiseSpec {
            profile: ImuProfile::Consumer,
            gyro,
            accel: TriadNoise::ZERO,
            seed: 3,
        }
    }

    #[test]
    fn ideal_changes_nothing() {
        let mut noise = ImuNoise::new(&ImuNoiseSpec::default(), RATE);
        let out = noise.apply_parts([0.1, 0.2, 0.3], [1.0, 2.0, 9.0], [0.9, 0.1, 0.0, 0.0]);
        assert_eq!(
            out,
            ([0.1, 0.2, 0.3], [1.0, 2.0, 9.0], [0.9, 0.1, 0.0, 0.0])
        );
    }

    #[test]
    fn white_noise_has_the_allan_slope_of_its_density() {
        let n = 2e-4;
        let y = gyro_x(
            only(TriadNoise {
                noise_density: n,
                ..TriadNoise::ZERO
            }),
            600.0,
        );
        for tau in [0.1, 1.0] {
            // ADEV(τ) = N/√τ; with 6000 and 600 clusters the estimate is good to a few per cent.
            let ratio = allan_deviation(&y, RATE, tau) / (n / f64::sqrt(tau));
            assert!((0.9..1.1).contains(&ratio), "τ {tau}: {ratio}");
        }
    }

    #[test]
    fn bias_instability_sets_the_allan_floor() {
        // Gauss–Markov bias (T = 1 s): the Allan deviation peaks near 0.93·B around τ ≈ 2T.
        let b = 1e-4;
        let y = gyro_x(
            only(TriadNoise {
                bias_instability: b,
                bias_correlation_s: 1.0,
                ..TriadNoise::ZERO
            }),
            2000.0,
        );
        let peak = [1.0, 1.5, 2.0, 3.0, 4.0]
            .iter()
            .map(|&tau| allan_deviation(&y, RATE, tau))
            .fold(0.0, f64::max);
        assert!((0.8 * b..1.1 * b).contains(&peak), "peak {peak} vs B {b}");
    }

    #[test]
    fn bias_random_walk_grows_as_root_tau() {
        // ADEV(τ) = K·√(τ/3) for a rate random walk.
        let k = 1e-4;
        let y = gyro_x(
            only(TriadNoise {
                bias_random_walk: k,
                ..TriadNoise::ZERO
            }),
            3000.0,
        );
        let ratio = allan_deviation(&y, RATE, 20.0) / (k * (20.0f64 / 3.0).sqrt());
        assert!((0.75..1.3).contains(&ratio), "{ratio}");
    }

    #[test]
    fn attitude_filter_keeps_a_resting_consumer_imu_level() {
        let (gyro, accel) = ImuProfile::Consumer.triads();
        let mut noise = ImuNoise::new(
            &ImuNoiseSpec {
                profile: ImuProfile::Consumer,
                gyro,
                accel,
                seed: 5,
            },
            RATE,
        );
        let mut worst: f64 = 0.0;
        for _ in 0..(120.0 * RATE) as usize {
            let (_, _, q) = noise.apply_parts([0.0; 3], [0.0, 0.0, 9.81], [1.0, 0.0, 0.0, 0.0]);
            let up = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
                * Vector3::z();
            worst = worst.max(up.z.clamp(-1.0, 1.0).acos());
        }
        assert!(
            worst.to_degrees() < 0.2,
            "tilt error {:.3} deg",
            worst.to_degrees()
        );
    }
}
