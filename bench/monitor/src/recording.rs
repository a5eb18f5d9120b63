//! The monitor run over an MCAP recording, as it would run on the bus: every message fed in
//! order, the truth the recording carries kept aside, unread, for whoever judges the run.

use std::path::{Path, PathBuf};

use bumpstop_transport::calibration_file::StereoCalibration;
use bumpstop_transport::topics::Topics;

use crate::vision::VisionError;
use crate::{CalibrationMisfit, Monitor, MonitorOptions, Sample};

/// Why a recording could not be run through the monitor.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be opened.
    #[error("{file}: cannot read")]
    Read {
        /// The file's path as given.
        file: String,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not MCAP, or breaks off inside a record.
    #[error("{file}: not a readable MCAP file: {message}")]
    NotMcap {
        /// The file's path as given.
        file: String,
        /// What the MCAP reader reported.
        message: String,
    },
    /// The calibration given does not describe a camera.
    #[error(transparent)]
    Calibration(#[from] VisionError),
    /// The recording's frames do not fit the calibration given.
    #[error(transparent)]
    Misfit(#[from] CalibrationMisfit),
}

/// What a run over recordings gives: the monitor's samples, the truth messages the recordings
/// carried (`<ns>/truth/camera_pose` payloads, in order) and the monitor with its counts.
pub type RecordingRun = (Vec<Sample>, Vec<Vec<u8>>, Monitor);

/// Runs the monitor over a recording; returns its samples, the truth it carried and its counts.
pub fn run_recording(
    path: &Path,
    namespace: &str,
    options: MonitorOptions,
) -> Result<RecordingRun, RecordingError> {
    run_recordings(&[path.to_path_buf()], namespace, options, None)
}

/// As [`run_recording`] over several recordings of one drive, their messages merged in
/// log-time order (a tie goes to the file named first); with `calibration`, that one for
/// every frame.
pub fn run_recordings(
    paths: &[PathBuf],
    namespace: &str,
    options: MonitorOptions,
    calibration: Option<&StereoCalibration>,
) -> Result<RecordingRun, RecordingError> {
    let mut readers = Vec::new();
    for path in paths {
        let input = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|source| RecordingError::Read {
            file: input.clone(),
            source,
        })?;
        let reader = bumpstop_transport::recording::message_reader(
            std::io::BufReader::with_capacity(1 << 20, file),
        )
        .peekable();
        readers.push((input, reader));
    }
    let topics = Topics::new(namespace);
    let mut monitor = Monitor::with_options(topics.clone(), options);
    if let Some(c) = calibration {
        monitor.fix_calibration(c.left.clone(), c.right.clone())?;
    }
    let mut truth = Vec::new();
    let mut samples = Vec::new();
    loop {
        // The reader whose next message is the earliest; a broken one is reported at once.
        let mut next: Option<(usize, u64)> = None;
        for (k, (input, reader)) in readers.iter_mut().enumerate() {
            match reader.peek() {
                None => {}
                Some(Err(_)) => {
                    let Some(Err(e)) = reader.next() else {
                        unreachable!("peeked")
                    };
                    return Err(RecordingError::NotMcap {
                        file: input.clone(),
                        message: e.to_string(),
                    });
                }
                Some(Ok(m)) if next.is_none_or(|(_, t)| m.log_time < t) => {
                    next = Some((k, m.log_time));
                }
                Some(Ok(_)) => {}
            }
        }
        let Some((k, _)) = next else { break };
        let Some(Ok(m)) = readers[k].1.next() else {
            unreachable!("peeked")
        };
        if m.channel.topic == topics.camera_pose() {
            truth.push(m.data.to_vec());
        } else {
            samples.extend(monitor.feed(&m.channel.topic, &m.data));
            if let Some(misfit) = &monitor.misfit {
                return Err(CalibrationMisfit(misfit.clone()).into());
            }
        }
    }
    samples.extend(monitor.finish());
    Ok((samples, truth, monitor))
}
