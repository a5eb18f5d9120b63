use super::*;
use crate::messages::{Header, Imu, decode};

#[test]
fn messages_come_back_with_their_schema_topic_and_stamp() {
    let dir = std::env::temp_dir().join(format!("bumpstop-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("imu.mcap");
    let mut r = Recorder::create(&path).unwrap();
    assert!(
        !path.exists(),
        "nothing under the real name while recording"
    );
    for k in 0..10 {
        let (stamp, imu) = imu_at(k);
        r.write("bumpstop/imu/data", stamp, &imu).unwrap();
    }
    assert_eq!(r.finish().unwrap(), 10);
    let bytes = std::fs::read(&path).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(messages.len(), 10);
    let m = &messages[3];
    assert_eq!(m.channel.topic, "bumpstop/imu/data");
    assert_eq!(m.channel.message_encoding, "cdr");
    let schema = m.channel.schema.as_ref().unwrap();
    assert_eq!(
        (schema.name.as_str(), schema.encoding.as_str()),
        ("sensor_msgs/msg/Imu", "ros2msg")
    );
    assert!(
        std::str::from_utf8(&schema.data)
            .unwrap()
            .contains("MSG: geometry_msgs/Vector3")
    );
    assert_eq!(m.log_time, 7_500_000);
    let imu: Imu = decode(&m.data).unwrap();
    assert_eq!(imu.linear_acceleration.z, 12.81);
}

/// The k-th of a run of IMU messages at 400 Hz, its acceleration 9.81 + k.
fn imu_at(k: usize) -> (Time, Imu) {
    let stamp = Time::from_seconds(k as f64 * 0.0025);
    let imu = Imu {
        header: Header {
            stamp,
            frame_id: "imu".into(),
        },
        orientation: Default::default(),
        orientation_covariance: [0.0; 9],
        angular_velocity: Default::default(),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: crate::messages::Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.81 + k as f64,
        },
        linear_acceleration_covariance: [0.0; 9],
    };
    (stamp, imu)
}

/// Where the first record with opcode `op` starts in an MCAP file's bytes.
fn record_at(bytes: &[u8], op: u8) -> usize {
    let mut at = 8; // past the magic
    while bytes[at] != op {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        at += 9 + len as usize;
    }
    at
}

/// A damaged recording is an error to its reader, not a crash: a chunk whose length field
/// says 4 EB (the mcap crate's reader would allocate what it says and abort), and a chunk
/// with one byte changed (its CRC no longer matches).
#[test]
fn an_attachment_too_short_for_its_crc_is_an_error_not_a_panic() {
    // libFuzzer's input: the magic, then an attachment (op 0x09) of 38 bytes whose header
    // leaves no room for the CRC; the mcap crate slices its body from 35 to 34.
    let bytes = include_bytes!("../../../../bench/tests/data/fuzz-mcap-short-attachment.mcap");
    assert_eq!((bytes.len(), bytes[8]), (58, 0x09));
    let items: Vec<_> = message_reader(&bytes[..]).collect();
    assert_eq!(items.len(), 1, "one error, then the end");
    let e = items[0].as_ref().unwrap_err().to_string();
    assert!(e.contains("malformed record"), "{e}");
    assert!(quietly(|| 1).is_ok());
}

#[test]
fn a_damaged_recording_is_an_error_not_an_allocation() {
    let dir = std::env::temp_dir().join(format!("bumpstop-damaged-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("imu.mcap");
    let mut r = Recorder::create(&path).unwrap();
    for k in 0..50 {
        let (stamp, imu) = imu_at(k);
        r.write("bumpstop/imu/data", stamp, &imu).unwrap();
    }
    r.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let read = |b: &[u8]| -> (usize, Option<String>) {
        let mut n = 0;
        for m in message_reader(b) {
            match m {
                Ok(_) => n += 1,
                Err(e) => return (n, Some(e.to_string())),
            }
        }
        (n, None)
    };
    assert_eq!(read(&bytes), (50, None));
    let chunk = record_at(&bytes, 0x06);
    let mut long = bytes.clone();
    long[chunk + 1..chunk + 9].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let (n, error) = read(&long);
    assert_eq!(n, 0);
    assert!(error.is_some(), "a 4 EB chunk read without an error");
    let mut flipped = bytes.clone();
    let last =
        chunk + 9 + u64::from_le_bytes(bytes[chunk + 1..chunk + 9].try_into().unwrap()) as usize;
    flipped[last - 10] ^= 0x40;
    let (_, error) = read(&flipped);
    assert!(
        error.is_some_and(|e| e.to_lowercase().contains("crc")),
        "a changed byte read as data"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A writer killed mid-run (nothing dropped, nothing finished) leaves its `.partial` readable
/// up to its last closed chunk; `salvage` keeps exactly those messages, and a cut or damaged
/// tail stops it there; a finished recording comes through whole.
#[test]
fn a_killed_recording_is_salvaged_up_to_its_last_complete_chunk() {
    let dir = std::env::temp_dir().join(format!("bumpstop-salvage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("imu.mcap");
    let partial = dir.join("imu.mcap.partial");
    let mut r = Recorder::create_with(&path, Compression::Zstd).unwrap();
    for k in 0..40 {
        let (stamp, imu) = imu_at(k);
        r.write("bumpstop/imu/data", stamp, &imu).unwrap();
        if k == 29 {
            r.flush().unwrap();
        }
    }
    std::mem::forget(r); // killed: the last 10 messages never left the process
    let salvaged = |input: &Path, out: &str| {
        let output = dir.join(out);
        let kept = salvage(input, &output, Compression::None);
        let stamps: Vec<u64> = kept.as_ref().map_or(Vec::new(), |_| {
            let bytes = std::fs::read(&output).unwrap();
            mcap::MessageStream::new(&bytes)
                .unwrap()
                .map(|m| m.unwrap().log_time)
                .collect()
        });
        (kept, stamps)
    };
    let (kept, stamps) = salvaged(&partial, "a.mcap");
    let kept = kept.unwrap();
    assert_eq!((kept.messages, kept.channels), (30, 1));
    assert!(kept.stopped.is_some(), "an unfinished file read as whole");
    let expected: Vec<u64> = (0..30).map(|k| imu_at(k).0.nanoseconds()).collect();
    assert_eq!(stamps, expected);
    // Cut inside the one chunk: nothing to salvage, said as an error, no output left.
    let bytes = std::fs::read(&partial).unwrap();
    let chunk = record_at(&bytes, 0x06);
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..chunk + 40]).unwrap();
    let (kept, _) = salvaged(&cut, "b.mcap");
    assert!(kept.is_err_and(|e| e.to_string().contains("no complete message")));
    assert!(!dir.join("b.mcap").exists() && !dir.join("b.mcap.salvaging").exists());
    // Salvaged under the name the writer meant: the input is read, never overwritten.
    let (kept, stamps) = salvaged(&partial, "imu.mcap");
    assert_eq!((kept.unwrap().messages, stamps.len()), (30, 30));
    assert!(partial.exists());
    std::fs::remove_file(&path).unwrap();
    // A finished recording comes through whole; an existing output is refused.
    let mut r = Recorder::create(&path).unwrap();
    for k in 0..40 {
        let (stamp, imu) = imu_at(k);
        r.write("bumpstop/imu/data", stamp, &imu).unwrap();
    }
    r.finish().unwrap();
    let (kept, stamps) = salvaged(&path, "c.mcap");
    assert_eq!((kept.unwrap().stopped, stamps.len()), (None, 40));
    assert!(salvage(&path, &dir.join("c.mcap"), Compression::None).is_err());
    std::fs::remove_dir_all(&dir).ok();
}
