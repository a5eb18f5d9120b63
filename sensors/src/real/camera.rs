//! A real stereo camera through OpenCV's `VideoCapture`: a V4L2 device or a video file, read as
//! stereo pairs of BGR eyes.
//!
//! - **Side by side** (UVC stereo cameras, e.g. the paper's 1280×480): one frame holds the left
//!   eye in its left half and the right eye in its right half.
//! - **Two devices**: one capture per eye, grabbed back to back and paired by capture time; the
//!   pairing error (the time between the two grabs) is reported per pair.
//!
//! Stamps: for a file, its own time (`CAP_PROP_POS_MSEC`) after a stated start, so a video
//! written by `sim --video` plays back on the simulator's clock; for a device, the driver's
//! timestamp of the frame where it gives one, moved onto the host's wall clock (the clock the
//! serial IMU stamps with), else the wall clock when the frame was grabbed. OpenCV's V4L2
//! backend reports the buffer's timestamp as `CAP_PROP_POS_MSEC`; V4L2 stamps buffers on
//! `CLOCK_MONOTONIC` (UVC: when the frame's first bytes arrived), which OpenCV's tick count
//! reads too. A driver's stamp on another clock, or none, is told apart by not lying within
//! [`DEVICE_STAMP_MAX_AGE_NS`] before now.

use std::path::Path;

use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};

use bumpstop_transport::bus::wall_ns;

/// A device's frame stamp older than this at its grab is taken as not on the monotonic clock,
/// ns (a frame waits in the driver's queue for a few frame periods at most).
pub const DEVICE_STAMP_MAX_AGE_NS: u64 = 1_000_000_000;

/// A driver's frame stamp (`buffer_ms` on the monotonic clock, ms; 0 or less: none) on the wall
/// clock, given both clocks read together now; `None` where it is not a plausible monotonic
/// stamp (in the future, or older than [`DEVICE_STAMP_MAX_AGE_NS`]).
pub fn device_stamp_ns(buffer_ms: f64, monotonic_now_ns: u64, wall_now_ns: u64) -> Option<u64> {
    if !(buffer_ms.is_finite() && buffer_ms > 0.0) {
        return None;
    }
    let buffer_ns = (buffer_ms * 1e6).round() as u64;
    let age = monotonic_now_ns.checked_sub(buffer_ns)?;
    (age <= DEVICE_STAMP_MAX_AGE_NS).then(|| wall_now_ns.saturating_sub(age))
}

/// The monotonic clock now, ns, as OpenCV's tick count reads it (`CLOCK_MONOTONIC` on Linux).
fn monotonic_ns() -> Result<u64, opencv::Error> {
    let ticks = opencv::core::get_tick_count()? as f64;
    let per_s = opencv::core::get_tick_frequency()?;
    Ok((ticks / per_s * 1e9).round() as u64)
}

/// How the eyes arrive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// One frame holds both eyes, left half and right half.
    SideBySide,
    /// One device per eye, left first.
    TwoDevices,
}

/// What can go wrong opening, reading or writing a camera or video file.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The source cannot be opened.
    #[error("{source_name}: cannot open: {message}")]
    Open {
        /// The file or device (paths joined by `, ` for a device count error).
        source_name: String,
        /// Why it cannot be opened.
        message: String,
    },
    /// A frame that does not fit the settings (type or size).
    #[error("{source_name}: {message}")]
    Frame {
        /// The file or device the frame came from or went to.
        source_name: String,
        /// What is wrong with the frame.
        message: String,
    },
    /// An OpenCV call failed; the `String` names the file or device.
    #[error("{source_name}: {0}", source_name = .1)]
    OpenCv(opencv::Error, String),
}

/// One stereo pair: both eyes packed BGR, `width` × `height` each.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoFrame {
    /// Width of each eye (pixels).
    pub width: u32,
    /// Height of each eye (pixels).
    pub height: u32,
    /// Left eye, packed BGR, row-major (3 bytes per pixel).
    pub left: Vec<u8>,
    /// Right eye, packed BGR, row-major (3 bytes per pixel).
    pub right: Vec<u8>,
    /// Stamp of the pair (ns; see the module's stamps; two devices: midpoint of the two grabs).
    pub stamp_ns: u64,
    /// Between the two eyes' grabs (two devices only).
    pub pairing_error_ns: Option<u64>,
}

/// What the capture is asked for.
#[derive(Debug, Clone)]
pub struct CaptureSettings {
    /// How the eyes arrive.
    pub layout: Layout,
    /// Each eye's size, as the calibration states it.
    pub eye_width: u32,
    /// Each eye's height (pixels).
    pub eye_height: u32,
    /// Frames per second asked of a device.
    pub fps: f64,
    /// For a file: the stamp of its first frame, ns.
    pub start_ns: u64,
}

/// An open camera.
pub struct Capture {
    captures: Vec<(String, VideoCapture)>,
    settings: CaptureSettings,
    file: bool,
    frame: Mat,
    /// Device frames stamped by the driver, and by the host clock at the grab.
    pub driver_stamps: u64,
    /// Device frames stamped with the host's wall clock at the grab (no plausible driver stamp).
    pub grab_stamps: u64,
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field(
                "sources",
                &self.captures.iter().map(|(n, _)| n).collect::<Vec<_>>(),
            )
            .field("settings", &self.settings)
            .finish()
    }
}

impl Capture {
    /// Opens a video file.
    pub fn file(path: &Path, settings: CaptureSettings) -> Result<Self, CameraError> {
        let name = path.display().to_string();
        if !path.is_file() {
            return Err(CameraError::Open {
                source_name: name,
                message: "no such file".into(),
            });
        }
        if settings.layout == Layout::TwoDevices {
            return Err(CameraError::Open {
                source_name: name,
                message: "a file holds one stream: use the side-by-side layout".into(),
            });
        }
        let capture = VideoCapture::from_file(&name, videoio::CAP_FFMPEG)
            .map_err(|e| CameraError::OpenCv(e, name.clone()))?;
        Self::opened(vec![(name, capture)], settings, true)
    }

    /// Opens one V4L2 device (side by side) or two (one per eye, left first).
    pub fn devices(paths: &[String], settings: CaptureSettings) -> Result<Self, CameraError> {
        let wanted = match settings.layout {
            Layout::SideBySide => 1,
            Layout::TwoDevices => 2,
        };
        if paths.len() != wanted {
            return Err(CameraError::Open {
                source_name: paths.join(", "),
                message: format!(
                    "{} devices for the {} layout; expected {wanted}",
                    paths.len(),
                    match settings.layout {
                        Layout::SideBySide => "side-by-side",
                        Layout::TwoDevices => "two-devices",
                    }
                ),
            });
        }
        let frame_width = match settings.layout {
            Layout::SideBySide => 2 * settings.eye_width,
            Layout::TwoDevices => settings.eye_width,
        };
        let mut captures = Vec::new();
        for path in paths {
            if !Path::new(path).exists() {
                return Err(CameraError::Open {
                    source_name: path.clone(),
                    message: "no such device".into(),
                });
            }
            let cv = |e| CameraError::OpenCv(e, path.clone());
            let mut c = VideoCapture::from_file(path, videoio::CAP_V4L2).map_err(cv)?;
            // MJPG first: asked for a size in the default YUYV, V4L2 gives a few frames a second.
            let mjpg = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').map_err(cv)?;
            c.set(videoio::CAP_PROP_FOURCC, f64::from(mjpg))
                .map_err(cv)?;
            c.set(videoio::CAP_PROP_FRAME_WIDTH, f64::from(frame_width))
                .map_err(cv)?;
            c.set(
                videoio::CAP_PROP_FRAME_HEIGHT,
                f64::from(settings.eye_height),
            )
            .map_err(cv)?;
            c.set(videoio::CAP_PROP_FPS, settings.fps).map_err(cv)?;
            captures.push((path.clone(), c));
        }
        Self::opened(captures, settings, false)
    }

    fn opened(
        captures: Vec<(String, VideoCapture)>,
        settings: CaptureSettings,
        file: bool,
    ) -> Result<Self, CameraError> {
        for (name, c) in &captures {
            if !c
                .is_opened()
                .map_err(|e| CameraError::OpenCv(e, name.clone()))?
            {
                return Err(CameraError::Open {
                    source_name: name.clone(),
                    message: "OpenCV could not open it (not a video, or no backend reads it)"
                        .into(),
                });
            }
        }
        Ok(Self {
            captures,
            settings,
            file,
            frame: Mat::default(),
            driver_stamps: 0,
            grab_stamps: 0,
        })
    }

    /// The next pair; `None` at the end of a file.
    pub fn next_pair(&mut self) -> Result<Option<StereoFrame>, CameraError> {
        match self.settings.layout {
            Layout::SideBySide => {
                let Some(stamp_ns) = self.grab(0)? else {
                    return Ok(None);
                };
                let bytes = self.bgr(0, 2 * self.settings.eye_width)?;
                let (w, h) = (
                    self.settings.eye_width as usize,
                    self.settings.eye_height as usize,
                );
                let (mut left, mut right) =
                    (Vec::with_capacity(3 * w * h), Vec::with_capacity(3 * w * h));
                for row in bytes.chunks_exact(6 * w) {
                    left.extend_from_slice(&row[..3 * w]);
                    right.extend_from_slice(&row[3 * w..]);
                }
                Ok(Some(StereoFrame {
                    width: w as u32,
                    height: h as u32,
                    left,
                    right,
                    stamp_ns,
                    pairing_error_ns: None,
                }))
            }
            Layout::TwoDevices => {
                let Some(left_ns) = self.grab(0)? else {
                    return Ok(None);
                };
                let Some(right_ns) = self.grab(1)? else {
                    return Ok(None);
                };
                let left = self.retrieve(0)?;
                let right = self.retrieve(1)?;
                Ok(Some(StereoFrame {
                    width: self.settings.eye_width,
                    height: self.settings.eye_height,
                    left,
                    right,
                    // Both eyes carry one stamp: the midpoint of the two grabs.
                    stamp_ns: left_ns + (right_ns.saturating_sub(left_ns)) / 2,
                    pairing_error_ns: Some(right_ns.abs_diff(left_ns)),
                }))
            }
        }
    }

    fn retrieve(&mut self, k: usize) -> Result<Vec<u8>, CameraError> {
        let (name, c) = &mut self.captures[k];
        c.retrieve(&mut self.frame, 0)
            .map_err(|e| CameraError::OpenCv(e, name.clone()))?;
        self.bgr(k, self.settings.eye_width)
    }

    /// Grabs the next frame of capture `k` (retrieved at once for side by side); its stamp.
    fn grab(&mut self, k: usize) -> Result<Option<u64>, CameraError> {
        let file = self.file;
        let start_ns = self.settings.start_ns;
        let side_by_side = self.settings.layout == Layout::SideBySide;
        let (name, c) = &mut self.captures[k];
        let cv = |e| CameraError::OpenCv(e, name.clone());
        if !c.grab().map_err(cv)? {
            return Ok(None);
        }
        let (grabbed_ns, monotonic_now) = (wall_ns(), monotonic_ns().map_err(cv)?);
        if side_by_side {
            c.retrieve(&mut self.frame, 0).map_err(cv)?;
        }
        let at_ms = c.get(videoio::CAP_PROP_POS_MSEC).map_err(cv)?;
        if file {
            return Ok(Some(start_ns + (at_ms * 1e6).round().max(0.0) as u64));
        }
        Ok(Some(
            match device_stamp_ns(at_ms, monotonic_now, grabbed_ns) {
                Some(t) => {
                    self.driver_stamps += 1;
                    t
                }
                None => {
                    self.grab_stamps += 1;
                    grabbed_ns
                }
            },
        ))
    }

    /// The frame held, checked to be `width` × eye height BGR, as packed bytes.
    fn bgr(&self, k: usize, width: u32) -> Result<Vec<u8>, CameraError> {
        let name = &self.captures[k].0;
        let f = &self.frame;
        let (w, h) = (f.cols(), f.rows());
        if f.typ() != opencv::core::CV_8UC3 {
            return Err(CameraError::Frame {
                source_name: name.clone(),
                message: format!("frame of OpenCV type {}; expected 8-bit BGR", f.typ()),
            });
        }
        if w != width as i32 || h != self.settings.eye_height as i32 {
            let layout = match self.settings.layout {
                Layout::SideBySide => "side-by-side",
                Layout::TwoDevices => "two-devices",
            };
            return Err(CameraError::Frame {
                source_name: name.clone(),
                message: format!(
                    "frame {w}x{h} does not fit the {layout} layout with the calibration's {}x{} eyes (expected {width}x{})",
                    self.settings.eye_width, self.settings.eye_height, self.settings.eye_height
                ),
            });
        }
        let bytes = if f.is_continuous() {
            f.data_bytes()
                .map_err(|e| CameraError::OpenCv(e, name.clone()))?
                .to_vec()
        } else {
            f.try_clone()
                .and_then(|m| m.data_bytes().map(<[u8]>::to_vec))
                .map_err(|e| CameraError::OpenCv(e, name.clone()))?
        };
        Ok(bytes)
    }
}

/// Writes stereo pairs side by side into a video file (`sim --video`): lossless FFV1 for
/// `.mkv`, MJPG for `.avi`, MPEG-4 for `.mp4`.
pub struct VideoOut {
    writer: videoio::VideoWriter,
    path: String,
    eye_width: u32,
    eye_height: u32,
    frame: Mat,
    /// Pairs written so far.
    pub frames: u64,
}

impl std::fmt::Debug for VideoOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoOut")
            .field("path", &self.path)
            .field("frames", &self.frames)
            .finish()
    }
}

impl VideoOut {
    /// Opens `path` for writing pairs of `eye_width` × `eye_height` eyes (pixels) at `fps` (Hz);
    /// the codec follows the extension (`.mkv`, `.avi` or `.mp4`).
    pub fn create(
        path: &Path,
        fps: f64,
        eye_width: u32,
        eye_height: u32,
    ) -> Result<Self, CameraError> {
        let name = path.display().to_string();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let code = match ext.as_deref() {
            Some("mkv") => ['F', 'F', 'V', '1'],
            Some("avi") => ['M', 'J', 'P', 'G'],
            Some("mp4") => ['m', 'p', '4', 'v'],
            _ => {
                return Err(CameraError::Open {
                    source_name: name,
                    message: "expected a .mkv (lossless FFV1), .avi (MJPG) or .mp4 (MPEG-4) file"
                        .into(),
                });
            }
        };
        let cv = |e| CameraError::OpenCv(e, name.clone());
        let fourcc =
            videoio::VideoWriter::fourcc(code[0], code[1], code[2], code[3]).map_err(cv)?;
        let size = opencv::core::Size::new(2 * eye_width as i32, eye_height as i32);
        let writer = videoio::VideoWriter::new_with_backend(
            &name,
            videoio::CAP_FFMPEG,
            fourcc,
            fps,
            size,
            true,
        )
        .map_err(cv)?;
        if !writer.is_opened().map_err(cv)? {
            return Err(CameraError::Open {
                source_name: name,
                message: "OpenCV could not open it for writing (codec or path)".into(),
            });
        }
        let frame = Mat::new_rows_cols_with_default(
            eye_height as i32,
            2 * eye_width as i32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(0.0),
        )
        .map_err(cv)?;
        Ok(Self {
            writer,
            path: name,
            eye_width,
            eye_height,
            frame,
            frames: 0,
        })
    }

    /// Writes one pair given as packed RGB eyes (the renderer's rgb8).
    pub fn write_rgb(&mut self, left: &[u8], right: &[u8]) -> Result<(), CameraError> {
        let w = self.eye_width as usize;
        let expected = 3 * w * self.eye_height as usize;
        if left.len() != expected || right.len() != expected {
            return Err(CameraError::Frame {
                source_name: self.path.clone(),
                message: format!(
                    "eyes of {} and {} bytes; expected {expected}",
                    left.len(),
                    right.len()
                ),
            });
        }
        let cv = |e| CameraError::OpenCv(e, self.path.clone());
        let bytes = self.frame.data_bytes_mut().map_err(cv)?;
        for ((row, l), r) in bytes
            .chunks_exact_mut(6 * w)
            .zip(left.chunks_exact(3 * w))
            .zip(right.chunks_exact(3 * w))
        {
            let (row_left, row_right) = row.split_at_mut(3 * w);
            for (dst, src) in [(row_left, l), (row_right, r)] {
                for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(3)) {
                    d.copy_from_slice(&[s[2], s[1], s[0]]);
                }
            }
        }
        let (writer, frame) = (&mut self.writer, &self.frame);
        writer
            .write(frame)
            .map_err(|e| CameraError::OpenCv(e, self.path.clone()))?;
        self.frames += 1;
        Ok(())
    }

    /// Closes the file.
    pub fn finish(mut self) -> Result<u64, CameraError> {
        self.writer
            .release()
            .map_err(|e| CameraError::OpenCv(e, self.path.clone()))?;
        Ok(self.frames)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_driver_stamp_moves_onto_the_wall_clock_by_its_age() {
        // Monotonic now 5000.000 s, the frame at 4999.970 s: 30 ms old.
        let wall = 1_766_000_000_000_000_000;
        let t = device_stamp_ns(4_999_970.0, 5_000_000_000_000, wall).unwrap();
        assert_eq!(wall - t, 30_000_000);
    }

    #[test]
    fn no_stamp_or_one_on_another_clock_is_not_used() {
        let (mono, wall) = (5_000_000_000_000, 1_766_000_000_000_000_000);
        // None given (OpenCV reports 0 before the first frame, or -1).
        assert_eq!(device_stamp_ns(0.0, mono, wall), None);
        assert_eq!(device_stamp_ns(-1.0, mono, wall), None);
        assert_eq!(device_stamp_ns(f64::NAN, mono, wall), None);
        // In the future of the monotonic clock, or seconds old: another clock (e.g. the wall
        // clock's epoch milliseconds, or a driver counting from its own start).
        assert_eq!(device_stamp_ns(1.766e12, mono, wall), None);
        assert_eq!(device_stamp_ns(1_000.0, mono, wall), None);
        // Just within the bound.
        assert!(device_stamp_ns(4_999_000.5, mono, wall).is_some());
    }

    #[test]
    fn the_tick_count_reads_nanoseconds_of_a_steady_clock() {
        // std's Instant (CLOCK_MONOTONIC on Linux) and the tick count advance together.
        let (a, i) = (monotonic_ns().unwrap(), std::time::Instant::now());
        std::thread::sleep(std::time::Duration::from_millis(20));
        let (b, d) = (monotonic_ns().unwrap(), i.elapsed());
        let diff = (b - a) as i64 - d.as_nanos() as i64;
        assert!(diff.abs() < 2_000_000, "{diff} ns");
    }
}
