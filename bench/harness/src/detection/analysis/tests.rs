use bumpstop_diagnosis::change::{PartTest, WindowTests};
use bumpstop_models::{Component, Corner};

use super::*;
use crate::detection::{Drive, WindowRecord};

/// A window ending at `end_s` in which spring RR reads `ratio` with χ² `statistic` and every
/// other part reads healthy.
fn window(end_s: f64, ratio: f64, statistic: f64) -> WindowRecord {
    let parts = ["spring", "damper", "tire"]
        .iter()
        .flat_map(|c| ["FL", "FR", "RL", "RR"].map(|k| (*c, k)))
        .map(|(component, corner)| {
            let faulted = (component, corner) == ("spring", "RR");
            PartTest {
                component: component.into(),
                corner: corner.into(),
                ratio: if faulted { ratio } else { 1.0 },
                ratio_interval: [0.99, 1.01],
                statistic: if faulted { statistic } else { 0.0 },
            }
        })
        .collect();
    WindowRecord {
        end_s,
        verdict: "healthy".into(),
        part: None,
        tests: Some(WindowTests {
            start_s: end_s - 120.0,
            end_s,
            parts,
            load: false,
            unexplained: false,
        }),
        took_s: Some(1.0),
    }
}

fn drive(onset: Option<Onset>, windows: Vec<WindowRecord>) -> DriveResult {
    DriveResult {
        drive: Drive {
            index: 0,
            seed: 1,
            class: "B".into(),
            speed_kmh: 20.0,
            duration_s: 600.0,
            onset,
            load: None,
        },
        windows,
        error: None,
        wall_s: 1.0,
    }
}

fn step() -> Onset {
    Onset {
        component: Component::Spring,
        corner: Corner::RR,
        loss: 0.2,
        shape: Shape::Step,
        start_s: 150.0,
        ramp_s: 0.0,
    }
}

#[test]
fn the_poisson_interval_is_garwood_s() {
    let none = poisson_interval(0, 1.0);
    assert_eq!(none[0], 0.0);
    assert!((none[1] - 3.689).abs() < 1e-3, "{none:?}");
    let five = poisson_interval(5, 10.0);
    assert!((five[0] - 0.1623).abs() < 1e-3, "{five:?}");
    assert!((five[1] - 1.1668).abs() < 1e-3, "{five:?}");
}

/// A loss of spring RR from 150 s: healthy windows before, the part's departure after. The
/// alarm names it after the onset; the settled window (ending at or after 270 s) gives the
/// degree.
#[test]
fn a_drive_is_judged_on_its_alarm_after_the_onset_and_its_settled_window() {
    let plan = Plan::default();
    let windows: Vec<WindowRecord> = (0..30)
        .map(|k| {
            let end = 120.0 + 10.0 * k as f64;
            if end <= 150.0 {
                window(end, 1.0, 0.0)
            } else {
                window(end, 0.82, 400.0)
            }
        })
        .collect();
    let result = drive(Some(step()), windows);
    let h = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, plan.window_s).threshold;
    let j = judge(&result, &plan, h).unwrap();
    assert!(!j.early);
    assert!(j.right, "{j:?}");
    // z = −20 a window, weighed 1/12: (20 − 1.5)/12 = 1.54 a window, over h = 2.07 at the 2nd.
    assert_eq!(j.delay_s.map(|d| d.round()), Some(20.0), "{j:?}");
    assert_eq!(j.settled, Some([0.82, 0.8]));
    let g = group(Shape::Step, 0.2, "all".into(), &[&j], &plan);
    assert_eq!(g.detected, 1.0);
    assert_eq!(g.degree_within, 1.0);
    assert!(g.passed, "{g:?}");
}

/// An alarm before the onset is a false alarm, not a detection.
#[test]
fn an_alarm_before_the_onset_is_not_a_detection() {
    let plan = Plan::default();
    let windows = (0..30)
        .map(|k| window(120.0 + 10.0 * k as f64, 0.82, 400.0))
        .collect();
    // 1.54 a window from 120 s: over 4 at 140 s.
    let j = judge(&drive(Some(step()), windows), &plan, 4.0).unwrap();
    assert!(j.early && !j.right && j.delay_s.is_none(), "{j:?}");
}

/// On a healthy drive each alarm restarts the detector, so a lasting departure alarms again
/// and again; without restarting, once.
#[test]
fn false_alarms_restart_the_detector() {
    let plan = Plan::default();
    let windows = (0..60)
        .map(|k| window(120.0 + 10.0 * k as f64, 0.9, 100.0))
        .collect();
    let result = drive(None, windows);
    let once = alarms(&result, &plan, 7.0, false);
    let renewed = alarms(&result, &plan, 7.0, true);
    assert_eq!(once.len(), 1);
    // (10 − 1.5)/12 = 0.71 a window: one alarm each 10 windows.
    assert_eq!(renewed.len(), 6, "{renewed:?}");
    let h = healthy(&[result], &plan, 7.0);
    assert!((h.hours - 60.0 * 10.0 / 3600.0).abs() < 1e-9);
    assert_eq!(h.false_alarms, 6);
}
