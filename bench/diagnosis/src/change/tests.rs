use super::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const PARTS: [&str; 3] = ["spring", "damper", "tire"];
const CORNERS: [&str; 4] = ["FL", "FR", "RL", "RR"];

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(f64::MIN_POSITIVE), rng.random());
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A window's verdict whose twelve parts depart by `z` (N(0, 1) noise, `shift` added to the
/// RR damper), 1 % of ratio per standard deviation.
fn verdict(k: usize, window_s: f64, rng: &mut ChaCha8Rng, shift: f64) -> serde_json::Value {
    let mut candidates = Vec::new();
    for p in PARTS {
        for c in CORNERS {
            let mut z = normal(rng);
            if (p, c) == ("damper", "RR") {
                z += shift;
            }
            let ratio = (0.01 * z).exp();
            candidates.push(serde_json::json!({
                "component": p, "corner": c, "ratio": ratio,
                "ratio_interval": [ratio * (-0.0196f64).exp(), ratio * 0.0196f64.exp()],
                "statistic": z * z,
            }));
        }
    }
    let end = (k + 1) as f64 * window_s;
    serde_json::json!({
        "window": {"start_s": end - window_s, "end_s": end},
        "candidates": candidates,
    })
}

/// Windows until the first alarm of a fresh detector over independent windows, the change
/// (`shift`) from window `onset` on; and the alarm.
fn run(design: Design, seed: u64, shift: f64, onset: usize) -> (usize, Alarm) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut d = ChangeDetector::new(design, design.window_s);
    for k in 0.. {
        let s = if k >= onset { shift } else { 0.0 };
        if let Some(a) = d.push(&verdict(k, design.window_s, &mut rng, s)) {
            return (k + 1, a.clone());
        }
    }
    unreachable!()
}

#[test]
fn the_design_threshold_gives_its_false_alarm_rate() {
    let design = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, 120.0);
    // 0.1 an hour over 12 sums: each sum's run length 3 600 windows, h about 2.07 for k = 1.5.
    assert!((2.02..2.12).contains(&design.threshold), "{design:?}");
    // Healthy driving, windows independent: the mean time to a false alarm is 10 h = 300
    // windows of 120 s.
    let runs = 300;
    let mean = (0..runs)
        .map(|s| run(design, s, 0.0, usize::MAX).0)
        .sum::<usize>() as f64
        / runs as f64;
    let hours = mean * 120.0 / 3600.0;
    println!(
        "h = {:.3}: mean time to a false alarm {hours:.2} h over {runs} runs",
        design.threshold
    );
    assert!(
        (7.5..12.5).contains(&hours),
        "mean time to a false alarm {hours:.2} h"
    );
}

#[test]
fn a_loss_is_found_in_the_expected_time_and_named() {
    let design = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, 120.0);
    let (shift, onset, runs) = (-3.0, 5, 200);
    let (mut delays, mut counted) = (0.0, 0);
    for s in 0..runs {
        let (windows, alarm) = run(design, 1000 + s, shift, onset);
        if windows <= onset {
            continue; // a false alarm before the change: rare at this design
        }
        assert_eq!(
            (
                alarm.component.as_str(),
                alarm.corner.as_str(),
                alarm.direction.as_str()
            ),
            ("damper", "RR", "loss"),
            "{alarm:?}"
        );
        delays += (windows - onset) as f64;
        counted += 1;
    }
    assert!(
        counted > runs * 9 / 10,
        "{counted} of {runs} without a false alarm first"
    );
    let mean_windows = delays / counted as f64;
    let expected = design.expected_delay_s(3.0) / 120.0;
    println!("a 3σ loss: found after {mean_windows:.2} windows on average (design {expected:.2})");
    assert!(
        (mean_windows - expected).abs() < 0.75,
        "mean delay {mean_windows:.2} windows, design {expected:.2}"
    );
}

/// A part reading above its baseline, however long, is no alarm: the detector watches losses.
#[test]
fn a_gain_is_no_alarm() {
    let design = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, 120.0);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut d = ChangeDetector::new(design, 120.0);
    assert!((0..100).all(|k| d.push(&verdict(k, 120.0, &mut rng, 8.0)).is_none()));
    assert!(d.largest().is_some_and(|(s, _)| s < design.threshold));
}

/// Windows the single-part model does not fit leave the sums as they are: a load explains them
/// (a passenger got in), or nothing does (`unknown`). The same departure in windows that name
/// one part raises the alarm.
#[test]
fn windows_a_load_or_nothing_explains_are_no_evidence() {
    let design = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, 120.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut windows: Vec<serde_json::Value> =
        (0..40).map(|k| verdict(k, 120.0, &mut rng, -8.0)).collect();
    let alarm_with = |windows: &[serde_json::Value]| {
        let mut d = ChangeDetector::new(design, 120.0);
        windows.iter().any(|w| d.push(w).is_some())
    };
    for w in &mut windows {
        w["verdict"] = "fault".into();
    }
    assert!(alarm_with(&windows));
    for (k, w) in windows.iter_mut().enumerate() {
        if k % 2 == 0 {
            w["verdict"] = "healthy".into();
            w["load"] = serde_json::json!({"mass_kg": 80.0});
        } else {
            w["verdict"] = "unknown".into();
        }
    }
    assert!(!alarm_with(&windows));
    let tests = WindowTests::of(&windows[1]).unwrap();
    assert!(tests.unexplained && !tests.load);
    assert!(WindowTests::of(&windows[0]).unwrap().load);
}
