//! Faults on the link between a source and its sinks: messages lost (a share of frames, one
//! eye for a while, IMU gaps), repeated and reordered under their sequence numbers, and a camera
//! clock offset from or drifting against the IMU's. The [`Injector`] publishes a source's
//! messages through one of them.

use anyhow::Result;
use bumpstop_models::Eye;
use bumpstop_transport::bus::Outlet;
use bumpstop_transport::messages::{
    CameraInfo, Encoded, PolygonStamped, RosMessage, Time, decode, encode,
};
use bumpstop_transport::topics::Topics;
use serde::Serialize;

/// A fault on the link, in sensor time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "fault", rename_all = "kebab-case")]
pub enum BusFault {
    /// No fault: every message passes.
    Clean,
    /// Each camera message lost with this probability.
    DropFrames {
        /// Probability of loss per camera message, 0–1.
        fraction: f64,
    },
    /// One eye's camera messages lost over a span.
    EyeLost {
        /// The eye lost.
        eye: Eye,
        /// Start of the span, s of sensor time.
        from_s: f64,
        /// Length of the span, s.
        for_s: f64,
    },
    /// The IMU's messages lost over spans of `for_s` starting every `every_s` from `from_s`.
    ImuGaps {
        /// Start of the first gap, s of sensor time.
        from_s: f64,
        /// Length of each gap, s.
        for_s: f64,
        /// Period of the gaps, s.
        every_s: f64,
    },
    /// The camera's stamps offset from the IMU's clock, and drifting (ppm of sensor time).
    CameraClock {
        /// Offset added to the camera's stamps, ms.
        offset_ms: f64,
        /// Drift of the camera's stamps against sensor time, ppm.
        drift_ppm: f64,
    },
    /// Each sensor message sent twice under its sequence number with this probability.
    Duplicate {
        /// Probability of a sensor message being sent twice, 0–1.
        fraction: f64,
    },
    /// Each sensor message held back behind the next on its key with this probability.
    Reorder {
        /// Probability of a sensor message being held back, 0–1.
        fraction: f64,
    },
}

impl BusFault {
    /// The faults `bench faults` runs, the clean run first.
    pub fn catalogue() -> Vec<BusFault> {
        vec![
            BusFault::Clean,
            BusFault::DropFrames { fraction: 0.1 },
            BusFault::EyeLost {
                eye: Eye::Left,
                from_s: 3.0,
                for_s: 2.0,
            },
            BusFault::ImuGaps {
                from_s: 2.0,
                for_s: 0.25,
                every_s: 2.0,
            },
            BusFault::CameraClock {
                offset_ms: 20.0,
                drift_ppm: 0.0,
            },
            BusFault::CameraClock {
                offset_ms: 0.0,
                drift_ppm: 1000.0,
            },
            BusFault::Duplicate { fraction: 0.05 },
            BusFault::Reorder { fraction: 0.05 },
        ]
    }

    /// A short name for tables.
    pub fn name(&self) -> String {
        match *self {
            BusFault::Clean => "clean".into(),
            BusFault::DropFrames { fraction } => format!("{:.0} % of frames lost", fraction * 1e2),
            BusFault::EyeLost { eye, for_s, .. } => format!("{eye:?} eye lost {for_s} s"),
            BusFault::ImuGaps { for_s, every_s, .. } => {
                format!("IMU lost {:.0} ms every {every_s} s", for_s * 1e3)
            }
            BusFault::CameraClock {
                offset_ms,
                drift_ppm,
            } => format!("camera clock {offset_ms:+} ms, {drift_ppm:+} ppm"),
            BusFault::Duplicate { fraction } => format!("{:.0} % duplicated", fraction * 1e2),
            BusFault::Reorder { fraction } => format!("{:.0} % reordered", fraction * 1e2),
        }
    }
}

/// Publishes a source's messages through a fault.
#[derive(Debug)]
pub struct Injector {
    fault: BusFault,
    topics: Topics,
    /// xorshift state: the same losses every run.
    rng: u64,
    /// A message held back to be sent after the next on its key, with its sequence number.
    held: Option<(Encoded, u64)>,
}

impl Injector {
    /// An injector of `fault` on `topics`' keys; its draws are the same every run.
    pub fn new(fault: BusFault, topics: Topics) -> Self {
        Self {
            fault,
            topics,
            rng: 0x2545_f491_4f6c_dd1d,
            held: None,
        }
    }

    fn chance(&mut self, p: f64) -> bool {
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        ((self.rng >> 11) as f64 / (1u64 << 53) as f64) < p
    }

    fn is_camera(&self, key: &str) -> Option<Eye> {
        [Eye::Left, Eye::Right].into_iter().find(|&e| {
            key == self.topics.markers(e)
                || key == self.topics.image(e)
                || key == self.topics.camera_info(e)
        })
    }

    /// A camera message with its stamp moved to `stamp` (markers and camera info; images keep
    /// theirs, the projected camera sends none).
    fn restamp(m: &mut Encoded, stamp: Time) {
        let bytes = if m.type_name == PolygonStamped::TYPE {
            decode::<PolygonStamped>(&m.bytes).ok().map(|mut p| {
                p.header.stamp = stamp;
                encode(&p)
            })
        } else if m.type_name == CameraInfo::TYPE {
            decode::<CameraInfo>(&m.bytes).ok().map(|mut c| {
                c.header.stamp = stamp;
                encode(&c)
            })
        } else {
            None
        };
        if let Some(b) = bytes {
            m.bytes = b;
            m.stamp = stamp;
        }
    }

    /// Sends `m` through the fault.
    pub fn publish(&mut self, outlet: &mut Outlet, mut m: Encoded) -> Result<()> {
        let t = m.stamp.seconds();
        let camera = self.is_camera(&m.topic);
        let sensor = camera.is_some() || m.topic == self.topics.imu();
        let lost = match self.fault {
            BusFault::DropFrames { fraction } => camera.is_some() && self.chance(fraction),
            BusFault::EyeLost { eye, from_s, for_s } => {
                camera == Some(eye) && (from_s..from_s + for_s).contains(&t)
            }
            BusFault::ImuGaps {
                from_s,
                for_s,
                every_s,
            } => m.topic == self.topics.imu() && t >= from_s && (t - from_s) % every_s < for_s,
            _ => false,
        };
        if let (
            BusFault::CameraClock {
                offset_ms,
                drift_ppm,
            },
            Some(_),
        ) = (self.fault, camera)
        {
            let shifted = t + offset_ms * 1e-3 + t * drift_ppm * 1e-6;
            Self::restamp(&mut m, Time::from_seconds(shifted.max(0.0)));
        }
        let sequence = outlet.reserve(&m.topic, &m.type_name)?;
        if lost {
            return Ok(());
        }
        let fault = self.fault;
        match fault {
            BusFault::Duplicate { fraction } if sensor && self.chance(fraction) => {
                outlet.send_as(&m.topic, m.bytes.clone(), sequence)?;
                outlet.send_as(&m.topic, m.bytes, sequence)?;
            }
            BusFault::Reorder { fraction } => {
                let held = self.held.take_if(|(h, _)| h.topic == m.topic);
                if held.is_none() && sensor && self.chance(fraction) {
                    self.held = Some((m, sequence));
                    return Ok(());
                }
                outlet.send_as(&m.topic, m.bytes, sequence)?;
                if let Some((h, s)) = held {
                    outlet.send_as(&h.topic, h.bytes, s)?;
                }
            }
            _ => outlet.send_as(&m.topic, m.bytes, sequence)?,
        }
        Ok(())
    }

    /// Sends what is held back (at the end of a run).
    pub fn flush(&mut self, outlet: &mut Outlet) -> Result<()> {
        if let Some((h, s)) = self.held.take() {
            outlet.send_as(&h.topic, h.bytes, s)?;
        }
        Ok(())
    }
}
