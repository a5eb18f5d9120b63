//! A check on the road-model fit from outside it: the same model fitted by the exact Gaussian
//! likelihood of the record in the time domain, rather than by Whittle's likelihood of its
//! Welch spectra. Per seed it prints the Whittle fit's body-mode errors, the exact fit's, the
//! exact likelihood's standard errors at its estimate (its Cramér–Rao bound) and how much less
//! likely the true car is, its nuisance parameters refitted (−2 ln L above the optimum; about
//! χ² with 12 degrees of freedom if the truth were drawn from the estimate's distribution).
//!
//! ```text
//! cargo run --release -p bumpstop --example exact_likelihood -- camera 17,19 [120] [0.05]
//! ```
//!
//! The model: the reference car's 7 DOF with the corner parameters fitted, driven by two
//! Ornstein–Uhlenbeck tracks (the ISO 8608 generator's process at the speed), each rear wheel
//! reading its track τ later from a delay line of the sampled track (linear interpolation),
//! white noise per channel. Its likelihood comes from the steady-state Kalman filter (the
//! Riccati equation solved by doubling); the first 5 s of innovations are left out while the
//! filter forgets its start. Gauss–Newton with finite-difference innovations, from the Whittle
//! fit. Not modelled: the rigid wheel's envelope (the Whittle fit's low-pass), which body-corner
//! accelerations see above the band — their exact fits come out about 0.7 % soft, so this
//! check is for the camera channels (z, pitch, roll). About 15–30 s a seed at 120 s.

use std::f64::consts::PI;

use bumpstop_harness::modal_validation::seeded;
use bumpstop_modal::identify::{IdentifyConfig, correlations_of};
use bumpstop_modal::road::RoadKinematics;
use bumpstop_modal::road_model;
use bumpstop_models::channels::{CAMERA_RIGID_BODY, CORNER_ACCELERATIONS, ChannelRole};
use bumpstop_models::linear_run::{Noise, linear_road_record};
use bumpstop_models::road::{BAND_CYCLES_PER_M, N0_CYCLES_PER_M};
use bumpstop_models::{FullCar, ModeLabel, Scenario};
use nalgebra::{DMatrix, DVector};

/// Samples of innovations left out while the filter forgets its start (5 s at 100 Hz).
const SKIP: usize = 500;
const BODY: [ModeLabel; 3] = [ModeLabel::Bounce, ModeLabel::Pitch, ModeLabel::Roll];

/// Parameters (logarithms): 0–11 spring, damper, tire ratios FL FR RL RR; 12 the road level
/// over class B's; 13… the channels' noise variances; last the rear delay, seconds.
struct Model<'a> {
    nominal: &'a FullCar,
    roles: Vec<ChannelRole>,
    camera_x_m: f64,
    speed_mps: f64,
    dt_s: f64,
    /// Samples of track the delay line holds.
    taps: usize,
    /// The generator's b² (class B): the track's spatial white-noise intensity.
    b2: f64,
}

/// The sampled system x' = F·x + w (cov Q), y = H·x + v (cov R).
struct System {
    f: DMatrix<f64>,
    q: DMatrix<f64>,
    h: DMatrix<f64>,
    r: DMatrix<f64>,
}

/// One filter pass: the innovations, their covariance and −2 ln L (up to a constant).
struct Pass {
    innovations: Vec<DVector<f64>>,
    s: DMatrix<f64>,
    value: f64,
}

impl Model<'_> {
    fn parameters(&self) -> usize {
        14 + self.roles.len()
    }

    fn car(&self, p: &[f64]) -> FullCar {
        road_model::scaled_car(self.nominal, p)
    }

    fn system(&self, p: &[f64]) -> System {
        let car = self.car(p);
        let ss = car.state_space();
        // State: car (14), the two tracks under the front wheels (2), then per track the
        // delay line of its past samples.
        let (ns, d) = (16, self.taps);
        let n = ns + 2 * d;
        let alpha = 2.0 * PI * BAND_CYCLES_PER_M.0 * self.speed_mps;
        // dh/dt = −α·h + b·√v·η(t): the generator's dh/dx = −a·h + b·ξ(x) at x = v·t.
        let intensity = p[12].exp() * self.b2 * self.speed_mps;
        let mut a = DMatrix::zeros(ns, ns);
        a.view_mut((0, 0), (14, 14)).copy_from(&ss.a);
        a.view_mut((0, 14), (14, 2)).copy_from(&ss.b.columns(0, 2));
        a[(14, 14)] = -alpha;
        a[(15, 15)] = -alpha;
        // Van Loan: the transition and the process noise over one sample.
        let mut m = DMatrix::zeros(2 * ns, 2 * ns);
        m.view_mut((0, 0), (ns, ns)).copy_from(&(-&a * self.dt_s));
        m[(14, ns + 14)] = intensity * self.dt_s;
        m[(15, ns + 15)] = intensity * self.dt_s;
        m.view_mut((ns, ns), (ns, ns))
            .copy_from(&(a.transpose() * self.dt_s));
        let e = m.exp();
        let phi = e.view((ns, ns), (ns, ns)).transpose();
        let qd = &phi * e.view((0, ns), (ns, ns));
        // The rear inputs, held over the sample (zero-order hold).
        let mut z = DMatrix::zeros(ns + 2, ns + 2);
        z.view_mut((0, 0), (ns, ns)).copy_from(&(&a * self.dt_s));
        z.view_mut((0, ns), (14, 2))
            .copy_from(&(ss.b.columns(2, 2) * self.dt_s));
        let gamma = z.exp().view((0, ns), (ns, 2)).into_owned();
        let tau_s = p[self.parameters() - 1].exp();
        let tap = |track: usize, j: usize| {
            if j == 0 {
                14 + track
            } else {
                ns + track * d + j - 1
            }
        };
        // A track `lag` samples back, interpolated between the taps either side.
        let weights = |lag: f64| {
            let j0 = lag.floor().max(0.0) as usize;
            let w = lag - j0 as f64;
            assert!(j0 < d, "the delay runs beyond the delay line");
            [(j0, 1.0 - w), (j0 + 1, w)]
        };
        let mut f = DMatrix::zeros(n, n);
        f.view_mut((0, 0), (ns, ns)).copy_from(&phi);
        for t in 0..2 {
            // Over the step the rear wheel reads the track at its middle, τ − Δt/2 back.
            for (j, w) in weights(tau_s / self.dt_s - 0.5) {
                for r in 0..ns {
                    f[(r, tap(t, j))] += gamma[(r, t)] * w;
                }
            }
            f[(ns + t * d, 14 + t)] = 1.0;
            for j in 1..d {
                f[(ns + t * d + j, ns + t * d + j - 1)] = 1.0;
            }
        }
        let mut q = DMatrix::zeros(n, n);
        q.view_mut((0, 0), (ns, ns))
            .copy_from(&((&qd + qd.transpose()) * 0.5));
        let l = self.roles.len();
        let mut h = DMatrix::zeros(l, n);
        for (row, role) in self.roles.iter().enumerate() {
            match role {
                ChannelRole::CameraZ => {
                    h[(row, 0)] = 1.0;
                    h[(row, 1)] = -self.camera_x_m;
                }
                ChannelRole::Pitch => h[(row, 1)] = 1.0,
                ChannelRole::Roll => h[(row, 2)] = 1.0,
                // The state's velocities follow its seven displacements.
                ChannelRole::PitchRate => h[(row, 8)] = 1.0,
                ChannelRole::RollRate => h[(row, 9)] = 1.0,
                ChannelRole::CornerAcceleration(c) => {
                    // q̈ = A·x + B·u, u = (front tracks, rear inputs now).
                    for (dof, lever) in car.corners[c.index()].body_lever().iter().enumerate() {
                        let k = 7 + dof;
                        for col in 0..14 {
                            h[(row, col)] += lever * ss.a[(k, col)];
                        }
                        h[(row, 14)] += lever * ss.b[(k, 0)];
                        h[(row, 15)] += lever * ss.b[(k, 1)];
                        for t in 0..2 {
                            for (j, w) in weights(tau_s / self.dt_s) {
                                h[(row, tap(t, j))] += lever * ss.b[(k, 2 + t)] * w;
                            }
                        }
                    }
                }
                ChannelRole::Other => panic!("channels of known meaning only"),
            }
        }
        let r = DMatrix::from_diagonal(&DVector::from_iterator(l, (0..l).map(|a| p[13 + a].exp())));
        System { f, q, h, r }
    }

    fn pass(&self, p: &[f64], y: &[DVector<f64>]) -> Option<Pass> {
        let System { f, q, h, r } = self.system(p);
        let pp = riccati(&f, &q, &h, &r)?;
        let s = &h * &pp * h.transpose() + &r;
        let s_inv = s.clone().cholesky()?.inverse();
        let gain = &f * &pp * h.transpose() * &s_inv;
        let logdet = s.determinant().ln();
        let mut x = DVector::zeros(f.nrows());
        let mut value = 0.0;
        let innovations = y
            .iter()
            .enumerate()
            .map(|(k, yk)| {
                let e = yk - &h * &x;
                if k >= SKIP {
                    value += logdet + (e.transpose() * &s_inv * &e)[(0, 0)];
                }
                x = &f * &x + &gain * &e;
                e
            })
            .collect();
        Some(Pass {
            innovations,
            s,
            value,
        })
    }
}

/// The predicted covariance P = F·P·Fᵀ − F·P·Hᵀ(H·P·Hᵀ + R)⁻¹H·P·Fᵀ + Q, by the
/// structure-preserving doubling algorithm.
fn riccati(
    f: &DMatrix<f64>,
    q: &DMatrix<f64>,
    h: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let n = f.nrows();
    let mut a = f.transpose();
    let mut g = h.transpose() * r.clone().try_inverse()? * h;
    let mut x = q.clone();
    let eye = DMatrix::<f64>::identity(n, n);
    for _ in 0..60 {
        let w = (&eye + &g * &x).lu();
        let wa = w.solve(&a)?;
        let wg = w.solve(&g)?;
        let next_g = &g + &a * wg * a.transpose();
        let next_x = &x + a.transpose() * &x * &wa;
        let change = (&next_x - &x).norm() / next_x.norm().max(1e-300);
        a = &a * &wa;
        g = (&next_g + next_g.transpose()) * 0.5;
        x = (&next_x + next_x.transpose()) * 0.5;
        if change < 1e-13 {
            break;
        }
    }
    Some(x)
}

/// Where Gauss–Newton ended: the parameters, −2 ln L there and its expected Hessian.
struct Fitted {
    parameters: Vec<f64>,
    value: f64,
    hessian: DMatrix<f64>,
}

/// Gauss–Newton (Levenberg–Marquardt damped) on −2 ln L over the parameters marked `free`.
fn fit(model: &Model, y: &[DVector<f64>], start: &[f64], free: &[bool]) -> Fitted {
    let n = model.parameters();
    let h = 1e-6;
    let used = (y.len() - SKIP) as f64;
    let mut p = start.to_vec();
    let mut base = model.pass(&p, y).expect("the start is a valid model");
    let mut mu = 1e-3;
    let mut hessian = DMatrix::zeros(n, n);
    for _ in 0..30 {
        let shifted: Vec<Pass> = (0..n)
            .map(|i| {
                let mut q = p.clone();
                q[i] += h;
                model.pass(&q, y).expect("a shifted model is valid")
            })
            .collect();
        let s_inv = base
            .s
            .clone()
            .try_inverse()
            .expect("S is positive definite");
        let ds: Vec<DMatrix<f64>> = shifted.iter().map(|r| (&r.s - &base.s) / h).collect();
        // ∂(−2 ln L) and its expectation's Hessian: N·tr(S⁻¹Sᵢ S⁻¹Sⱼ) + 2Σ eᵢᵀS⁻¹eⱼ.
        let mut grad = DVector::<f64>::zeros(n);
        for i in 0..n {
            grad[i] = used * (&s_inv * &ds[i]).trace();
            for j in 0..n {
                hessian[(i, j)] = used * (&s_inv * &ds[i] * &s_inv * &ds[j]).trace();
            }
        }
        let mut de = vec![DVector::zeros(model.roles.len()); n];
        for k in SKIP..y.len() {
            let e = &base.innovations[k];
            let se = &s_inv * e;
            for i in 0..n {
                de[i] = (&shifted[i].innovations[k] - e) / h;
                grad[i] += 2.0 * de[i].dot(&se) - (se.transpose() * &ds[i] * &se)[(0, 0)];
            }
            for i in 0..n {
                let sd = &s_inv * &de[i];
                for j in i..n {
                    let v = 2.0 * de[j].dot(&sd);
                    hessian[(i, j)] += v;
                    if j != i {
                        hessian[(j, i)] += v;
                    }
                }
            }
        }
        let mut step_matrix = hessian.clone();
        for i in (0..n).filter(|&i| !free[i]) {
            grad[i] = 0.0;
            step_matrix.row_mut(i).fill(0.0);
            step_matrix.column_mut(i).fill(0.0);
            step_matrix[(i, i)] = 1.0;
        }
        let mut moved = None;
        for _ in 0..10 {
            let mut damped = step_matrix.clone();
            for i in 0..n {
                damped[(i, i)] += mu * step_matrix[(i, i)];
            }
            let step = damped.lu().solve(&-&grad).expect("damped is regular");
            let trial: Vec<f64> = p.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            if let Some(pass) = model.pass(&trial, y).filter(|r| r.value < base.value) {
                moved = Some(step.amax());
                p = trial;
                base = pass;
                mu = (mu / 3.0).max(1e-9);
                break;
            }
            mu *= 4.0;
        }
        if moved.is_none_or(|m| m < 1e-6) {
            break;
        }
    }
    Fitted {
        parameters: p,
        value: base.value,
        hessian,
    }
}

/// Body-mode frequency errors of `car` against `exact`, percent.
fn errors_pct(car: &FullCar, exact: &[bumpstop_models::Mode]) -> Vec<f64> {
    let modes = car.modes();
    BODY.iter()
        .map(|label| {
            let of = |ms: &[bumpstop_models::Mode]| {
                ms.iter().find(|m| m.label == *label).unwrap().frequency_hz
            };
            100.0 * (of(&modes) / of(exact) - 1.0)
        })
        .collect()
}

/// The body modes' standard errors at `fitted`, percent: the delta method on cov = 2·H⁻¹ (H the
/// expected Hessian of −2 ln L, twice the Fisher information).
fn standard_errors_pct(model: &Model, fitted: &Fitted) -> Vec<f64> {
    let cov = (&fitted.hessian * 0.5)
        .try_inverse()
        .expect("the information is regular");
    let p = &fitted.parameters;
    let frequency = |q: &[f64], label: ModeLabel| {
        model
            .car(q)
            .modes()
            .iter()
            .find(|m| m.label == label)
            .unwrap()
            .frequency_hz
    };
    BODY.iter()
        .map(|&label| {
            let f0 = frequency(p, label);
            let g: Vec<f64> = (0..12)
                .map(|i| {
                    let mut q = p.clone();
                    q[i] += 1e-6;
                    (frequency(&q, label) - f0) / 1e-6
                })
                .collect();
            let var: f64 = (0..12)
                .flat_map(|i| (0..12).map(move |j| (i, j)))
                .map(|(i, j)| g[i] * cov[(i, j)] * g[j])
                .sum();
            100.0 * var.sqrt() / f0
        })
        .collect()
}

/// The command line: the channels fitted, the seeds, the record's length and its noise.
struct Args {
    names: Vec<&'static str>,
    seeds: Vec<u64>,
    duration_s: f64,
    noise: f64,
}

impl Args {
    /// Reads the command line; panics with the usage on anything else.
    fn parse() -> Self {
        let args: Vec<String> = std::env::args().collect();
        let usage = "usage: exact_likelihood camera|corners SEED[,SEED…] [DURATION_S] [NOISE]";
        let names: Vec<&str> = match args.get(1).map(String::as_str) {
            Some("camera") => CAMERA_RIGID_BODY.to_vec(),
            Some("corners") => CORNER_ACCELERATIONS.to_vec(),
            _ => panic!("{usage}"),
        };
        let seeds: Vec<u64> = args
            .get(2)
            .expect(usage)
            .split(',')
            .map(|s| s.parse().expect(usage))
            .collect();
        let duration_s: f64 = args.get(3).map_or(120.0, |s| s.parse().expect(usage));
        let noise: f64 = args.get(4).map_or(0.05, |s| s.parse().expect(usage));
        Self {
            names,
            seeds,
            duration_s,
            noise,
        }
    }
}

/// What every seed shares: the campaign's scenario, its reference car and exact modes, the
/// camera's place and the road.
struct Campaign {
    base: Scenario,
    nominal: FullCar,
    exact: Vec<bumpstop_models::Mode>,
    camera_x_m: f64,
    profile: bumpstop_models::road::RandomProfile,
    road: RoadKinematics,
}

fn main() {
    let args = Args::parse();
    // The campaign's records (`bench modal`): the same roads, noise seeds and rate.
    let base = Scenario::from_toml(
        &format!(
            "speed_kmh = 20.0\nduration_s = {}\n[road]\nclass = \"B\"\nseed = 1\n",
            args.duration_s
        ),
        "exact_likelihood",
    )
    .unwrap();
    let nominal = base.reference();
    let campaign = Campaign {
        exact: nominal.modes(),
        camera_x_m: base.camera.mount(&base.vehicle).x_m,
        profile: base.road.profile.clone().unwrap(),
        road: RoadKinematics {
            speed_mps: base.speed_mps,
            wheelbase_m: base.vehicle.wheelbase_m,
        },
        nominal,
        base,
    };
    println!("bounce/pitch/roll frequency errors, %");
    for &seed in &args.seeds {
        compare(&campaign, &args, seed);
    }
}

/// One seed: the Whittle fit, the exact fit from it and the exact likelihood at the true car;
/// prints their line.
fn compare(c: &Campaign, args: &Args, seed: u64) {
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:+.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let s = seeded(&c.base, seed).unwrap();
    let noise = (args.noise > 0.0).then_some(Noise {
        fraction: args.noise,
        seed: 10_000 + seed,
    });
    let record = linear_road_record(&s, 100.0, noise)
        .unwrap()
        .select(&args.names)
        .unwrap();
    let roles = record.roles();
    let whittle = whittle(c, &record, &roles);
    let model = Model {
        nominal: &c.nominal,
        roles,
        camera_x_m: c.camera_x_m,
        speed_mps: s.speed_mps,
        dt_s: 1.0 / record.rate_hz,
        taps: (1.1 * c.road.delay_s() * record.rate_hz).ceil() as usize + 2,
        b2: 2.0 * PI * PI * c.profile.class.gd_n0_m3() * N0_CYCLES_PER_M * N0_CYCLES_PER_M,
    };
    let y = demeaned(&record);
    let start = start(&model, &whittle, &y, c.road);
    let n = model.parameters();
    let best = fit(&model, &y, &start, &vec![true; n]);
    let mut truth = best.parameters.clone();
    truth[..12].iter_mut().for_each(|v| *v = 0.0);
    let nuisance: Vec<bool> = (0..n).map(|i| i >= 12).collect();
    let at_truth = fit(&model, &y, &truth, &nuisance);
    println!(
        "seed {seed}: Whittle {} | exact {} (standard errors {}); true car: −2 ln L {:+.1} above",
        fmt(&errors_pct(&whittle.car, &c.exact)),
        fmt(&errors_pct(&model.car(&best.parameters), &c.exact)),
        fmt(&standard_errors_pct(&model, &best)),
        at_truth.value - best.value,
    );
}

/// The road-model fit by Whittle's likelihood of the record's Welch spectra, delay free.
fn whittle(
    c: &Campaign,
    record: &bumpstop_models::channels::ChannelRecord,
    roles: &[ChannelRole],
) -> road_model::RoadModelFit {
    let cfg = IdentifyConfig {
        road: Some(c.road),
        ..IdentifyConfig::default()
    };
    let input = correlations_of(record, &cfg).unwrap();
    road_model::fit(
        input.spectra.as_ref().unwrap(),
        roles,
        &c.nominal,
        c.camera_x_m,
        c.road,
        // The exact likelihood's tracks are ISO 8608's n⁻², independent: the same model on
        // both sides.
        road_model::FitOptions {
            fit_delay: true,
            road_shape: false,
            red_noise: false,
            coupled_noise: false,
            coherent_tracks: false,
        },
    )
    .unwrap()
}

/// The record's samples, each channel less its mean.
fn demeaned(record: &bumpstop_models::channels::ChannelRecord) -> Vec<DVector<f64>> {
    let l = record.names.len();
    let means: Vec<f64> = record
        .data
        .iter()
        .map(|d| d.iter().sum::<f64>() / d.len() as f64)
        .collect();
    (0..record.len())
        .map(|k| DVector::from_iterator(l, (0..l).map(|a| record.data[a][k] - means[a])))
        .collect()
}

/// The exact fit's start: the Whittle fit's car and delay; noise at 1/1000 of each channel's
/// power.
fn start(
    model: &Model,
    whittle: &road_model::RoadModelFit,
    y: &[DVector<f64>],
    road: RoadKinematics,
) -> Vec<f64> {
    let mut start = vec![0.0; model.parameters()];
    for i in 0..4 {
        start[i] = whittle.ratios.spring[i].ln();
        start[4 + i] = whittle.ratios.damper[i].ln();
        start[8 + i] = whittle.ratios.tire[i].ln();
    }
    for a in 0..model.roles.len() {
        let power = y.iter().map(|v| v[a] * v[a]).sum::<f64>() / y.len() as f64;
        start[13 + a] = (1e-3 * power).ln();
    }
    start[model.parameters() - 1] = whittle.delay.map_or(road.delay_s(), |d| d.delay_s).ln();
    start
}
