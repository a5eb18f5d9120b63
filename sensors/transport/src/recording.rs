//! Recording to MCAP with the ROS 2 schemas (`ros2msg` schema encoding, `cdr` message encoding),
//! the layout rosbag2 and Foxglove read. A recording is written to `<file>.partial` and renamed
//! when it is finished, so a run that fails leaves no half-written file under the real name.
//! Chunks are closed at least every [`FLUSH_INTERVAL`] of wall time, so a writer killed mid-run
//! (SIGKILL, power cut of the process) leaves a `.partial` readable up to its last complete chunk,
//! and [`salvage`] turns it into a finished recording.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::messages::{Encoded, RosMessage, Time, definition, encode};

pub mod background;

/// Longest record a reader of a recording accepts, bytes (chosen: a record is at most a chunk or
/// a 1280×480 stereo pair, a few MB; a damaged length field that says 8 EB must be an error, not
/// an allocation).
pub const MAX_RECORD_BYTES: usize = 256 << 20;

/// A reader of a recording's messages, as every command reads one: records longer than
/// [`MAX_RECORD_BYTES`] (compressed or not) are errors, and so is a chunk whose CRC does not
/// match, before any of its messages is read; so is a record the mcap crate cannot parse
/// without panicking ([`Messages`]).
pub fn message_reader<R: std::io::Read>(source: R) -> Messages<R> {
    let options = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_prevalidate_chunk_crcs(true);
    Messages {
        inner: mcap::io::MessageReader::new_with_options(source, options),
        done: false,
    }
}

/// A recording's messages, in file order. The mcap crate (0.26) panics on some malformed
/// records (an attachment too short for its CRC slices its body backwards); such a panic is
/// caught and becomes the error that ends the stream, and it prints nothing.
pub struct Messages<R> {
    inner: mcap::io::MessageReader<R>,
    done: bool,
}

impl<R> std::fmt::Debug for Messages<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Messages")
            .field("done", &self.done)
            .finish()
    }
}

/// Why a recording stopped reading.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// An error the mcap crate reported.
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    /// A record the mcap crate panicked on.
    #[error("a malformed record ({0})")]
    Malformed(String),
}

impl<R: std::io::Read> Iterator for Messages<R> {
    type Item = Result<mcap::Message<'static>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match quietly(|| self.inner.next()) {
            Ok(item) => {
                self.done = item.as_ref().is_none_or(|r| r.is_err());
                item.map(|r| r.map_err(ReadError::from))
            }
            Err(why) => {
                self.done = true;
                Some(Err(ReadError::Malformed(why)))
            }
        }
    }
}

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, a call into a parser that may panic on malformed input; a panic is caught and
/// returned as its message, without the panic hook printing it (the hook is chained: panics
/// elsewhere, and on other threads, print as before).
pub fn quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info);
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(false));
    result.map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "the reader panicked".into())
    })
}

/// The recording's summary section (channels, statistics), if it has one and it reads: a
/// truncated file has none. Records longer than [`MAX_RECORD_BYTES`], or than the file, are
/// not read.
pub fn summary(path: &Path) -> Option<mcap::Summary> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek};
    let mut file = File::open(path).ok()?;
    let size = file.metadata().ok()?.len();
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(size)
            .with_record_length_limit(MAX_RECORD_BYTES),
    );
    quietly(move || {
        while let Some(event) = reader.next_event() {
            match event.ok()? {
                SummaryReadEvent::ReadRequest(need) => {
                    let n = file.read(reader.insert(need)).ok()?;
                    reader.notify_read(n);
                }
                SummaryReadEvent::SeekRequest(to) => {
                    let at = file.seek(to).ok()?;
                    reader.notify_seeked(at);
                }
            }
        }
        reader.finish()
    })
    .ok()
    .flatten()
}

/// Longest a written message waits in an open chunk before the chunk is closed and handed to
/// the operating system (chosen: what a killed writer may lose; a chunk a second costs little of
/// zstd's gain, since a second of sensor data is tens of kB to MBs).
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// What can go wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A file (the recording, or the input of [`salvage`]) failed at `path`; `message` says why.
    #[error("{}: cannot write: {message}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why it failed.
        message: String,
    },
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
    /// When the open chunk was last closed.
    flushed: Instant,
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
    /// No compression.
    #[default]
    None,
    /// LZ4.
    Lz4,
    /// Zstandard at level 1: the fastest level, most of the size gain.
    Zstd,
}

impl Recorder {
    /// An uncompressed recording.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Self::create_with(path, Compression::None)
    }

    /// A recording with chunk compression `compression`, written at `<path>.partial` and renamed
    /// to `path` when finished.
    pub fn create_with(path: &Path, compression: Compression) -> Result<Self, RecordError> {
        let partial = PathBuf::from(format!("{}.partial", path.display()));
        Self::create_via(path, partial, compression)
    }

    /// A recording written at `partial` and renamed to `path` when finished.
    fn create_via(
        path: &Path,
        partial: PathBuf,
        compression: Compression,
    ) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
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
            flushed: Instant::now(),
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
            .map_err(|e| self.err(e))?;
        if self.flushed.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and hands everything written so far to the operating system, so a
    /// process killed from now on leaves it readable.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.flushed = Instant::now();
        self.writer.flush().map_err(|e| self.err(e))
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
    /// A recording dropped before [`Recorder::finish`] (an error on the way: a full disk, a
    /// failed run) leaves nothing under its real name; its `.partial` is removed if it holds no
    /// message, else kept for [`salvage`] (what was already written is not lost) and said.
    fn drop(&mut self) {
        if self.finished {
            return;
        }
        if self.sequence == 0 {
            let _ = std::fs::remove_file(&self.partial);
            return;
        }
        let _ = self.writer.flush();
        eprintln!(
            "recording: {} not finished; kept {} ({} messages written, readable up to its last \
             complete chunk): `bumpstop recover {}` salvages it",
            self.path.display(),
            self.partial.display(),
            self.sequence,
            self.partial.display()
        );
    }
}

/// What [`salvage`] kept of a damaged or unfinished recording.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Salvaged {
    /// Messages copied into the output.
    pub messages: u64,
    /// Channels in the output.
    pub channels: usize,
    /// Bytes of the input read before it stopped, and its length.
    pub read_bytes: u64,
    /// Length of the input (bytes).
    pub input_bytes: u64,
    /// Why reading stopped before a proper end, if it did (a cut chunk, a CRC mismatch, …).
    pub stopped: Option<String>,
}

/// Copies every message of `input` that lies in a complete, CRC-checked chunk (or outside
/// chunks) into a finished recording at `output` (written as `output.salvaging`, renamed when
/// done; the input is only read), keeping its schemas, channels, stamps and chunk compression; reading stops at the
/// first record that is cut or damaged. An input without a single salvageable message is an
/// error, and so is an `output` that exists.
pub fn salvage(
    input: &Path,
    output: &Path,
    compression: Compression,
) -> Result<Salvaged, RecordError> {
    let err = |path: &Path, e: &dyn std::fmt::Display| RecordError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    if output.exists() {
        return Err(err(output, &"exists; salvage writes a new file"));
    }
    let file = File::open(input).map_err(|e| err(input, &e))?;
    let input_bytes = file.metadata().map_err(|e| err(input, &e))?.len();
    let counted = Counted {
        inner: std::io::BufReader::new(file),
        read: 0,
    };
    let options = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_prevalidate_chunk_crcs(true)
        .with_skip_end_magic(true);
    let mut reader = Messages {
        inner: mcap::io::MessageReader::new_with_options(counted, options),
        done: false,
    };
    // Not `<output>.partial`: that is the input when a killed writer's file is salvaged under
    // the name it was meant to have.
    let temporary = PathBuf::from(format!("{}.salvaging", output.display()));
    if temporary == input {
        return Err(err(
            input,
            &"is the salvage's own temporary file; rename it first",
        ));
    }
    let mut recorder = Recorder::create_via(output, temporary, compression)?;
    let mut ids = Renumbering::default();
    let mut messages = 0u64;
    let mut stopped = None;
    for message in reader.by_ref() {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                stopped = Some(e.to_string());
                break;
            }
        };
        let id = ids.output_channel(&mut recorder, &message.channel)?;
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: message.sequence,
            log_time: message.log_time,
            publish_time: message.publish_time,
        };
        recorder
            .writer
            .write_to_known_channel(&header, &message.data)
            .map_err(|e| recorder.err(e))?;
        messages += 1;
        recorder.sequence = recorder.sequence.saturating_add(1);
    }
    let read_bytes = reader.inner.into_inner().read;
    if messages == 0 {
        recorder.sequence = 0; // nothing worth keeping: the drop removes the partial output
        return Err(err(
            input,
            &format!(
                "no complete message to salvage{}",
                stopped.map(|s| format!(" ({s})")).unwrap_or_default()
            ),
        ));
    }
    recorder.finish()?;
    Ok(Salvaged {
        messages,
        channels: ids.channels.len(),
        read_bytes,
        input_bytes,
        stopped,
    })
}

/// The output's schema and channel ids for the input's, added to the output the first time
/// each is met.
#[derive(Default)]
struct Renumbering {
    channels: BTreeMap<u16, u16>,
    schemas: BTreeMap<u16, u16>,
}

impl Renumbering {
    /// The output's id of `channel`, adding it (and its schema) to `recorder` when new.
    fn output_channel(
        &mut self,
        recorder: &mut Recorder,
        channel: &mcap::Channel<'_>,
    ) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(&channel.id) {
            return Ok(id);
        }
        let schema = match &channel.schema {
            None => 0,
            Some(s) => match self.schemas.get(&s.id) {
                Some(&id) => id,
                None => {
                    let id = recorder
                        .writer
                        .add_schema(&s.name, &s.encoding, &s.data)
                        .map_err(|e| recorder.err(e))?;
                    self.schemas.insert(s.id, id);
                    id
                }
            },
        };
        let id = recorder
            .writer
            .add_channel(
                schema,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .map_err(|e| recorder.err(e))?;
        self.channels.insert(channel.id, id);
        Ok(id)
    }
}

/// A reader that counts the bytes it gave.
struct Counted<R> {
    inner: R,
    read: u64,
}

impl<R: std::io::Read> std::io::Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read += n as u64;
        Ok(n)
    }
}

#[cfg(test)]
mod tests;
