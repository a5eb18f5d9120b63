//! A recording written on a thread of its own: the run hands each message over and goes on
//! while the chunks are compressed and written; the order is kept and nothing is dropped (a full
//! queue makes the run wait).

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use super::{RecordError, Recorder};
use crate::messages::Encoded;

/// Messages waiting for the writer at most (about a third of a second of rendered stereo at
/// 90 Hz): beyond, the run waits for it.
pub const QUEUE: usize = 64;

/// A [`Recorder`] on its own thread.
#[derive(Debug)]
pub struct BackgroundRecorder {
    path: std::path::PathBuf,
    queue: Option<SyncSender<Encoded>>,
    writer: Option<JoinHandle<Result<Recorder, RecordError>>>,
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
        })
    }

    /// Hands `message` to the writer, waiting while its queue is full; the writer's error, once
    /// it has failed.
    pub fn write_encoded(&mut self, message: &Encoded) -> Result<(), RecordError> {
        let sent = match &self.queue {
            Some(q) => q.send(message.clone()).is_ok(),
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
    /// A recording not finished: the writer stops, and the unfinished file is left as
    /// [`Recorder`] leaves one.
    fn drop(&mut self) {
        self.queue = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

fn write_all(mut recorder: Recorder, messages: Receiver<Encoded>) -> Result<Recorder, RecordError> {
    for m in messages {
        recorder.write_encoded(&m)?;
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
        for _ in 0..(QUEUE + 2) {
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
