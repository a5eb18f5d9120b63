//! Recording to MCAP with the ROS 2 schemas (`ros2msg` schema encoding, `cdr` message encoding),
//! the layout rosbag2 and Foxglove read. A recording is written to `<file>.partial` and renamed
//! when it is finished, so a run that fails leaves no half-written file under the real name.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::messages::{Encoded, RosMessage, Time, definition, encode};

/// Longest record a reader of a recording accepts, bytes (chosen: a record is at most a chunk or
/// a 1280×480 stereo pair, a few MB; a damaged length field that says 8 EB must be an error, not
/// an allocation).
pub const MAX_RECORD_BYTES: usize = 256 << 20;

/// A reader of a recording's messages, as every command reads one: records longer than
/// [`MAX_RECORD_BYTES`] (compressed or not) are errors, and so is a chunk whose CRC does not
/// match, before any of its messages is read.
pub fn message_reader<R: std::io::Read>(source: R) -> mcap::io::MessageReader<R> {
    let options = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_prevalidate_chunk_crcs(true);
    mcap::io::MessageReader::new_with_options(source, options)
}

/// What can go wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: cannot write: {message}", path.display())]
    Write { path: PathBuf, message: String },
}

/// An MCAP file being written.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    partial: PathBuf,
    path: PathBuf,
    schemas: BTreeMap<String, u16>,
    /// Channel id and message type per topic.
    channels: BTreeMap<String, (u16, String)>,
    sequence: u32,
    finished: bool,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("channels", &self.channels)
            .finish()
    }
}

/// Chunk compression of a recording (Foxglove and rosbag2 read all three).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    #[default]
    None,
    Lz4,
    /// Zstandard at level 1: the fastest level, most of the size gain.
    Zstd,
}

impl Recorder {
    /// An uncompressed recording.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Self::create_with(path, Compression::None)
    }

    pub fn create_with(path: &Path, compression: Compression) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let partial = PathBuf::from(format!("{}.partial", path.display()));
        let file = File::create(&partial).map_err(|e| err(&e))?;
        let options = match compression {
            Compression::None => mcap::WriteOptions::new().compression(None),
            Compression::Lz4 => mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)),
            Compression::Zstd => mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Zstd))
                .compression_level(1),
        };
        let writer = options.create(BufWriter::new(file)).map_err(|e| err(&e))?;
        Ok(Self {
            writer,
            partial,
            path: path.to_path_buf(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequence: 0,
            finished: false,
        })
    }

    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Writes `message` on `topic`, logged at its sensor stamp.
    pub fn write<T: RosMessage>(
        &mut self,
        topic: &str,
        stamp: Time,
        message: &T,
    ) -> Result<(), RecordError> {
        self.write_raw(topic, T::TYPE, stamp, &encode(message))
    }

    /// Writes an already encoded message.
    pub fn write_encoded(&mut self, message: &Encoded) -> Result<(), RecordError> {
        self.write_raw(
            &message.topic,
            &message.type_name,
            message.stamp,
            &message.bytes,
        )
    }

    /// Writes CDR `bytes` of type `type_name` (one of [`crate::messages::TYPES`]) on `topic`,
    /// logged at `stamp`.
    pub fn write_raw(
        &mut self,
        topic: &str,
        type_name: &str,
        stamp: Time,
        bytes: &[u8],
    ) -> Result<(), RecordError> {
        let schema = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let Some(definition) = definition(type_name) else {
                    return Err(self.err(format!("{topic}: no schema for type {type_name:?}")));
                };
                let id = self
                    .writer
                    .add_schema(type_name, "ros2msg", definition.as_bytes())
                    .map_err(|e| self.err(e))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        let channel = match self.channels.get(topic) {
            Some(&(id, ref t)) if t == type_name => id,
            Some((_, t)) => {
                return Err(self.err(format!(
                    "{topic}: carries {t}, cannot also record {type_name} on it"
                )));
            }
            None => {
                let id = self
                    .writer
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(|e| self.err(e))?;
                self.channels
                    .insert(topic.to_string(), (id, type_name.to_string()));
                id
            }
        };
        let ns = stamp.nanoseconds();
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.writer
            .write_to_known_channel(&header, bytes)
            .map_err(|e| self.err(e))
    }

    /// Finishes the file and moves it to its real name; returns the number of messages.
    pub fn finish(mut self) -> Result<u32, RecordError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        std::fs::rename(&self.partial, &self.path).map_err(|e| self.err(e))?;
        self.finished = true;
        Ok(self.sequence)
    }

    /// Messages written so far.
    pub fn messages(&self) -> u32 {
        self.sequence
    }
}

impl Drop for Recorder {
    /// A recording dropped before [`Recorder::finish`] (an error on the way) leaves nothing.
    fn drop(&mut self) {
        if !self.finished {
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}

#[cfg(test)]
mod tests {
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
    /// says 4 EB (the mcap crate's reader tried to allocate what it said and aborted), and a
    /// chunk with one byte changed (its CRC no longer matches).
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
        let last = chunk
            + 9
            + u64::from_le_bytes(bytes[chunk + 1..chunk + 9].try_into().unwrap()) as usize;
        flipped[last - 10] ^= 0x40;
        let (_, error) = read(&flipped);
        assert!(
            error.is_some_and(|e| e.to_lowercase().contains("crc")),
            "a changed byte read as data"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
