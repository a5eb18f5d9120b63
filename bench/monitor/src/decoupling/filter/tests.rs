use super::*;

/// Across a gap the markers' agreement corrects the interpolated attitude as far as its
/// covariance against the prior allows: all of a sharp one, none of one that says nothing.
#[test]
fn an_attitude_across_a_gap_takes_the_markers_tilt_as_far_as_they_see_it() {
    let level = UnitQuaternion::identity();
    let delta = Vector2::new(0.004, -0.002);
    let sharp = across_gap(&level, delta, Matrix2::identity() * 1e-12, 0.01);
    let [pitch, roll] = tilt_of(&sharp);
    assert!((pitch - 0.004).abs() < 1e-8 && (roll + 0.002).abs() < 1e-8);
    // As uncertain as the prior: half of it.
    let even = across_gap(&level, delta, Matrix2::identity() * 1e-4, 0.01);
    assert!((tilt_of(&even)[0] - 0.002).abs() < 1e-8);
    let blind = across_gap(&level, delta, Matrix2::identity() * 1e6, 0.01);
    assert!(tilt_of(&blind)[0].abs() < 1e-9);
}

/// Pitch (nose up) and roll (left side up) of `q`, as [`corrected`] turns them.
fn tilt_of(q: &UnitQuaternion<f64>) -> [f64; 2] {
    let (roll, pitch, _) = q.euler_angles();
    [-pitch, roll]
}

/// The clock estimate on the corrections a body pitching at 1.5 Hz (0.2 rad/s) gives when
/// the camera's stamps are `late_s` late, with 0.5 mrad of noise, at 90 Hz.
fn clock_run(late_s: f64, frames: usize) -> AttitudeCorrection {
    clock_run_pitching(late_s, frames, 0.2, 0.01)
}

/// The same, the body pitching at `rate` rad/s, the IMU's tilt error within `tilt_rad`.
fn clock_run_pitching(late_s: f64, frames: usize, rate: f64, tilt_rad: f64) -> AttitudeCorrection {
    let mut c = AttitudeCorrection::new(tilt_rad, 5.0);
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.5e-3 * 12f64.sqrt()
    };
    for k in 0..frames {
        let t = k as f64 / 90.0;
        c.predict(t);
        let w = Vector2::new(rate * (2.0 * std::f64::consts::PI * 1.5 * t).cos(), 0.0);
        // The markers see the true tilt (none) less the correction, and the lag.
        let [p, r] = c.correction();
        let relative = Vector2::new(noise() - p, noise() - r) - w * (late_s - c.clock_offset());
        c.update(relative, Matrix2::identity() * 0.25e-6, Some(w));
    }
    c
}

#[test]
fn a_late_camera_clock_is_found_where_the_body_turns_and_then_applied() {
    let c = clock_run(0.02, 450);
    let (estimate, sd, applied) = c.clock_estimate();
    assert!(applied, "{estimate} ± {sd}");
    assert!((estimate - 0.02).abs() < 2.0 * sd, "{estimate} ± {sd}");
    assert!(sd < 5e-3, "{estimate} ± {sd}");
    assert!((c.clock_offset() - estimate).abs() < 1e-12);
}

#[test]
fn a_clock_offset_learnt_only_slowly_is_reported_but_not_applied() {
    // A gentle road's turning (0.01 rad/s), an IMU that knows its tilt: a minute shows
    // 20 ms, but no moment does.
    let c = clock_run_pitching(0.02, 90 * 60, 0.01, 1e-4);
    let (estimate, sd, applied) = c.clock_estimate();
    assert!(estimate.abs() > 3.0 * sd, "{estimate} ± {sd}");
    assert!(!applied, "{estimate} ± {sd}");
    assert_eq!(c.clock_offset(), 0.0);
}

#[test]
fn an_agreement_neither_tilt_nor_clock_explains_is_left_out() {
    // Half a second of a gently turning body, then one frame's 0.44 rad of roll (a track gone
    // to another cone on a steep road).
    let mut c = AttitudeCorrection::new(0.01, 5.0);
    let rates = Some(Vector2::new(0.02, 0.04));
    for k in 0..45 {
        c.predict(k as f64 / 90.0);
        c.update(Vector2::zeros(), Matrix2::identity() * 4e-6, rates);
    }
    c.predict(0.5);
    c.update(
        Vector2::new(5e-4, 0.44),
        Matrix2::identity() * 2.25e-4,
        rates,
    );
    let (estimate, sd, applied) = c.clock_estimate();
    assert!(!applied && estimate.abs() < 1e-3, "{estimate} ± {sd}");
    assert!(c.correction()[1].abs() < 1e-3, "{:?}", c.correction());
}

#[test]
fn clocks_that_agree_are_left_alone() {
    let c = clock_run(0.0, 450);
    let (estimate, sd, applied) = c.clock_estimate();
    assert!(!applied, "{estimate} ± {sd}");
    assert_eq!(c.clock_offset(), 0.0);
    assert!(estimate.abs() < 3.0 * sd, "{estimate} ± {sd}");
}
