use super::*;
use crate::records::{RecordRead, ZSource};
use bumpstop_monitor::decoupling::Flags;
use bumpstop_transport::messages::{Header, Time, encode};

pub(crate) fn settings(window_s: f64, every_s: f64) -> Arc<OnlineSettings> {
    Arc::new(OnlineSettings {
        windowing: Windowing {
            method: "exact",
            window_s,
            every_s,
        },
        setup: DriveSetup {
            preset: "default".into(),
            speed_kmh: Some(20.0),
            read: RecordRead {
                z_source: ZSource::Exact,
                rate_hz: 100.0,
                namespace: "bumpstop".into(),
                channels: Vec::new(),
            },
        },
        baseline: Baseline::nominal("default").unwrap(),
        options: DiagnosisOptions::default(),
    })
}

pub(crate) fn sample(t: f64) -> Sample {
    Sample {
        stamp_ns: (t * 1e9) as u64,
        exact_m: Some((2.0 * t).sin() * 1e-3),
        paper_m: None,
        vision_m: None,
        markers: 3,
        flags: Flags::default(),
    }
}

fn imu(t: f64) -> Vec<u8> {
    let mut m = Imu::level(Header {
        stamp: Time::from_seconds(t),
        frame_id: "imu".into(),
    });
    m.angular_velocity.y = (3.0 * t).cos() * 0.01;
    m.angular_velocity.x = (5.0 * t).cos() * 0.01;
    encode(&m)
}

/// Feeds `from..to` s: z at 30 Hz, the IMU at 100 Hz; the ticks it gives.
fn feed(r: &mut RunningDiagnosis, from: f64, to: f64) -> Vec<Tick> {
    let mut ticks = Vec::new();
    let mut t = from;
    while t < to {
        r.push_imu(&imu(t));
        if ((t * 100.0).round() as u64).is_multiple_of(3) {
            r.push_sample(&sample(t));
        }
        ticks.extend(std::iter::from_fn(|| r.tick()));
        t += 0.01;
    }
    ticks
}

#[test]
fn windows_slide_by_the_step_and_the_last_one_ends_the_stream() {
    let mut r = RunningDiagnosis::new(settings(40.0, 10.0).windowing);
    let ticks = feed(&mut r, 0.0, 55.0);
    let ends: Vec<(f64, Option<f64>)> = ticks
        .iter()
        .map(|t| match t {
            Tick::Collecting { end_ns, .. } => (*end_ns as f64 * 1e-9, None),
            Tick::Window(w) => (w.end_ns as f64 * 1e-9, Some(w.start_ns as f64 * 1e-9)),
        })
        .collect();
    let expected = [
        (10.0, None),
        (20.0, None),
        (30.0, None),
        (40.0, Some(0.0)),
        (50.0, Some(10.0)),
    ];
    assert_eq!(ends.len(), expected.len(), "{ends:?}");
    for ((end, start), (e, s)) in ends.iter().zip(expected) {
        assert!((end - e).abs() < 1e-6, "{ends:?}");
        assert_eq!(start.map(|v| v.round()), s, "{ends:?}");
    }
    // Every window's series bound it, so it resamples without a gap or a missing end.
    let last = r.last().expect("a last window");
    assert!(last.last);
    assert!((last.end_ns as f64 * 1e-9 - 54.99).abs() < 0.02, "{last:?}");
    assert!((last.end_ns - last.start_ns) as f64 * 1e-9 - 40.0 < 1e-6);
    for w in ticks
        .iter()
        .filter_map(|t| match t {
            Tick::Window(w) => Some(w),
            Tick::Collecting { .. } => None,
        })
        .chain([&last])
    {
        let series: Vec<&[(u64, f64)]> = w.series.iter().map(Vec::as_slice).collect();
        let mut rows = 0;
        crate::records::resample_series(
            &series,
            &CHANNELS,
            100.0,
            (w.start_ns, w.end_ns),
            &mut |_| {
                rows += 1;
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(
            rows,
            ((w.end_ns - w.start_ns) as f64 * 1e-7).floor() as usize + 1
        );
    }
    // Memory holds a window and a step, not the stream.
    assert!(r.series[1].len() < 100 * 52, "{}", r.series[1].len());
    // Nothing new since: no second last window.
    assert!(r.last().is_none());
}

#[test]
fn a_window_that_cannot_be_identified_is_an_unknown_verdict_with_its_reason() {
    // 30 s of a constant displacement: the identification refuses it; the verdict says so.
    let settings = settings(20.0, 10.0);
    let mut r = RunningDiagnosis::new(settings.windowing);
    let mut t = 0.0;
    while t < 30.0 {
        r.push_imu(&imu(t));
        let mut s = sample(t);
        s.exact_m = Some(0.0);
        r.push_sample(&s);
        t += 0.01;
    }
    let w = r.last().unwrap();
    let v: serde_json::Value = serde_json::from_str(&diagnose_window(&w, &settings).json).unwrap();
    assert_eq!(v["verdict"], "unknown", "{v}");
    assert!(
        v["reason"]
            .as_str()
            .unwrap()
            .contains("channel `z`: is constant"),
        "{v}"
    );
    assert_eq!(v["modal_signature"]["verdict"], "unknown", "{v}");
    assert!(v["ratio"].is_null() && v["component"].is_null(), "{v}");
}

#[test]
fn a_window_takes_the_speed_it_holds_and_one_that_changes_is_an_unknown_verdict() {
    let mut given = (*settings(20.0, 10.0)).clone();
    given.setup.speed_kmh = None;
    let settings = Arc::new(given);
    let mut r = RunningDiagnosis::new(settings.windowing);
    // Speeding up from 18 to 21.6 km/h over the 30 s, at 10 Hz.
    for k in 0..300u64 {
        r.push_speed(k * 100_000_000, 5.0 + k as f64 / 300.0);
    }
    feed(&mut r, 0.0, 30.0);
    let w = r.last().unwrap();
    assert!(w.speed.iter().all(|p| p.0 >= w.start_ns && p.0 <= w.end_ns));
    assert!(w.speed.len() >= 199, "{}", w.speed.len());
    let v: serde_json::Value = serde_json::from_str(&diagnose_window(&w, &settings).json).unwrap();
    assert_eq!(v["verdict"], "unknown", "{v}");
    let reason = v["reason"].as_str().unwrap();
    assert!(reason.contains("`bumpstop/vehicle/twist`"), "{v}");
    assert!(reason.contains("changes from"), "{v}");
    // A window without a speed, and none given, says where it looked.
    let mut bare = RunningDiagnosis::new(settings.windowing);
    feed(&mut bare, 0.0, 25.0);
    let v: serde_json::Value =
        serde_json::from_str(&diagnose_window(&bare.last().unwrap(), &settings).json).unwrap();
    assert!(
        v["reason"].as_str().unwrap().contains("0 speed samples"),
        "{v}"
    );
}
