//! A recording written on a thread of its own: the run hands each message over and goes on
//! while the chunks are compressed and written; the order is kept and nothing is dropped (a full
//! queue makes the run wait). Messages cross to the writer in batches: one hand-over per
//! message cost the run a wake-up of the writer's thread each time, more than encoding it.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use super::{RecordError, Recorder};
use crate::messages::Encoded;

/// Batches waiting for the writer at most: beyond, the run waits for it.
pub const QUEUE: usize = 8;

/// A batch is handed over once it holds this many messages (a seventh of a second of a
/// projected drive's traffic)…
pub const BATCH_MESSAGES: usize = 256;

/// …or this many bytes (a few rendered images), whichever comes first. The queue holds at most
/// `QUEUE` such batches: about a third of a second of rendered stereo at 90 Hz.
pub const BATCH_BYTES: usize = 1 << 20;

/// A [`Recorder`] on its own thread.
#[derive(Debug)]
pub struct BackgroundRecorder {
    path: std::path::PathBuf,
    queue: Option<SyncSender<Vec<Encoded>>>,
    writer: Option<JoinHandle<Result<Recorder, RecordError>>>,
    batch: Vec<Encoded>,
    batch_bytes: usize,
}

impl BackgroundRecorder {
    /// Moves `recorder` onto a thread of its own.
    pub fn start(recorder: Recorder) -> Result<Self, RecordError> {
        let (queue, messages) = sync_channel(QUEUE);
        let path = recorder.path.clone();
        let thread_path = path.clone();
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(recorder, messages))
            .map_err(|e| RecordError::Write {
                path: thread_path,
                message: format!("cannot start the writer's thread: {e}"),
            })?;
        Ok(Self {
            path,
            queue: Some(queue),
            writer: Some(writer),
            batch: Vec::with_capacity(BATCH_MESSAGES),
            batch_bytes: 0,
        })
    }

    /// Adds `message` to the batch, and hands a full batch to the writer, waiting while its
    /// queue is full; the writer's error, once it has failed.
    pub fn write_encoded(&mut self, message: &Encoded) -> Result<(), RecordError> {
        self.batch_bytes += message.bytes.len();
        self.batch.push(message.clone());
        if self.batch.len() >= BATCH_MESSAGES || self.batch_bytes >= BATCH_BYTES {
            self.hand_over()?;
        }
        Ok(())
    }

    fn hand_over(&mut self) -> Result<(), RecordError> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH_MESSAGES));
        self.batch_bytes = 0;
        let sent = match &self.queue {
            Some(q) => q.send(batch).is_ok(),
            None => false,
        };
        if sent {
            return Ok(());
        }
        // The writer stopped: it failed, and says why.
        self.queue = None;
        match self.join() {
            Err(e) => Err(e),
            Ok(_) => Err(RecordError::Write {
                path: self.path.clone(),
                message: "the writer stopped".into(),
            }),
        }
    }

    /// Waits for the writer to write what is queued, then finishes the file; the number of
    /// messages written.
    pub fn finish(mut self) -> Result<u32, RecordError> {
        if !self.batch.is_empty() {
            self.hand_over()?;
        }
        self.queue = None;
        self.join()?.finish()
    }

    fn join(&mut self) -> Result<Recorder, RecordError> {
        let failed = |message: &str| RecordError::Write {
            path: self.path.clone(),
            message: message.into(),
        };
        let writer = self
            .writer
            .take()
            .ok_or_else(|| failed("the writer has stopped"))?;
        writer
            .join()
            .unwrap_or_else(|_| Err(failed("the writer's thread panicked")))
    }
}

impl Drop for BackgroundRecorder {
    /// A recording not finished: the writer writes the batch not yet handed over and stops,
    /// and the unfinished file is left as [`Recorder`] leaves one.
    fn drop(&mut self) {
        if !self.batch.is_empty()
            && let Some(q) = &self.queue
        {
            let _ = q.send(std::mem::take(&mut self.batch));
        }
        self.queue = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

fn write_all(
    mut recorder: Recorder,
    batches: Receiver<Vec<Encoded>>,
) -> Result<Recorder, RecordError> {
    for batch in batches {
        for m in &batch {
            recorder.write_encoded(m)?;
        }
    }
    Ok(recorder)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{Header, Imu, Time};

    #[test]
    fn a_background_recording_holds_every_message_in_order() {
        let dir = std::env::temp_dir().join(format!("bumpstop-background-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut r = BackgroundRecorder::start(Recorder::create(&path).unwrap()).unwrap();
        for k in 0..1000_u64 {
            let stamp = Time::from_nanoseconds(k * 2_500_000);
            let imu = Imu::level(Header {
                stamp,
                frame_id: "imu".into(),
            });
            r.write_encoded(&Encoded::new("t/imu/data", stamp, &imu))
                .unwrap();
        }
        assert_eq!(r.finish().unwrap(), 1000);
        let bytes = std::fs::read(&path).unwrap();
        let times: Vec<u64> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap().log_time)
            .collect();
        assert_eq!(times, (0..1000).map(|k| k * 2_500_000).collect::<Vec<_>>());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn large_and_small_messages_keep_their_order() {
        let dir =
            std::env::temp_dir().join(format!("bumpstop-background-l-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut r = BackgroundRecorder::start(Recorder::create(&path).unwrap()).unwrap();
        let mut sizes = Vec::new();
        for k in 0..40_u64 {
            let stamp = Time::from_nanoseconds(k * 1_000_000);
            let imu = Imu::level(Header {
                stamp,
                frame_id: "imu".into(),
            });
            let mut m = Encoded::new("t/imu/data", stamp, &imu);
            if k % 3 == 0 {
                // An image's worth: a batch fills by its bytes after a few of these.
                m.bytes.resize(400_000, k as u8);
            }
            sizes.push(m.bytes.len());
            r.write_encoded(&m).unwrap();
        }
        assert_eq!(r.finish().unwrap(), 40);
        let bytes = std::fs::read(&path).unwrap();
        let read: Vec<(u64, usize)> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.log_time, m.data.len())
            })
            .collect();
        let expected: Vec<(u64, usize)> = (0..40).map(|k| k * 1_000_000).zip(sizes).collect();
        assert_eq!(read, expected);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_recording_dropped_unfinished_keeps_its_last_batch() {
        let dir =
            std::env::temp_dir().join(format!("bumpstop-background-d-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut r = BackgroundRecorder::start(Recorder::create(&path).unwrap()).unwrap();
        // Fewer than a batch: none was handed over before the drop.
        for k in 0..10_u64 {
            let stamp = Time::from_nanoseconds(k * 2_500_000);
            let imu = Imu::level(Header {
                stamp,
                frame_id: "imu".into(),
            });
            r.write_encoded(&Encoded::new("t/imu/data", stamp, &imu))
                .unwrap();
        }
        drop(r);
        let partial = dir.join("run.mcap.partial");
        let salvaged = crate::recording::salvage(
            &partial,
            &dir.join("salvaged.mcap"),
            crate::recording::Compression::None,
        )
        .unwrap();
        assert_eq!(salvaged.messages, 10);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_writer_that_fails_says_why_on_the_next_message() {
        let dir =
            std::env::temp_dir().join(format!("bumpstop-background-f-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut r = BackgroundRecorder::start(Recorder::create(&path).unwrap()).unwrap();
        let imu = Imu::level(Header::default());
        // The same topic with two types: the writer refuses the second.
        r.write_encoded(&Encoded::new("t/x", Time::default(), &imu))
            .unwrap();
        let wrong = Encoded {
            type_name: "std_msgs/msg/String".into(),
            ..Encoded::new("t/x", Time::default(), &imu)
        };
        let mut failed = None;
        for _ in 0..((QUEUE + 2) * BATCH_MESSAGES) {
            if let Err(e) = r.write_encoded(&wrong) {
                failed = Some(e);
                break;
            }
        }
        let e = failed.expect("the writer's error comes back");
        assert!(e.to_string().contains("cannot also record"), "{e}");
        drop(r);
        assert!(!path.exists(), "nothing under the real name");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
