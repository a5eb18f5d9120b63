use super::*;

#[test]
fn a_header_stamp_is_read_from_the_first_bytes() {
    let image = Image {
        header: header("camera_left"),
        height: 1,
        width: 1,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 3,
        data: vec![1, 2, 3],
    };
    assert_eq!(
        header_stamp(&encode(&image)),
        Some(Time { sec: 1, nanosec: 2 })
    );
    assert_eq!(header_stamp(&[0, 1, 0, 0, 1]), None);
    assert_eq!(header_stamp(&[0u8; 16]), None, "big-endian or no CDR");
}

fn header(frame: &str) -> Header {
    Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: frame.into(),
    }
}

#[test]
fn header_bytes_are_the_ros2_cdr_layout() {
    // Encapsulation, sec (i32), nanosec (u32), string length incl. NUL, chars, NUL.
    let bytes = encode(&header("cam"));
    assert_eq!(
        bytes,
        [
            0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0, b'c', b'a', b'm', 0
        ]
    );
}

#[test]
fn doubles_align_to_eight_bytes_from_the_payload_start() {
    // Header "im" ends at payload offset 15: one pad byte before the quaternion.
    let imu = Imu {
        header: header("im"),
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
        orientation_covariance: [0.0; 9],
        angular_velocity: Vector3 {
            x: 0.1,
            y: 0.2,
            z: 0.3,
        },
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.81,
        },
        linear_acceleration_covariance: [0.0; 9],
    };
    let bytes = encode(&imu);
    assert_eq!(bytes.len(), 4 + 16 + 8 * (4 + 9 + 3 + 9 + 3 + 9));
    assert_eq!(
        f64::from_le_bytes(bytes[4 + 16 + 24..4 + 16 + 32].try_into().unwrap()),
        1.0,
        "w at payload offset 40"
    );
    assert_eq!(decode::<Imu>(&bytes).unwrap(), imu);
}

#[test]
fn images_round_trip_and_bad_bytes_are_errors() {
    let image = Image {
        header: header("camera_left"),
        height: 2,
        width: 3,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 9,
        data: (0..18).collect(),
    };
    let bytes = encode(&image);
    assert_eq!(decode::<Image>(&bytes).unwrap(), image);
    for cut in [0, 3, 10, bytes.len() - 1] {
        assert!(
            decode::<Image>(&bytes[..cut]).is_err(),
            "truncated at {cut}"
        );
    }
    let e = decode::<CameraInfo>(&encode(&header("x"))).unwrap_err();
    assert!(e.to_string().starts_with("cannot decode CameraInfo"), "{e}");
    let mut short = image.clone();
    short.data.pop();
    let e = check(Image::TYPE, &encode(&short)).unwrap_err();
    assert!(e.to_string().contains("17 bytes, header says 18"), "{e}");
    assert!(check(Image::TYPE, &bytes).is_ok());
}

#[test]
fn a_message_of_another_type_is_refused() {
    let imu = Imu {
        header: header("imu"),
        orientation: Quaternion {
            x: 0.01,
            y: -0.02,
            z: 0.3,
            w: 0.95,
        },
        orientation_covariance: [1e-4; 9],
        angular_velocity: Vector3 {
            x: 0.1,
            y: -0.05,
            z: 0.01,
        },
        angular_velocity_covariance: [1e-6; 9],
        linear_acceleration: Vector3 {
            x: 0.3,
            y: -0.1,
            z: 9.81,
        },
        linear_acceleration_covariance: [1e-3; 9],
    };
    let bytes = encode(&imu);
    for t in [Image::TYPE, CameraInfo::TYPE, PoseStamped::TYPE] {
        assert!(check(t, &bytes).is_err(), "Imu read as {t}");
    }
    assert_eq!(check(Imu::TYPE, &bytes).unwrap(), imu.header.stamp);
    assert!(matches!(
        check("std_msgs/msg/Float64", &bytes),
        Err(MessageError::UnknownType(_))
    ));
    // A string that is no bench JSON has no stamp.
    let text = encode(&StringMessage {
        data: "hello".into(),
    });
    assert!(check(StringMessage::TYPE, &text).is_err());
    let quality = encode(&StringMessage {
        data: r#"{"stamp_ns":1500000000,"markers":3}"#.into(),
    });
    assert_eq!(
        check(StringMessage::TYPE, &quality).unwrap(),
        Time::from_nanoseconds(1_500_000_000)
    );
}

#[test]
fn stamps_keep_nanoseconds() {
    let t = Time::from_seconds(12.345_678_901);
    assert_eq!((t.sec, t.nanosec), (12, 345_678_901));
    assert!((t.seconds() - 12.345_678_901).abs() < 1e-9);
    assert_eq!(
        Time::from_seconds(0.999_999_999_9),
        Time { sec: 1, nanosec: 0 }
    );
}

/// The largest single allocation each test thread asks for, so a test can tell that a decoder
/// did not allocate what a damaged length field said.
mod largest_allocation {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static LARGEST: Cell<usize> = const { Cell::new(0) };
    }

    struct Tracking;

    unsafe impl GlobalAlloc for Tracking {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = LARGEST.try_with(|l| l.set(l.get().max(layout.size())));
            // SAFETY: the caller's contract is System's.
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: as above.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    #[global_allocator]
    static GLOBAL: Tracking = Tracking;

    /// The largest allocation `f` asked for on this thread, bytes.
    pub fn during(f: impl FnOnce()) -> usize {
        LARGEST.with(|l| l.set(0));
        f();
        LARGEST.with(|l| l.get())
    }
}

mod length_fields {
    use super::*;

    /// A frame id, encoding or data length that says more than the message holds (up to 4 GB)
    /// is an error, and nothing larger than the message is allocated.
    #[test]
    fn a_length_field_beyond_the_message_is_an_error_not_an_allocation() {
        let header = Header {
            stamp: Time::from_seconds(1.0),
            frame_id: "imu".into(),
        };
        let imu = encode(&Imu::level(header.clone()));
        let image = encode(&Image {
            header,
            height: 2,
            width: 2,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 2,
            data: vec![1, 2, 3, 4],
        });
        // Offsets of the length fields: the frame id (both), then the image's encoding.
        for (type_name, bytes, at) in [
            (Imu::TYPE, &imu, 12),
            (Image::TYPE, &image, 12),
            (Image::TYPE, &image, 28),
        ] {
            for length in [u32::MAX, 0x8000_0000, 1 << 24] {
                let mut b = bytes.clone();
                b[at..at + 4].copy_from_slice(&length.to_le_bytes());
                let mut result = None;
                let largest = largest_allocation::during(|| result = Some(check(type_name, &b)));
                assert!(
                    result.unwrap().is_err(),
                    "{type_name}: length {length:#x} read"
                );
                assert!(
                    largest < 4096,
                    "{type_name}: length {length:#x} at {at}: allocated {largest} bytes"
                );
            }
        }
    }
}

#[test]
fn a_twist_has_the_ros2_cdr_layout_and_round_trips() {
    let twist = TwistStamped {
        header: header("base_link"),
        twist: Twist {
            linear: Vector3 {
                x: 5.5,
                y: 0.0,
                z: -0.25,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.125,
            },
        },
    };
    let bytes = encode(&twist);
    // Encapsulation 4, stamp 8, string length 4 + "base_link\0" 10 = 26; the doubles start at
    // the payload's next multiple of 8 (offset 24 of the payload, 28 of the bytes).
    assert_eq!(bytes.len(), 4 + 24 + 6 * 8);
    assert_eq!(f64::from_le_bytes(bytes[28..36].try_into().unwrap()), 5.5);
    assert_eq!(decode::<TwistStamped>(&bytes).unwrap(), twist);
    assert_eq!(
        check(TwistStamped::TYPE, &bytes).unwrap(),
        twist.header.stamp
    );
    assert!(
        definition(TwistStamped::TYPE)
            .unwrap()
            .contains("MSG: geometry_msgs/Twist")
    );
}
