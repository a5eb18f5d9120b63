use bumpstop_models::Scenario;
use bumpstop_models::channels::{CAMERA_RIGID_BODY, CAMERA_WITH_RATES, CORNER_ACCELERATIONS};
use bumpstop_models::linear_run::{Noise, linear_road_record};

use rand::SeedableRng;

use super::*;
use crate::identify::{IdentifyConfig, correlations_of};

/// A 120 s class-B road at 20 km/h (`road_extra` added to its `[road]`, road seed `seed`)
/// and the reference model's 100 Hz record of `channels` on it, with white noise of
/// `fraction` (seeded 10 000 + seed).
fn reference_case(
    seed: u64,
    road_extra: &str,
    fraction: f64,
    channels: &[&str],
) -> (Scenario, bumpstop_models::channels::ChannelRecord) {
    let s = Scenario::from_toml(
        &format!(
            "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = {seed}\n{road_extra}"
        ),
        "test",
    )
    .unwrap();
    let record = linear_road_record(
        &s,
        100.0,
        Some(Noise {
            fraction,
            seed: 10_000 + seed,
        }),
    )
    .unwrap()
    .select(channels)
    .unwrap();
    (s, record)
}

/// `linear`'s z with the rates of its pitch and roll (central differences) for its angles.
fn with_rates(
    linear: &bumpstop_models::channels::ChannelRecord,
) -> bumpstop_models::channels::ChannelRecord {
    let rate = |v: &[f64]| -> Vec<f64> {
        (0..v.len())
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(v.len() - 1));
                (v[b] - v[a]) * linear.rate_hz / (b - a) as f64
            })
            .collect()
    };
    bumpstop_models::channels::ChannelRecord {
        rate_hz: linear.rate_hz,
        start_s: linear.start_s,
        names: CAMERA_WITH_RATES.map(String::from).to_vec(),
        data: vec![
            linear.data[0].clone(),
            rate(&linear.data[1]),
            rate(&linear.data[2]),
        ],
    }
}

/// Scenario `s`'s road and the Welch spectra of `record` on it.
fn road_spectra(
    s: &Scenario,
    record: &bumpstop_models::channels::ChannelRecord,
) -> (RoadKinematics, Spectra) {
    let road = RoadKinematics {
        speed_mps: s.speed_mps,
        wheelbase_m: s.vehicle.wheelbase_m,
    };
    let cfg = IdentifyConfig {
        road: Some(road),
        ..IdentifyConfig::default()
    };
    let input = correlations_of(record, &cfg).unwrap();
    (road, input.spectra.unwrap())
}

/// A start the spectra hardly see (the low-pass corner at the top of its range, springs 3 %
/// stiff) and the usual one lead to the same car: the fit ends where the likelihood is
/// stationary, not where its steps stopped being accepted (on this record the corner's step
/// is thousands, and a fit stopping there would end after two steps).
#[test]
fn the_fit_lands_on_the_same_car_from_a_start_it_hardly_sees() {
    let (s, record) = reference_case(7, "", 0.05, &CAMERA_RIGID_BODY);
    let (road, spectra) = road_spectra(&s, &record);
    let spectra = &spectra;
    let nominal = s.reference();
    let camera_x_m = s.camera.mount(&s.vehicle).x_m;
    let (problem, measured, start) = prepare(
        spectra,
        &record.roles(),
        &nominal,
        camera_x_m,
        road,
        FitOptions::default(),
    )
    .unwrap();
    let mut other = start.clone();
    other[..4].iter_mut().for_each(|v| *v = 1.03f64.ln());
    other[13] = problem.ranges()[13].1;
    let a = scoring(&problem, &measured, &start, MAX_ITERATIONS);
    let b = scoring(&problem, &measured, &other, MAX_ITERATIONS);
    for fit in [&a, &b] {
        assert!(
            fit.iterations < MAX_ITERATIONS,
            "{} iterations",
            fit.iterations
        );
    }
    // The same car to a tenth of each parameter's standard error (the fit stops where an
    // iteration would gain less than LIKELIHOOD_GAIN_FLOOR, so a direction the spectra
    // hardly see — this record's tires — is left where it lies to within that).
    let covariance = covariance_of(a.information.clone().unwrap(), spectra).unwrap();
    for i in 0..12 {
        let tolerance = (0.1 * covariance[(i, i)].sqrt()).max(1e-3);
        assert!(
            (a.parameters[i] - b.parameters[i]).abs() < tolerance,
            "parameter {i}: {} from the usual start, {} from the other (tolerance {tolerance})",
            a.parameters[i].exp(),
            b.parameters[i].exp()
        );
    }
    assert!(a.converged && b.converged);
    // And away from the start: this record's springs are not the nominal ones.
    assert!(a.parameters[..4].iter().any(|v| v.abs() > 0.01));
    // Stopped by its limit, a fit says it did not converge.
    assert!(!scoring(&problem, &measured, &start, 2).converged);
}

/// The fit of `record` (channels as named) on scenario `s`'s road, with `options`.
fn fit_of(
    s: &Scenario,
    record: &bumpstop_models::channels::ChannelRecord,
    options: FitOptions,
) -> RoadModelFit {
    let (road, spectra) = road_spectra(s, record);
    fit(
        &spectra,
        &record.roles(),
        &s.reference(),
        s.camera.mount(&s.vehicle).x_m,
        road,
        options,
    )
    .unwrap()
}

/// A load is what the fit's mass response says it is: fitted to the spectra the model itself
/// gives with 5 kg more on the body at the front seat or in the boot (no estimation
/// error), the car moves from where it was by the first-order response.
#[test]
fn the_mass_response_predicts_what_a_load_does_to_the_fit() {
    let (s, record) = reference_case(3, "", 0.05, &["acc_FL", "acc_FR", "acc_RL", "acc_RR"]);
    let (road, spectra) = road_spectra(&s, &record);
    let spectra = &spectra;
    let nominal = s.reference();
    let (problem, measured, start) = prepare(
        spectra,
        &record.roles(),
        &nominal,
        0.0,
        road,
        FitOptions::default(),
    )
    .unwrap();
    let at = scoring(&problem, &measured, &start, MAX_ITERATIONS);
    let p = at.parameters;
    let covariance = covariance_of(at.information.unwrap(), spectra).unwrap();
    let evaluation = evaluate(&problem, &measured, &p).unwrap();
    let response = mass_response(
        &problem,
        &p,
        &evaluation,
        &covariance,
        spectra.information_per_bin(),
    );
    // Small loads (the response is first-order: at 80 kg the fit's road shape takes up part
    // of a load, the damper ratios move half as much as the response says; with the tracks'
    // coherence fitted, 10 kg in the boot already moves the front dampers 1.6 times as far).
    for (x_m, y_m) in [(1.2, 0.37), (3.06, 0.0)] {
        let (mass, x, y) = (5.0, s.vehicle.cg_to_front_axle_m - x_m, y_m);
        let extra = point_load(mass, x, y);
        let loaded = problem.estimate.expected(&problem.density_with(&p, &extra));
        let moved = scoring(&problem, &loaded, &p, MAX_ITERATIONS).parameters;
        let predicted = load_response(&response, x, y).map(|v| mass * v);
        for i in 0..12 {
            let change = moved[i] - p[i];
            assert!(
                (change - predicted[i]).abs() < 0.15 * predicted[i].abs() + 0.001,
                "{mass} kg at {x_m} m, log-ratio {i}: the load moved it by {change:.4}, \
                 predicted {:.4}",
                predicted[i]
            );
        }
        assert!(predicted.iter().any(|v| v.abs() > 0.0015), "{predicted:?}");
    }
}

/// A boot load (100 kg, 3.06 m behind the front axle: the pitch inertia 25 % up) on a car
/// with its right-rear spring at 80 %: fitted on the nominal car, the load comes out
/// 10–16 kg off, since the fault moves it; fitted again beside the twelve parts, both are
/// found. Ground truth: the reference model's response to the loaded, faulted car.
#[test]
fn a_load_is_fitted_on_a_known_car_and_again_beside_its_parts() {
    let extra = "[[loads]]\nmass_kg = 100.0\nx_m = 3.06\n\
                 [[faults]]\ncomponent = \"spring\"\ncorner = \"RR\"\nratio = 0.8\n";
    let (s, record) = reference_case(1, extra, 0.05, &["acc_FL", "acc_FR", "acc_RL", "acc_RR"]);
    let (road, spectra) = road_spectra(&s, &record);
    let vehicle = bumpstop_models::VehicleParams::preset("default").unwrap();
    let nominal = FullCar::new(&vehicle, &[]);
    let probe = LoadProbe::unfitted(
        &spectra,
        &record.roles(),
        &nominal,
        0.0,
        road,
        FitOptions::default(),
    )
    .unwrap();
    let cg = vehicle.cg_to_front_axle_m;
    let lever = cg - 3.06;
    let on_car = probe.fit_load(&[0.0; 12], (cg - 4.0, cg + 1.0)).unwrap();
    assert!(on_car.converged, "{on_car:?}");
    assert!(on_car.statistic > 100.0, "{on_car:?}");
    assert!((on_car.load.lever_m - lever).abs() < 0.3, "{on_car:?}");
    let fit = probe.fit_carrying(&on_car, &[0.0; 12]).unwrap();
    assert!(fit.converged && fit.ratios.at_limit.is_empty(), "{fit:?}");
    let load = fit.load.unwrap();
    let within = |v: f64, truth: f64, sd: f64| (v - truth).abs() < 3.0 * sd;
    assert!(within(load.mass_kg, 100.0, load.mass_std_kg), "{load:?}");
    assert!(within(load.lever_m, lever, load.lever_std_m), "{load:?}");
    assert!(load.mass_std_kg < 5.0, "{load:?}");
    // The spring found at its ratio, every other part at the nominal car's.
    let r = &fit.ratios;
    for (i, (&v, ci)) in r.spring.iter().zip(&r.spring_ci95).enumerate() {
        let truth = if i == 3 { 0.8 } else { 1.0 };
        assert!(ci[0] < truth && truth < ci[1], "spring {i}: {v} ({ci:?})");
    }
    assert!(worst_ratio(r) < 0.25, "{r:?}");
    for (v, ci) in r.damper.iter().zip(&r.damper_ci95) {
        assert!(ci[0] < 1.0 && 1.0 < ci[1], "damper {v} ({ci:?})");
    }
    // The car alone (no load fitted) is not that car.
    assert!(
        fit.residual_dispersion < on_car.residual_dispersion,
        "{fit:?}"
    );
}

/// The largest |ratio − 1| of the corner parameters.
fn worst_ratio(r: &CornerRatios) -> f64 {
    r.spring
        .iter()
        .chain(&r.damper)
        .chain(&r.tire)
        .map(|v| (v - 1.0).abs())
        .fold(0.0, f64::max)
}

/// On a road of waviness 3 (measured roads: 1.5–3.5) the fit held to ISO 8608's n⁻² bends
/// the healthy car to explain the road (some ratio more than 10 % off), while the fit of the
/// road's slope and curvature finds the car, its 12 ratios within their intervals. Ground
/// truth: the reference model's response to that road.
#[test]
fn the_road_spectrum_shape_is_fitted_not_forced_on_the_car() {
    let (s, record) = reference_case(
        4,
        "waviness = 3.0\n",
        0.05,
        &bumpstop_models::channels::CORNER_ACCELERATIONS,
    );
    let iso = fit_of(
        &s,
        &record,
        FitOptions {
            road_shape: false,
            ..FitOptions::default()
        },
    );
    let shaped = fit_of(&s, &record, FitOptions::default());
    assert!(
        worst_ratio(&iso.ratios) > 0.1,
        "held to n⁻²: {:?}",
        iso.ratios
    );
    assert!(worst_ratio(&shaped.ratios) < 0.05, "{:?}", shaped.ratios);
    let covered = |v: &[f64; 4], ci: &[[f64; 2]; 4]| {
        v.iter()
            .zip(ci)
            .all(|(v, [lo, hi])| lo <= v && *lo <= 1.0 && 1.0 <= *hi)
    };
    let r = &shaped.ratios;
    assert!(
        covered(&r.spring, &r.spring_ci95) && covered(&r.damper, &r.damper_ci95),
        "{r:?}"
    );
}

/// On ISO 8608's two-slope road (waviness 3.5 below 0.25 cycles/m, 2 above: the break at
/// 1.4 Hz, among the body modes) corner accelerations see the road's shape on either side
/// of the modes: the fit places the break and finds the car, its 12 ratios within 3 % and
/// within their intervals. Ground truth: the scenario's road and the reference model.
#[test]
fn a_two_slope_road_is_fitted_with_its_break() {
    let (s, record) = reference_case(
        3,
        "waviness_low = 3.5\nbreak_cycles_per_m = 0.25\n",
        0.05,
        &bumpstop_models::channels::CORNER_ACCELERATIONS,
    );
    let fit = fit_of(&s, &record, FitOptions::default());
    let road = fit.road.clone().unwrap();
    assert_eq!(road.shape, RoadShape::TwoSlope);
    let (low, n) = (road.waviness_low.unwrap(), road.break_cycles_per_m.unwrap());
    assert!((road.waviness - 2.0).abs() < 0.3, "{road:?}");
    assert!((low - 3.5).abs() < 0.5, "{road:?}");
    assert!((0.18..0.35).contains(&n), "{road:?}");
    assert!(worst_ratio(&fit.ratios) < 0.03, "{:?}", fit.ratios);
    // Within its own 99.9 % interval (3.29 standard errors, the 95 % one's 1.96 wide).
    let r = &fit.ratios;
    for (v, ci) in [
        (&r.spring, &r.spring_ci95),
        (&r.damper, &r.damper_ci95),
        (&r.tire, &r.tire_ci95),
    ] {
        for (v, [lo, hi]) in v.iter().zip(ci) {
            let half = (hi / lo).ln() / 2.0 * 3.29 / 1.96;
            assert!(v.ln().abs() <= half, "{v} in [{lo}, {hi}]");
        }
    }
}

/// A displacement whose error is red (white noise through two poles at 0.3 Hz: ∝ ω⁻⁴ across
/// the band, as a monitor's is where the gyro's attitude error × range reaches it), 0.6 of
/// z's own RMS: with the red term the body modes stay within their 99.9 % intervals,
/// without it the fit is confidently wrong.
#[test]
fn a_red_displacement_error_is_modelled_as_noise() {
    let (s, mut record) = reference_case(9, "", 0.02, &CAMERA_RIGID_BODY);
    // Two real poles at 0.3 Hz over white noise (seeded), scaled to z's own size.
    let a = (-2.0 * std::f64::consts::PI * 0.3 / record.rate_hz).exp();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (mut y1, mut y2) = (0.0, 0.0);
    let red: Vec<f64> = (0..record.len())
        .map(|_| {
            let w: f64 = rand::RngExt::random::<f64>(&mut rng) - 0.5;
            y1 = a * y1 + w;
            y2 = a * y2 + y1;
            y2
        })
        .collect();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let scale = 0.6 * rms(&record.data[0]) / rms(&red);
    record.data[0]
        .iter_mut()
        .zip(&red)
        .for_each(|(z, r)| *z += scale * r);
    let exact = s.reference().modes();
    // The body modes' largest error in their own standard errors, and in per cent.
    let worst_mode = |fit: &RoadModelFit| {
        modes_with_spread(fit)
            .iter()
            .take(3)
            .zip(&exact)
            .map(|(m, e)| {
                let error = m.mode.frequency_hz - e.frequency_hz;
                (
                    (error / m.frequency_std_hz).abs(),
                    (error / e.frequency_hz).abs(),
                )
            })
            .fold((0.0, 0.0), |a: (f64, f64), b| (a.0.max(b.0), a.1.max(b.1)))
    };
    let white = fit_of(
        &s,
        &record,
        FitOptions {
            red_noise: false,
            ..FitOptions::default()
        },
    );
    let red = fit_of(&s, &record, FitOptions::default());
    let (red_z, red_error) = worst_mode(&red);
    let (white_z, white_error) = worst_mode(&white);
    // With the red term: within its 99.9 % interval (1.2 % here); without: a confident
    // wrong car (7.8 %, many of its standard errors).
    assert!(red_z < 3.29, "with the red term: {red_error} ({red_z} sd)");
    assert!(
        white_z > 3.29 && white_error > 3.0 * red_error,
        "white only: {white_error} ({white_z} sd) vs {red_error}"
    );
}

/// The displacement's error is the rate channels' noise through T(ω) (a monitor's markers
/// carry the gyro's attitude error): on the model's own spectra of such a record (no
/// estimation error) the fit that knows the noise is shared finds the car; the one that
/// takes each channel's noise as its own bends the car to explain the cross-spectrum (here
/// by up to 0.9 %; on the real chain's records:
/// docs/results/2026-12-22-constants.md#the-shared-gyro-noise).
#[test]
fn a_displacement_error_shared_with_the_gyro_is_noise_not_car() {
    let (s, linear) = reference_case(5, "", 0.02, &CAMERA_RIGID_BODY);
    // The record only gives the fit its windows and frequencies; what it fits is the model's
    // own spectra below.
    let record = with_rates(&linear);
    let (road, spectra) = road_spectra(&s, &record);
    let nominal = s.reference();
    let camera_x_m = s.camera.mount(&s.vehicle).x_m;
    let roles = record.roles();
    let problem_for = |coupled_noise| {
        let options = FitOptions {
            coupled_noise,
            ..FitOptions::default()
        };
        prepare(&spectra, &roles, &nominal, camera_x_m, road, options).unwrap()
    };
    let (shared_problem, _, shared_start) = problem_for(true);
    assert_eq!(
        shared_problem.coupled_pairs(),
        [(0, 1), (0, 2)],
        "z with pitch_rate and with roll_rate"
    );
    // The truth: the nominal car, the rates' noise a tenth of their density, the
    // displacement's error their noise through T = 4·(ω₀/iω)².
    let mut truth = shared_start.clone();
    truth[14 + 1] = 0.1f64.ln();
    truth[14 + 2] = 0.1f64.ln();
    for k in 0..2 {
        truth[shared_problem.coupled_index() + COUPLED_SLOPES.len() * k + 1] = 4.0;
    }
    let model = shared_problem.spectra(&truth);
    let shared = scoring(&shared_problem, &model, &shared_start, MAX_ITERATIONS).parameters;
    let worst = |p: &[f64]| p[..12].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        worst(&shared) < 2e-3,
        "shared noise fitted: {:?}",
        &shared[..12]
    );
    let (own_problem, _, own_start) = problem_for(false);
    let own = scoring(&own_problem, &model, &own_start, MAX_ITERATIONS).parameters;
    assert!(worst(&own) > 5e-3, "own noise: {:?}", &own[..12]);
}

/// The density's derivatives ([`density_derivatives`]) are its slopes: they agree with central
/// differences of the density in every parameter, at a point away from the fit's start, on
/// corner accelerations (the road's break), on camera z with the rates (red and shared noise)
/// and on camera z with the angles (the curved road), a fitted load included.
#[test]
fn the_density_derivatives_are_the_density_s_slopes() {
    for (k, channels) in [
        &CORNER_ACCELERATIONS[..],
        &CAMERA_WITH_RATES,
        &CAMERA_RIGID_BODY,
    ]
    .into_iter()
    .enumerate()
    {
        let (s, record) = if k == 1 {
            let (s, linear) = reference_case(4, "", 0.05, &CAMERA_RIGID_BODY);
            (s, with_rates(&linear))
        } else {
            reference_case(4, "", 0.05, channels)
        };
        let (road, spectra) = road_spectra(&s, &record);
        let nominal = s.reference();
        let camera_x_m = s.camera.mount(&s.vehicle).x_m;
        let (mut problem, _, start) = prepare(
            &spectra,
            &record.roles(),
            &nominal,
            camera_x_m,
            road,
            FitOptions::default(),
        )
        .unwrap();
        let mut p: Vec<f64> = start
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.02 * ((i % 5) as f64 - 2.0))
            .collect();
        if k == 0 {
            problem.load_lever_range_m = Some((-1.5, 1.5));
            p.extend([60.0, 0.3]);
        }
        let analytic = density_derivatives(&problem, &p);
        assert_eq!(analytic.len(), problem.parameters());
        for (i, analytic) in analytic.iter().enumerate() {
            let h = 1e-5 * p[i].abs().max(1.0);
            let (mut up, mut down) = (p.clone(), p.clone());
            up[i] += h;
            down[i] -= h;
            let numeric: Vec<C> = problem
                .density(&up)
                .iter()
                .zip(&problem.density(&down))
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect();
            let size = numeric.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let error = numeric
                .iter()
                .zip(analytic)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            assert!(size > 0.0, "{channels:?}: parameter {i} changes nothing");
            assert!(
                error < 1e-4 * size,
                "{channels:?}: parameter {i}: derivative off by {error:.3e} of {size:.3e}"
            );
        }
    }
}

/// On a steep road (waviness 3) camera z with pitch and roll angles hardly see the wheel hop:
/// left free, the tires wander by factors of 2–800 and pull the dampers with them. The fit
/// holds what the record does not determine at nominal, names it, and the rest come out right
/// within their intervals; corner accelerations on the same road determine all twelve. Ground
/// truth: the healthy reference model.
#[test]
fn parameters_the_channels_do_not_determine_are_held_and_named() {
    let (s, record) = reference_case(31, "waviness = 3.0\n", 0.05, &CAMERA_RIGID_BODY);
    let r = fit_of(&s, &record, FitOptions::default()).ratios;
    assert!(
        r.undetermined.iter().any(|p| p.starts_with("tire")),
        "{:?}",
        r.undetermined
    );
    let values: Vec<f64> = r.log_ratios().iter().map(|v| v.exp()).collect();
    let ci95: Vec<[f64; 2]> = [r.spring_ci95, r.damper_ci95, r.tire_ci95].concat();
    let ci999: Vec<[f64; 2]> = [r.spring_ci999, r.damper_ci999, r.tire_ci999].concat();
    for k in 0..12 {
        let (name, v, [lo, hi], [lo999, hi999]) =
            (corner_parameter_name(k), values[k], ci95[k], ci999[k]);
        if r.undetermined.contains(&name) {
            assert!(
                v == 1.0 && lo == 0.0 && hi.is_infinite(),
                "{name}: {v} [{lo}, {hi}]"
            );
            assert!(r.log_covariance[k][k].is_infinite(), "{name}");
        } else {
            assert!(
                lo999 <= 1.0 && 1.0 <= hi999,
                "{name}: {v} [{lo999}, {hi999}]"
            );
            assert!(hi / lo <= 2.0, "{name} not determined: [{lo}, {hi}]");
        }
    }
    for v in &r.spring {
        assert!((v - 1.0).abs() < 0.05, "springs {:?}", r.spring);
    }
    let (s, record) = reference_case(31, "waviness = 3.0\n", 0.05, &CORNER_ACCELERATIONS);
    let corners = fit_of(&s, &record, FitOptions::default()).ratios;
    assert!(
        corners.undetermined.is_empty(),
        "{:?}",
        corners.undetermined
    );
}

/// A surface whose left and right tracks share their unevenness (coherence 0.8: the right
/// track 0.8 × the left plus 0.6 × an independent one). Read as independent tracks, camera z
/// with the rates sees less roll than such a car gives and bends the dampers; with the
/// coherence fitted it finds γ and the car. Ground truth: the reference model on that road.
#[test]
fn the_tracks_coherence_is_fitted_not_forced_to_nothing() {
    use bumpstop_models::linear_run::linear_road_record_with_rates;
    let (mut s, _) = reference_case(33, "", 0.05, &CAMERA_RIGID_BODY);
    let p = s.road.profile.clone().unwrap();
    let other = p.reseeded(p.seed + 1);
    let mut coherent = p.clone();
    coherent.right_m = p
        .left_m
        .iter()
        .zip(&other.right_m)
        .map(|(l, r)| 0.8 * l + 0.6 * r)
        .collect();
    s.road.profile = Some(coherent);
    let noise = Noise {
        fraction: 0.05,
        seed: 10_033,
    };
    let record = linear_road_record_with_rates(&s, 100.0, Some(noise))
        .unwrap()
        .select(&CAMERA_WITH_RATES)
        .unwrap();
    let mean_damper = |f: &RoadModelFit| f.ratios.damper.iter().sum::<f64>() / 4.0 - 1.0;
    let fitted = fit_of(&s, &record, FitOptions::default());
    let coherence = fitted.road.as_ref().unwrap().coherence;
    assert!((coherence - 0.8).abs() < 0.05, "coherence {coherence}");
    assert!(
        mean_damper(&fitted).abs() < 0.02,
        "{:?}",
        fitted.ratios.damper
    );
    let r = &fitted.ratios;
    for (v, [lo, hi]) in r.damper.iter().zip(&r.damper_ci95) {
        assert!(*lo <= 1.0 && 1.0 <= *hi, "damper {v} [{lo}, {hi}]");
    }
    let independent = fit_of(
        &s,
        &record,
        FitOptions {
            coherent_tracks: false,
            ..FitOptions::default()
        },
    );
    assert!(
        mean_damper(&independent) < -0.035,
        "{:?}",
        independent.ratios.damper
    );
}
