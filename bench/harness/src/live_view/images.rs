//! The eyes' frames, JPEG-compressed (OpenCV's libjpeg-turbo) on a thread of their own: the run
//! hands a frame over without waiting, and a frame that finds the thread still busy with the
//! last ones is dropped and counted.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use bumpstop_models::Eye;
use bumpstop_transport::messages::{Image, decode};
use foxglove::messages::{CompressedImage, Timestamp};

use super::channels::{self, Channels};

/// Frames waiting for the encoder at most; more are dropped.
const QUEUE: usize = 4;

/// JPEG quality (1–100).
const QUALITY: i32 = 80;

/// One eye's frame as the bus carries it.
struct Frame {
    eye: Eye,
    stamp_ns: u64,
    cdr: Vec<u8>,
}

/// Counts of frames handed over, sent and dropped.
#[derive(Debug, Default)]
pub struct FrameCounts {
    /// Frames JPEG-compressed and logged.
    pub sent: AtomicU64,
    /// Frames dropped: the encoder was behind.
    pub dropped: AtomicU64,
    /// Frames that could not be shown (an encoding the view does not convert), each skipped.
    pub unshown: AtomicU64,
}

/// The encoder thread and its queue.
#[derive(Debug)]
pub struct Encoder {
    queue: Option<SyncSender<Frame>>,
    thread: Option<JoinHandle<()>>,
    /// What it did so far.
    pub counts: Arc<FrameCounts>,
}

impl Encoder {
    /// The encoder, logging onto `channels`.
    pub fn start(channels: Arc<Channels>) -> std::io::Result<Self> {
        let (queue, frames) = sync_channel(QUEUE);
        let counts = Arc::new(FrameCounts::default());
        let c = counts.clone();
        let thread = std::thread::Builder::new()
            .name("live-view-jpeg".into())
            .spawn(move || encode_all(frames, &channels, &c))?;
        Ok(Self {
            queue: Some(queue),
            thread: Some(thread),
            counts,
        })
    }

    /// Hands `eye`'s frame over (its CDR bytes); drops it when the encoder is behind.
    pub fn offer(&self, eye: Eye, stamp_ns: u64, cdr: &[u8]) {
        let Some(q) = &self.queue else { return };
        let frame = Frame {
            eye,
            stamp_ns,
            cdr: cdr.to_vec(),
        };
        if let Err(TrySendError::Full(_)) = q.try_send(frame) {
            self.counts.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Stops the thread once it has encoded what is queued.
    pub fn stop(&mut self) {
        self.queue.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        self.stop();
    }
}

fn encode_all(frames: Receiver<Frame>, channels: &Channels, counts: &FrameCounts) {
    let mut jpeg = Vec::new();
    for f in frames {
        let spec = match f.eye {
            Eye::Left => channels::LEFT_IMAGE,
            Eye::Right => channels::RIGHT_IMAGE,
        };
        match compress(&f.cdr, &mut jpeg) {
            Some(frame_id) => {
                let msg = CompressedImage {
                    timestamp: Some(Timestamp::new(
                        (f.stamp_ns / 1_000_000_000) as u32,
                        (f.stamp_ns % 1_000_000_000) as u32,
                    )),
                    frame_id,
                    data: foxglove::bytes::Bytes::copy_from_slice(&jpeg),
                    format: "jpeg".into(),
                };
                channels.log_message(spec, f.stamp_ns, &msg);
                counts.sent.fetch_add(1, Ordering::Relaxed);
            }
            None => {
                counts.unshown.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// A `sensor_msgs/Image` (CDR) as JPEG into `out` (OpenCV's libjpeg); its frame id, or none for
/// an image the view cannot convert (packed rgb8, bgr8 and mono8 are shown).
fn compress(cdr: &[u8], out: &mut Vec<u8>) -> Option<String> {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    let mut image: Image = decode(cdr).ok()?;
    image.check_size().ok()?;
    let (w, h) = (image.width as i32, image.height as i32);
    let channels = match image.encoding.as_str() {
        "rgb8" if image.step == 3 * image.width => {
            // OpenCV writes BGR.
            image.data.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
            3
        }
        "bgr8" if image.step == 3 * image.width => 3,
        "mono8" if image.step == image.width => 1,
        _ => return None,
    };
    let flat = Mat::new_rows_cols_with_data(h, w * channels, &image.data).ok()?;
    let pixels = flat.reshape(channels, h).ok()?;
    let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, QUALITY]);
    let mut jpeg = Vector::<u8>::new();
    if !opencv::imgcodecs::imencode(".jpg", &pixels, &mut jpeg, &params).ok()? {
        return None;
    }
    out.clear();
    out.extend_from_slice(jpeg.as_slice());
    Some(image.header.frame_id)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_transport::messages::{Header, Time, encode};

    #[test]
    fn a_bgr_frame_becomes_a_jpeg_of_its_size_and_colours() {
        let (w, h) = (64_u32, 48_u32);
        // A blue left half, a red right half, in bgr8.
        let mut data = Vec::new();
        for _ in 0..h {
            for x in 0..w {
                data.extend_from_slice(if x < w / 2 {
                    &[255, 0, 0]
                } else {
                    &[0, 0, 255]
                });
            }
        }
        let image = Image {
            header: Header {
                stamp: Time::from_nanoseconds(5),
                frame_id: "left_camera".into(),
            },
            height: h,
            width: w,
            encoding: "bgr8".into(),
            is_bigendian: 0,
            step: 3 * w,
            data,
        };
        let mut jpeg = Vec::new();
        let frame_id = compress(&encode(&image), &mut jpeg).expect("bgr8 is shown");
        assert_eq!(frame_id, "left_camera");
        let back = image::load_from_memory(&jpeg).expect("a JPEG").to_rgb8();
        assert_eq!((back.width(), back.height()), (w, h));
        let left = back.get_pixel(8, 24).0;
        let right = back.get_pixel(56, 24).0;
        assert!(left[2] > 200 && left[0] < 50, "blue on the left: {left:?}");
        assert!(
            right[0] > 200 && right[2] < 50,
            "red on the right: {right:?}"
        );
    }

    #[test]
    fn an_encoding_the_view_cannot_convert_is_not_shown() {
        let image = Image {
            header: Header::default(),
            height: 2,
            width: 2,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: 4,
            data: vec![0; 8],
        };
        assert!(compress(&encode(&image), &mut Vec::new()).is_none());
    }
}
