//! The monitor on a simulated drive: what the IMU's messages state about its noise changes what
//! the monitor makes of it.

use bumpstop_harness::truth::Truth;
use bumpstop_models::Scenario;
use bumpstop_monitor::decoupling::FilterSettings;
use bumpstop_monitor::{Monitor, Sample};
use bumpstop_transport::messages::{Imu, decode, encode};
use bumpstop_transport::topics::Topics;

/// RMS of `exact` − truth band-passed 0.5–20 Hz (the body modes' band), mm, after 10 s.
fn band_error_mm(samples: &[Sample], truth: &mut Truth) -> f64 {
    use rustfft::{FftPlanner, num_complex::Complex};
    let error: Vec<f64> = samples
        .iter()
        .filter(|s| s.stamp_ns > 10_000_000_000)
        .filter_map(|s| Some(s.exact_m? - truth.at(s.stamp_ns)?))
        .collect();
    // The drift (a ramp: speed × the lasting tilt) taken out as a cubic, the record
    // mirrored so that its ends meet: neither leaks into the band.
    let n = error.len();
    let t = |i: usize| 2.0 * i as f64 / (n - 1) as f64 - 1.0;
    let basis = nalgebra::DMatrix::from_fn(n, 4, |i, j| t(i).powi(j as i32));
    let fit = basis
        .clone()
        .svd(true, true)
        .solve(&nalgebra::DVector::from_column_slice(&error), 1e-12)
        .unwrap();
    let detrended = nalgebra::DVector::from_column_slice(&error) - basis * fit;
    let mut x: Vec<Complex<f64>> = detrended
        .iter()
        .chain(detrended.iter().rev())
        .map(|&e| Complex::new(e, 0.0))
        .collect();
    let n = x.len();
    let mut planner = FftPlanner::new();
    planner.plan_fft_forward(n).process(&mut x);
    // 90 Hz frames: bin k is k·90/n Hz (and its mirror).
    let kept: f64 = (1..n)
        .filter(|&k| {
            let f = k.min(n - k) as f64 * 90.0 / n as f64;
            (0.5..=20.0).contains(&f)
        })
        .map(|k| x[k].norm_sqr())
        .sum();
    (kept / (n as f64 * n as f64)).sqrt() * 1e3
}

/// A consumer MEMS gyro's angle random walk tilts every ray; stated on the IMU's messages,
/// it keeps the markers from carrying that tilt × range into `exact` at the body modes
/// (the accelerometer carries them). Same drive, the covariance zeroed: the error as before.
#[test]
fn a_gyros_stated_noise_keeps_its_tilt_out_of_the_displacement_at_the_body_modes() {
    use bumpstop_sensors::sim::source::SimSource;
    let scenario = Scenario::from_toml(
        "speed_kmh = 20.0\nduration_s = 40.0\n[road]\nclass = \"B\"\nseed = 7\n\
         [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = 10007\n",
        "road",
    )
    .unwrap();
    let topics = Topics::new("road");
    let mut source = SimSource::new(&scenario, topics.clone(), 90.0, true).unwrap();
    let mut drive = Vec::new();
    let mut messages = Vec::new();
    while source.next_step(&mut messages).unwrap() {
        drive.append(&mut messages);
    }
    let run = |stated: bool| {
        let mut monitor = Monitor::new(topics.clone());
        let mut truth = Truth::default();
        let mut samples = Vec::new();
        for m in &drive {
            if m.topic == topics.camera_pose() {
                truth.push(&m.bytes);
            } else if m.topic == topics.imu() && !stated {
                let mut imu: Imu = decode(&m.bytes).unwrap();
                imu.angular_velocity_covariance = [0.0; 9];
                samples.extend(monitor.feed(&m.topic, &encode(&imu)));
            } else {
                samples.extend(monitor.feed(&m.topic, &m.bytes));
            }
        }
        samples.extend(monitor.finish());
        (
            band_error_mm(&samples, &mut truth),
            monitor.filter_settings().tilt_noise_rad,
        )
    };
    let (stated_mm, noise) = run(true);
    let (unstated_mm, none) = run(false);
    let density = 0.014f64.to_radians();
    assert!((noise / FilterSettings::tilt_noise_for_gyro(density) - 1.0).abs() < 0.01);
    assert_eq!(none, 0.0);
    assert!(
        stated_mm < 0.7 * unstated_mm,
        "band error {stated_mm:.3} mm stated, {unstated_mm:.3} mm not"
    );
}
