//! A real IMU on a serial port: bytes in either protocol ([`super::wit`], [`super::imu_lines`])
//! turned into `sensor_msgs/Imu` messages on `<ns>/imu/data`, the simulator's key and message;
//! the line protocol's speed lines into `geometry_msgs/TwistStamped` on `<ns>/vehicle/twist`
//! (frame `base_link`), stamped the same way.
//!
//! Stamps are the host clock (ns since the Unix epoch, the clock a camera source on the same
//! host stamps with). A reading is stamped at the arrival of its first byte, timed back from
//! when the read returned by the transmission time of the bytes after it (10 bits a byte at
//! the baud rate), less a stated latency: the unit's own delay from sampling to sending,
//! `Settings::latency_ns`. Stamps are kept strictly increasing, readings and speeds together.
//!
//! Covariances are the noise profile's: a reading's white noise (density² × rate) for the gyro
//! and accelerometer, and the profile's tilt accuracy for pitch and roll (yaw unknown, 10⁶).
//! A unit that reports no orientation gets one from the same complementary filter the
//! simulated units run ([`crate::imu_noise::tilt_filter_step`]), started level from gravity.

use std::time::Duration;

use bumpstop_models::imu::ImuProfile;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use super::Reading;
use super::imu_lines::{Line, LineCounts, LineDecoder};
use super::wit::{self, DecodeCounts, Frame};
use crate::imu_noise::{reading_covariance, tilt_filter_step};
use bumpstop_transport::messages::{
    Encoded, Header, Imu, Quaternion, Time, Twist, TwistStamped, Vector3 as RosVector3,
};
use bumpstop_transport::topics::Topics;

/// How long one read of the port waits for bytes before the caller may look around (for an
/// interrupt, a deadline).
pub const READ_TIMEOUT: Duration = Duration::from_millis(100);

/// The wire protocol of a unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// WIT-motion's 11-byte binary frames.
    Wit,
    /// One CSV line per reading.
    Csv,
}

/// What a source needs besides the bytes.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The unit's wire protocol.
    pub protocol: Protocol,
    /// Line speed (baud); also times each byte's transmission for the stamps.
    pub baud: u32,
    /// The unit's output rate, for the readings' covariances.
    pub rate_hz: f64,
    /// The unit's delay from sampling to sending, taken off every stamp.
    pub latency_ns: u64,
    /// The noise class the covariances are stated for.
    pub profile: ImuProfile,
    /// Frame id of the published messages.
    pub frame_id: String,
}

/// What can go wrong with the serial port.
#[derive(Debug, thiserror::Error)]
pub enum SerialError {
    /// The port at `path` cannot be opened; `message` says why.
    #[error("{path}: cannot open the serial port: {message}")]
    Open {
        /// Path of the serial port.
        path: String,
        /// Why it cannot be opened.
        message: String,
    },
    /// Reading the port at `path` failed; `message` says why.
    #[error("{path}: read failed: {message}")]
    Read {
        /// Path of the serial port.
        path: String,
        /// Why the read failed.
        message: String,
    },
}

/// A serial port as the operating system opened it.
pub type Port = serialport::TTYPort;

/// Opens `path` as a serial port at `baud`, 8N1, no flow control, with reads that give up
/// after [`READ_TIMEOUT`].
pub fn open(path: &str, baud: u32) -> Result<Port, SerialError> {
    let open_error = |message: String| SerialError::Open {
        path: path.to_string(),
        message,
    };
    if !std::path::Path::new(path).exists() {
        return Err(open_error("no such device".into()));
    }
    let port = serialport::new(path, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(READ_TIMEOUT)
        .open_native()
        .map_err(|e| open_error(e.to_string()))?;
    // What queued before we came is of unknown age: its stamps would be wrong.
    serialport::SerialPort::clear(&port, serialport::ClearBuffer::Input)
        .map_err(|e| open_error(e.to_string()))?;
    Ok(port)
}

/// Where a unit's orientations came from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct OrientationCounts {
    /// Reported by the unit.
    pub unit: u64,
    /// Filled in by this source's filter (the unit reported none).
    pub filter: u64,
}

/// What a source met and published.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SerialReport {
    /// IMU messages published.
    pub published: u64,
    /// Speed messages published (the line protocol's `speed` lines).
    pub speeds_published: u64,
    /// WIT frames, damaged ones and the bytes passed over (WIT only).
    pub frames: Option<DecodeCounts>,
    /// WIT output cycles that missed their acceleration or angular rate.
    pub incomplete_cycles: u64,
    /// CSV lines read and refused (CSV only).
    pub lines: Option<LineCounts>,
    /// Where the published orientations came from.
    pub orientation: OrientationCounts,
    /// Readings per second of stamps, over the whole run.
    pub measured_rate_hz: Option<f64>,
    /// Stamp of the first message published (ns since the Unix epoch).
    pub first_stamp_ns: Option<u64>,
    /// Stamp of the last message published (ns since the Unix epoch).
    pub last_stamp_ns: Option<u64>,
}

enum Decoding {
    Wit {
        decoder: wit::Decoder,
        cycles: wit::Cycles,
        /// Arrival of the acceleration frame that opened the cycle in progress.
        cycle_start_ns: Option<u64>,
    },
    Csv(LineDecoder),
}

/// Bytes from a port in, stamped IMU messages out.
pub struct SerialImu {
    settings: Settings,
    topic: String,
    twist_topic: String,
    /// Stamp of the last message published, reading or speed: stamps rise in line order.
    last_any_ns: Option<u64>,
    decoding: Decoding,
    filter: Option<UnitQuaternion<f64>>,
    covariances: [[f64; 9]; 3],
    report: SerialReport,
}

impl std::fmt::Debug for SerialImu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialImu")
            .field("settings", &self.settings)
            .field("report", &self.report)
            .finish()
    }
}

impl SerialImu {
    /// A source for a unit with `settings`, publishing on `topics`' IMU key; covariances follow
    /// the settings' noise profile and rate.
    pub fn new(settings: Settings, topics: &Topics) -> Self {
        let (gyro, accel) = settings.profile.triads();
        let tilt = if settings.profile == ImuProfile::Ideal {
            1e-5_f64
        } else {
            0.5_f64.to_radians()
        }
        .powi(2);
        let covariances = [
            [tilt, 0.0, 0.0, 0.0, tilt, 0.0, 0.0, 0.0, 1e6],
            reading_covariance(gyro.noise_density, settings.rate_hz),
            reading_covariance(accel.noise_density, settings.rate_hz),
        ];
        let decoding = match settings.protocol {
            Protocol::Wit => Decoding::Wit {
                decoder: wit::Decoder::new(),
                cycles: wit::Cycles::new(),
                cycle_start_ns: None,
            },
            Protocol::Csv => Decoding::Csv(LineDecoder::new()),
        };
        Self {
            settings,
            topic: topics.imu(),
            twist_topic: topics.twist(),
            last_any_ns: None,
            decoding,
            filter: None,
            covariances,
            report: SerialReport::default(),
        }
    }

    /// Nanoseconds one byte takes on the line (start bit, 8 data bits, stop bit).
    fn byte_ns(&self) -> f64 {
        10.0e9 / f64::from(self.settings.baud.max(1))
    }

    /// Takes the bytes of one read, which returned at host time `read_ns`; returns the
    /// messages of the readings they complete.
    pub fn push(&mut self, bytes: &[u8], read_ns: u64) -> Vec<Encoded> {
        let byte_ns = self.byte_ns();
        let arrival =
            |from_start: usize| read_ns.saturating_sub((from_start as f64 * byte_ns) as u64);
        let mut readings = Vec::new();
        match &mut self.decoding {
            Decoding::Wit {
                decoder,
                cycles,
                cycle_start_ns,
            } => {
                for (frame, from_start) in decoder.push_placed(bytes) {
                    let opens = matches!(frame, Frame::Acceleration(_));
                    if let Some(r) = cycles.push(frame) {
                        readings.extend(cycle_start_ns.map(|t| (Line::Reading(r), t)));
                    }
                    if opens {
                        *cycle_start_ns = Some(arrival(from_start));
                    }
                }
            }
            Decoding::Csv(lines) => {
                for (r, from_start) in lines.push_placed(bytes) {
                    readings.push((r, arrival(from_start)));
                }
            }
        }
        readings
            .into_iter()
            .map(|(line, t)| self.line_message(line, t))
            .collect()
    }

    fn line_message(&mut self, line: Line, arrival_ns: u64) -> Encoded {
        match line {
            Line::Reading(r) => self.message(r, arrival_ns),
            Line::Speed(v) => self.speed_message(v, arrival_ns),
        }
    }

    /// A speed as the vehicle's velocity in its own frame, stamped as the readings are.
    fn speed_message(&mut self, speed_mps: f64, arrival_ns: u64) -> Encoded {
        let stamp = self.rising_stamp(arrival_ns);
        self.report.speeds_published += 1;
        let msg = TwistStamped {
            header: Header {
                stamp: Time::from_nanoseconds(stamp),
                frame_id: "base_link".into(),
            },
            twist: Twist {
                linear: RosVector3 {
                    x: speed_mps,
                    y: 0.0,
                    z: 0.0,
                },
                angular: RosVector3::default(),
            },
        };
        Encoded::new(self.twist_topic.clone(), msg.header.stamp, &msg)
    }

    /// Ends the stream: the reading in progress, if whole, is published.
    pub fn finish(&mut self) -> Vec<Encoded> {
        let last = match &mut self.decoding {
            Decoding::Wit {
                cycles,
                cycle_start_ns,
                ..
            } => cycles.close().map(Line::Reading).zip(cycle_start_ns.take()),
            Decoding::Csv(lines) => {
                // A last line without its newline arrived no later than now.
                let t = self.report.last_stamp_ns.map_or(0, |t| t + 1);
                lines.finish().map(|r| (r, t + self.settings.latency_ns))
            }
        };
        last.into_iter()
            .map(|(line, t)| self.line_message(line, t))
            .collect()
    }

    /// What the source has met and published so far, with the decoder's counts and the measured
    /// rate.
    pub fn report(&self) -> SerialReport {
        let mut report = self.report.clone();
        match &self.decoding {
            Decoding::Wit {
                decoder, cycles, ..
            } => {
                report.frames = Some(decoder.counts);
                report.incomplete_cycles = cycles.incomplete;
            }
            Decoding::Csv(lines) => report.lines = Some(lines.counts.clone()),
        }
        if let (Some(a), Some(b)) = (report.first_stamp_ns, report.last_stamp_ns)
            && b > a
        {
            report.measured_rate_hz = Some((report.published - 1) as f64 / ((b - a) as f64 * 1e-9));
        }
        report
    }

    /// The stamp of a line that arrived at `arrival_ns`: less the unit's latency, and after
    /// every stamp before it.
    fn rising_stamp(&mut self, arrival_ns: u64) -> u64 {
        let mut stamp = arrival_ns.saturating_sub(self.settings.latency_ns);
        if let Some(last) = self.last_any_ns {
            stamp = stamp.max(last + 1);
        }
        self.last_any_ns = Some(stamp);
        stamp
    }

    fn message(&mut self, r: Reading, arrival_ns: u64) -> Encoded {
        let previous = self.report.last_stamp_ns;
        let stamp = self.rising_stamp(arrival_ns);
        let orientation = match r.orientation {
            Some(q) => {
                self.report.orientation.unit += 1;
                q
            }
            None => {
                self.report.orientation.filter += 1;
                let q = match (self.filter, previous) {
                    (Some(q), Some(last)) => {
                        // A gap of more than 0.1 s is integrated as 0.1 s: the tilt pull heals
                        // what that gets wrong.
                        let dt_s = ((stamp - last) as f64 * 1e-9).clamp(1e-4, 0.1);
                        tilt_filter_step(
                            q,
                            r.angular_rate_rad_per_s,
                            r.acceleration_m_per_s2,
                            1.0 / dt_s,
                        )
                    }
                    _ => level_from_gravity(r.acceleration_m_per_s2),
                };
                self.filter = Some(q);
                q
            }
        };
        self.report.first_stamp_ns.get_or_insert(stamp);
        self.report.last_stamp_ns = Some(stamp);
        self.report.published += 1;
        let [a, w] = [r.acceleration_m_per_s2, r.angular_rate_rad_per_s];
        let imu = Imu {
            header: Header {
                stamp: Time::from_nanoseconds(stamp),
                frame_id: self.settings.frame_id.clone(),
            },
            orientation: Quaternion {
                x: orientation.i,
                y: orientation.j,
                z: orientation.k,
                w: orientation.w,
            },
            orientation_covariance: self.covariances[0],
            angular_velocity: RosVector3 {
                x: w[0],
                y: w[1],
                z: w[2],
            },
            angular_velocity_covariance: self.covariances[1],
            linear_acceleration: RosVector3 {
                x: a[0],
                y: a[1],
                z: a[2],
            },
            linear_acceleration_covariance: self.covariances[2],
        };
        Encoded::new(self.topic.clone(), Time::from_nanoseconds(stamp), &imu)
    }
}

/// The orientation whose up is the measured specific force, with no yaw (level if the unit
/// gives no force).
fn level_from_gravity(accel_m_per_s2: [f64; 3]) -> UnitQuaternion<f64> {
    let up = Vector3::from(accel_m_per_s2);
    match up.try_normalize(1e-9) {
        // Sensor to world takes the sensor's measured up onto the world's z.
        Some(up) => UnitQuaternion::rotation_between(&up, &Vector3::z())
            .unwrap_or_else(UnitQuaternion::identity),
        None => UnitQuaternion::identity(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_transport::messages::decode;

    fn settings(protocol: Protocol) -> Settings {
        Settings {
            protocol,
            baud: 115_200,
            rate_hz: 200.0,
            latency_ns: 1_000_000,
            profile: ImuProfile::Consumer,
            frame_id: "imu".into(),
        }
    }

    #[test]
    fn a_wit_cycle_is_stamped_at_its_first_byte_less_the_latency() {
        let mut s = SerialImu::new(settings(Protocol::Wit), &Topics::new("ns"));
        let cycle = [
            wit::encode(wit::TYPE_ACCELERATION, [0, 0, 2048, 0]),
            wit::encode(wit::TYPE_ANGULAR_RATE, [16, 0, 0, 0]),
        ]
        .concat();
        let t0 = 1_700_000_000_000_000_000;
        assert!(
            s.push(&cycle, t0).is_empty(),
            "the cycle ends at the next one"
        );
        let out = s.push(&cycle, t0 + 5_000_000);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].topic, "ns/imu/data");
        let imu: Imu = decode(&out[0].bytes).unwrap();
        // Its 22 bytes arrived over 22 × 86.8 µs before the first read returned.
        let expected = t0 - (22.0 * 10.0e9 / 115_200.0) as u64 - 1_000_000;
        assert_eq!(imu.header.stamp.nanoseconds(), expected);
        assert!((imu.linear_acceleration.z - wit::STANDARD_GRAVITY_M_PER_S2).abs() < 1e-12);
        assert!(imu.orientation_covariance[0] > 0.0);
        // No orientation from the unit: the filter's, level from gravity.
        assert!(
            (imu.orientation.w - 1.0).abs() < 1e-12,
            "{:?}",
            imu.orientation
        );
        assert_eq!(s.finish().len(), 1);
        let r = s.report();
        assert_eq!(r.published, 2);
        assert_eq!(r.orientation, OrientationCounts { unit: 0, filter: 2 });
    }

    #[test]
    fn a_tilted_unit_at_rest_starts_its_filter_tilted() {
        let g = 9.81;
        let pitch = 0.1_f64;
        // At rest, pitched nose-up by `pitch`: the force is up in the sensor's axes.
        let q = level_from_gravity([-g * pitch.sin(), 0.0, g * pitch.cos()]);
        let (_, p, _) = q.euler_angles();
        assert!((p - pitch).abs() < 1e-9, "{p}");
    }
}
