//! The reference model driven over a scenario's road: the channels a perfect sensor set would
//! record (body-corner accelerations, camera vertical displacement, pitch, roll, and on asking
//! the body's pitch and roll rates), optionally with white measurement noise. Cheap data with an
//! exact answer, for tests and users.

use std::f64::consts::PI;

use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::channels::{BODY_RATES, ChannelRecord, vehicle_channel_names};
use crate::reference::NDOF;
use crate::{ModelError, Scenario};

/// Measurement noise added to every channel: Gaussian, white, standard deviation `fraction` ×
/// the channel's own standard deviation, drawn from a ChaCha8 stream seeded by `seed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Noise standard deviation as a fraction of each channel's own standard deviation.
    pub fraction: f64,
    /// Seed of the ChaCha8 noise stream.
    pub seed: u64,
}

/// Simulates the scenario's reference model over its road for its duration (physics at the
/// scenario's timestep, zero-order hold on the tire inputs) and samples the channels at `rate_hz`,
/// which must divide the physics rate.
pub fn linear_road_record(
    s: &Scenario,
    rate_hz: f64,
    noise: Option<Noise>,
) -> Result<ChannelRecord, ModelError> {
    without_rates(linear_road_record_with_rates(s, rate_hz, noise)?)
}

/// [`linear_road_record`] with the body's pitch and roll rates after its channels
/// ([`BODY_RATES`], rad/s: what a perfect gyro records); the other channels and their noise are
/// the same.
pub fn linear_road_record_with_rates(
    s: &Scenario,
    rate_hz: f64,
    noise: Option<Noise>,
) -> Result<ChannelRecord, ModelError> {
    let dt = s.sim.timestep_s;
    let inputs: Vec<[f64; 4]> = (0..s.steps())
        .map(|k| s.wheel_inputs_m(s.speed_mps * k as f64 * dt))
        .collect();
    record_with_rates(s, &inputs, rate_hz, noise)
}

/// The same for given tire inputs, one per physics step (e.g. those a simulator applied).
pub fn linear_record(
    s: &Scenario,
    inputs_m: &[[f64; 4]],
    rate_hz: f64,
    noise: Option<Noise>,
) -> Result<ChannelRecord, ModelError> {
    without_rates(record_with_rates(s, inputs_m, rate_hz, noise)?)
}

/// `record` less its last channels, the rates.
fn without_rates(record: ChannelRecord) -> Result<ChannelRecord, ModelError> {
    let names = vehicle_channel_names();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    record
        .select(&names)
        .map_err(|name| ModelError::invalid("linear run", "channels", format!("no {name}")))
}

/// [`linear_record`] with the rates: noise is drawn channel after channel, so the rates, last,
/// leave the others' as they are without them.
fn record_with_rates(
    s: &Scenario,
    inputs_m: &[[f64; 4]],
    rate_hz: f64,
    noise: Option<Noise>,
) -> Result<ChannelRecord, ModelError> {
    let dt = s.sim.timestep_s;
    let every = 1.0 / (rate_hz * dt);
    if !(rate_hz > 0.0 && (every - every.round()).abs() < 1e-9 && every.round() >= 1.0) {
        let physics_hz = 1.0 / dt;
        let examples: Vec<String> = [10, 9, 6, 5, 4, 3, 2]
            .iter()
            .map(|k| physics_hz / f64::from(*k))
            .filter(|r| (r - r.round()).abs() < 1e-9)
            .map(|r| format!("{r}"))
            .collect();
        return Err(ModelError::invalid(
            "linear run",
            "rate_hz",
            format!(
                "expected a rate dividing the physics rate ({physics_hz} Hz: e.g. {}), got {rate_hz}",
                examples.join(", ")
            ),
        ));
    }
    let every = every.round() as usize;
    let car = s.reference_at(0.0);
    let mut ss = car.state_space();
    let (mut phi, mut gamma) = ss.discretise(dt);
    let mount = s.camera.mount(&s.vehicle);
    let mut x = DVector::zeros(2 * NDOF);
    let names: Vec<String> = vehicle_channel_names()
        .into_iter()
        .chain(BODY_RATES.map(String::from))
        .collect();
    let mut data = vec![Vec::new(); names.len()];
    let (onsets, hold) = (s.has_onsets(), s.part_hold_steps());
    let mut car = car;
    for (k, input) in inputs_m.iter().enumerate() {
        if onsets && k % hold == 0 {
            // A developing fault or a load put on board: the car as it is over this hold, as
            // the simulator has it.
            let now = s.reference_at(s.part_time_s(k));
            if now != car {
                car = now;
                ss = car.state_space();
                (phi, gamma) = ss.discretise(dt);
            }
        }
        let u = DVector::from_column_slice(input);
        if k % every == 0 {
            let xdot = &ss.a * &x + &ss.b * &u;
            let (q, qdd) = (x.rows(0, NDOF), xdot.rows(NDOF, NDOF));
            for (c, corner) in car.corners.iter().enumerate() {
                data[c].push(qdd[0] - corner.x_m * qdd[1] + corner.y_m * qdd[2]);
            }
            data[4].push(q[0] - mount.x_m * q[1]);
            data[5].push(q[1]);
            data[6].push(q[2]);
            let qd = x.rows(NDOF, NDOF);
            data[7].push(qd[1]);
            data[8].push(qd[2]);
        }
        x = &phi * &x + &gamma * &u;
    }
    let mut record = ChannelRecord {
        rate_hz,
        start_s: 0.0,
        names,
        data,
    };
    if let Some(n) = noise {
        n.add_to(&mut record);
    }
    Ok(record)
}

impl Noise {
    /// Adds the noise to every channel of a record.
    pub fn add_to(&self, record: &mut ChannelRecord) {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        for channel in &mut record.data {
            let n = channel.len() as f64;
            let mean = channel.iter().sum::<f64>() / n;
            let std = (channel.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            for v in channel.iter_mut() {
                // Box–Muller: two uniforms give one standard normal.
                let (u1, u2): (f64, f64) =
                    (rng.random::<f64>().max(f64::MIN_POSITIVE), rng.random());
                *v += self.fraction * std * (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_are_consistent_with_each_other() {
        let s = Scenario::from_toml(
            "speed_kmh = 20.0\nduration_s = 20.0\n[road]\nclass = \"B\"\nseed = 3\n",
            "t",
        )
        .unwrap();
        let r = linear_road_record(&s, 100.0, None).unwrap();
        assert_eq!(
            r.names,
            ["acc_FL", "acc_FR", "acc_RL", "acc_RR", "z", "pitch", "roll"]
        );
        assert_eq!(r.len(), 2000);
        // The camera's vertical acceleration (second difference of z) must agree with the corner
        // accelerations interpolated to mid-wheelbase on the centreline.
        let v = &s.vehicle;
        let mount = s.camera.mount(v);
        let (a, b) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m());
        let w_front = (mount.x_m + b) / (a + b);
        let dt = 0.01;
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for k in 500..1999 {
            let zdd = (r.data[4][k + 1] - 2.0 * r.data[4][k] + r.data[4][k - 1]) / (dt * dt);
            let front = (r.data[0][k] + r.data[1][k]) / 2.0;
            let rear = (r.data[2][k] + r.data[3][k]) / 2.0;
            let interp = w_front * front + (1.0 - w_front) * rear;
            worst = worst.max((zdd - interp).abs());
            scale = scale.max(interp.abs());
        }
        // A second difference at 100 Hz errs by (ω·dt)²/12: 5 % at the 12 Hz wheel hop, 8 % at
        // the 16 Hz the envelope still lets through.
        assert!(worst < 0.1 * scale, "worst {worst} of {scale}");
        // The rates are the angles' central differences (to (ω·dt)²/6), the rest as without.
        let rated = linear_road_record_with_rates(&s, 100.0, None).unwrap();
        assert_eq!(rated.names[7..], ["pitch_rate", "roll_rate"]);
        assert_eq!(rated.data[..7], r.data[..]);
        let noise = Some(Noise {
            fraction: 0.05,
            seed: 7,
        });
        assert_eq!(
            linear_road_record_with_rates(&s, 100.0, noise)
                .unwrap()
                .data[..7],
            linear_road_record(&s, 100.0, noise).unwrap().data[..]
        );
        for (angle, rate) in [(5, 7), (6, 8)] {
            let (mut worst, mut scale): (f64, f64) = (0.0, 0.0);
            for k in 500..1999 {
                let difference = (r.data[angle][k + 1] - r.data[angle][k - 1]) / (2.0 * dt);
                worst = worst.max((difference - rated.data[rate][k]).abs());
                scale = scale.max(rated.data[rate][k].abs());
            }
            assert!(
                worst < 0.1 * scale,
                "{}: worst {worst} of {scale}",
                rated.names[rate]
            );
        }
        assert!(
            linear_road_record(&s, 250.0, None).is_err(),
            "250 Hz does not divide 900 Hz"
        );
    }

    #[test]
    fn noise_has_the_requested_size() {
        let s = Scenario::from_toml(
            "speed_kmh = 20.0\nduration_s = 30.0\n[road]\nclass = \"B\"\nseed = 3\n",
            "t",
        )
        .unwrap();
        let clean = linear_road_record(&s, 100.0, None).unwrap();
        let noisy = linear_road_record(
            &s,
            100.0,
            Some(Noise {
                fraction: 0.05,
                seed: 9,
            }),
        )
        .unwrap();
        for c in 0..clean.names.len() {
            let d: Vec<f64> = clean.data[c]
                .iter()
                .zip(&noisy.data[c])
                .map(|(a, b)| b - a)
                .collect();
            let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
            let ratio = rms(&d) / rms(&clean.data[c]);
            assert!(
                (0.045..0.055).contains(&ratio),
                "{}: {ratio}",
                clean.names[c]
            );
        }
    }

    #[test]
    fn a_fault_that_begins_mid_drive_changes_the_record_only_from_its_start() {
        let toml = |faults: &str| {
            format!(
                "speed_kmh = 20.0\nduration_s = 20.0\n[road]\nclass = \"B\"\nseed = 3\n{faults}"
            )
        };
        let healthy = Scenario::from_toml(&toml(""), "t").unwrap();
        let onset = Scenario::from_toml(
            &toml("[[faults]]\ncomponent = \"damper\"\ncorner = \"RR\"\nratio = 0.5\nstart_s = 10.0\n"),
            "t",
        )
        .unwrap();
        let always = Scenario::from_toml(
            &toml("[[faults]]\ncomponent = \"damper\"\ncorner = \"RR\"\nratio = 0.5\n"),
            "t",
        )
        .unwrap();
        let [h, o, a] =
            [&healthy, &onset, &always].map(|s| linear_road_record(s, 100.0, None).unwrap());
        let first_change =
            (0..o.len()).find(|&k| (0..o.names.len()).any(|c| o.data[c][k] != h.data[c][k]));
        // Healthy before 10 s; from the sample at 10 s the damper's force (and so the
        // accelerations) is the new car's.
        assert_eq!(first_change, Some(1000));
        let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        let diff = |p: &ChannelRecord, q: &ChannelRecord| {
            rms(&p.data[3][1500..]
                .iter()
                .zip(&q.data[3][1500..])
                .map(|(a, b)| a - b)
                .collect::<Vec<_>>())
        };
        // Seconds after the step the free response of the change has died out: the record
        // follows the faulted car, not the healthy one.
        assert!(
            diff(&o, &a) < 0.05 * diff(&o, &h),
            "{} {}",
            diff(&o, &a),
            diff(&o, &h)
        );
    }
}
