use super::*;
use bumpstop_models::Scenario;
use bumpstop_transport::messages::{Header, Quaternion, Time, Vector3, encode};

fn header(t: f64, frame: &str) -> Header {
    Header {
        stamp: Time::from_seconds(t),
        frame_id: frame.into(),
    }
}

fn imu(t: f64, w: f64) -> Vec<u8> {
    encode(&Imu {
        header: header(t, "imu"),
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w,
        },
        orientation_covariance: [0.0; 9],
        angular_velocity: Vector3::default(),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3::default(),
        linear_acceleration_covariance: [0.0; 9],
    })
}

fn image(t: f64, encoding: &str, bytes_per_pixel: u32, short: bool) -> Vec<u8> {
    let (w, h) = (640u32, 480u32);
    let mut data = vec![100u8; (w * h * bytes_per_pixel) as usize];
    if short {
        data.pop();
    }
    encode(&Image {
        header: header(t, "camera_left"),
        height: h,
        width: w,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: w * bytes_per_pixel,
        data,
    })
}

#[test]
fn frames_of_another_size_than_the_calibration_are_refused_and_named() {
    let topics = Topics::new("bumpstop");
    let rig = Scenario::builtin("bump-10kmh").unwrap().camera;
    let [l, r] = [Eye::Left, Eye::Right]
        .map(|eye| CameraInfo::from_calibration(&rig.camera_info(eye), header(0.0, "c")));
    let half = |i: &CameraInfo| CameraInfo {
        width: i.width / 2,
        height: i.height / 2,
        ..i.clone()
    };
    // A calibration given for half-size eyes, then the same on the bus.
    let mut fixed = Monitor::new(topics.clone());
    fixed.fix_calibration(half(&l), half(&r)).unwrap();
    let mut bus = Monitor::new(topics.clone());
    for (eye, info) in [(Eye::Left, half(&l)), (Eye::Right, half(&r))] {
        bus.feed(&topics.camera_info(eye), &encode(&info));
    }
    for (m, source) in [
        (&mut fixed, "the calibration's"),
        (&mut bus, "its camera info's"),
    ] {
        m.feed(&topics.imu(), &imu(0.0, 1.0));
        m.feed(&topics.image(Eye::Left), &image(0.01, "rgb8", 3, false));
        assert_eq!(m.counts.refused, 1, "{:?}", m.log);
        assert!(
            m.log[0].contains("image 640x480 does not match")
                && m.log[0].contains(source)
                && m.log[0].contains("320x240"),
            "{:?}",
            m.log
        );
    }
}

#[test]
fn bad_input_is_flagged_or_counted_never_fatal() {
    let topics = Topics::new("bumpstop");
    let mut m = Monitor::new(topics.clone());
    let rig = Scenario::builtin("bump-10kmh").unwrap().camera;
    for eye in [Eye::Left, Eye::Right] {
        let info = CameraInfo::from_calibration(&rig.camera_info(eye), header(0.0, "c"));
        assert!(m.feed(&topics.camera_info(eye), &encode(&info)).is_empty());
    }
    let mut samples = Vec::new();
    // IMU at 400 Hz to 0.1 s, a gap to 0.3 s, then on; one NaN attitude.
    for k in (0..=40).chain(120..=160) {
        samples.extend(m.feed(&topics.imu(), &imu(k as f64 / 400.0, 1.0)));
    }
    samples.extend(m.feed(&topics.imu(), &imu(0.4005, f64::NAN)));
    // A pair with nothing in view, a pair inside the IMU gap, a left frame without partner.
    for t in [0.05, 0.2] {
        for eye in [Eye::Left, Eye::Right] {
            samples.extend(m.feed(&topics.image(eye), &image(t, "rgb8", 3, false)));
        }
    }
    samples.extend(m.feed(&topics.image(Eye::Left), &image(0.3, "rgb8", 3, false)));
    // Refused: a mono8 frame (no colour for the cones), one whose data disagrees with its
    // header, bytes that are no image.
    m.feed(&topics.image(Eye::Left), &image(0.35, "mono8", 1, false));
    m.feed(&topics.image(Eye::Right), &image(0.35, "rgb8", 3, true));
    m.feed(&topics.image(Eye::Right), &[0, 1, 0, 0, 9, 9]);
    // Projected tips with a NaN: refused, named.
    let tips = PolygonStamped {
        header: header(0.36, "camera_left"),
        polygon: bumpstop_transport::messages::Polygon {
            points: vec![bumpstop_transport::messages::Point32 {
                x: f32::NAN,
                y: 240.0,
                z: 50.0,
            }],
        },
    };
    m.feed(&topics.markers(Eye::Left), &encode(&tips));
    samples.extend(m.finish());
    assert_eq!(samples.len(), 2, "{samples:?}");
    assert!(
        samples
            .iter()
            .all(|s| s.flags.marker_lost && s.exact_m.is_none())
    );
    assert!(!samples[0].flags.imu_gap);
    assert!(samples[1].flags.imu_gap, "0.2 s lies in the IMU gap");
    assert_eq!(m.counts.alone, 1);
    assert_eq!(m.counts.refused, 5, "{:?}", m.log);
    assert!(
        m.log
            .iter()
            .any(|l| l.contains("markers") && l.contains("NaN")),
        "{:?}",
        m.log
    );
    assert!(
        m.log.iter().any(|l| l.contains("imu") && l.contains("NaN")),
        "{:?}",
        m.log
    );
    assert!(m.log.iter().any(|l| l.contains("mono8")), "{:?}", m.log);
    assert!(
        m.log.iter().any(|l| l.contains("header says")),
        "{:?}",
        m.log
    );
}
