//! WIT-motion's serial protocol (JY901, WT901, HWT905 and kin): 11-byte frames, each
//! `0x55`, a type byte, four little-endian `i16` words and a checksum (the low byte of the sum
//! of bytes 0–9). Words are scaled by 1/32768 of each output's full range:
//!
//! | type | output | words (full range) |
//! | --- | --- | --- |
//! | `0x51` | acceleration | x, y, z (±16 g), temperature (/100 °C) |
//! | `0x52` | angular rate | x, y, z (±2000 °/s), voltage |
//! | `0x53` | angle | roll (x), pitch (y), yaw (z) (±180°), version |
//! | `0x59` | quaternion | w, x, y, z (±1) |
//!
//! Other types (time, magnetic field, pressure, …) are checked and passed over. The decoder
//! resynchronises on the next `0x55` after a bad checksum or garbage, so a byte stream that
//! starts mid-frame or carries line noise loses only the frames it damaged.

use nalgebra::UnitQuaternion;

pub use super::Reading;

/// Length of every frame.
pub const FRAME_LEN: usize = 11;
/// The first byte of every frame.
pub const HEADER: u8 = 0x55;
/// Type byte of an acceleration frame.
pub const TYPE_ACCELERATION: u8 = 0x51;
/// Type byte of an angular-rate frame.
pub const TYPE_ANGULAR_RATE: u8 = 0x52;
/// Type byte of an angle (roll, pitch, yaw) frame.
pub const TYPE_ANGLE: u8 = 0x53;
/// Type byte of a quaternion frame.
pub const TYPE_QUATERNION: u8 = 0x59;

/// The g the device's acceleration is a fraction of: standard gravity (ISO 80000-3).
pub const STANDARD_GRAVITY_M_PER_S2: f64 = 9.806_65;
/// Full range of the acceleration words: ±16 g (g).
pub const ACCELERATION_RANGE_G: f64 = 16.0;
/// Full range of the angular-rate words: ±2000 °/s (°/s).
pub const ANGULAR_RATE_RANGE_DEG_PER_S: f64 = 2000.0;
/// Full range of the angle words: ±180° (°).
pub const ANGLE_RANGE_DEG: f64 = 180.0;

/// One decoded frame, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Frame {
    /// x, y, z, m/s².
    Acceleration([f64; 3]),
    /// x, y, z, rad/s.
    AngularRate([f64; 3]),
    /// Roll, pitch, yaw (about x, y, z; applied yaw, then pitch, then roll), rad.
    Angle([f64; 3]),
    /// The sensor's orientation (w, x, y, z), normalised.
    Quaternion([f64; 4]),
    /// A valid frame of a type this bench does not use.
    Other(u8),
}

impl Frame {
    fn from_words(kind: u8, w: [i16; 4]) -> Self {
        let scaled = |k: usize, range: f64| f64::from(w[k]) / 32768.0 * range;
        let deg = std::f64::consts::PI / 180.0;
        match kind {
            TYPE_ACCELERATION => Frame::Acceleration(std::array::from_fn(|k| {
                scaled(k, ACCELERATION_RANGE_G * STANDARD_GRAVITY_M_PER_S2)
            })),
            TYPE_ANGULAR_RATE => Frame::AngularRate(std::array::from_fn(|k| {
                scaled(k, ANGULAR_RATE_RANGE_DEG_PER_S * deg)
            })),
            TYPE_ANGLE => Frame::Angle(std::array::from_fn(|k| scaled(k, ANGLE_RANGE_DEG * deg))),
            TYPE_QUATERNION => Frame::Quaternion(std::array::from_fn(|k| scaled(k, 1.0))),
            other => Frame::Other(other),
        }
    }
}

/// Low byte of the sum of a frame's first ten bytes.
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

/// A frame of `kind` carrying `words`, as a device sends it (for tests and simulators).
pub fn encode(kind: u8, words: [i16; 4]) -> [u8; FRAME_LEN] {
    let mut f = [0u8; FRAME_LEN];
    f[0] = HEADER;
    f[1] = kind;
    for (k, w) in words.iter().enumerate() {
        f[2 + 2 * k..4 + 2 * k].copy_from_slice(&w.to_le_bytes());
    }
    f[10] = checksum(&f[..10]);
    f
}

/// What the decoder met, for the source's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecodeCounts {
    /// Frames with a good checksum.
    pub frames: u64,
    /// Candidate frames (a `0x55` and a known type byte) whose checksum failed.
    pub bad_checksums: u64,
    /// Bytes passed over while looking for the next frame.
    pub skipped_bytes: u64,
}

/// Turns a byte stream, read in pieces of any size, into frames.
#[derive(Debug, Default)]
pub struct Decoder {
    pending: Vec<u8>,
    /// What it has met so far.
    pub counts: DecodeCounts,
}

impl Decoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `bytes` and returns every frame they complete.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Frame> {
        self.push_placed(bytes)
            .into_iter()
            .map(|(f, _)| f)
            .collect()
    }

    /// As [`Decoder::push`], each frame with the number of bytes from its first byte to the
    /// end of `bytes` (so its arrival can be timed back from when the read returned).
    pub fn push_placed(&mut self, bytes: &[u8]) -> Vec<(Frame, usize)> {
        self.pending.extend_from_slice(bytes);
        let mut frames = Vec::new();
        let mut at = 0;
        while at + FRAME_LEN <= self.pending.len() {
            let f = &self.pending[at..at + FRAME_LEN];
            // Every WIT type is 0x50–0x5F; a header byte followed by anything else is noise.
            let plausible = f[0] == HEADER && (0x50..=0x5F).contains(&f[1]);
            if plausible && checksum(&f[..10]) == f[10] {
                let words =
                    std::array::from_fn(|k| i16::from_le_bytes([f[2 + 2 * k], f[3 + 2 * k]]));
                frames.push((Frame::from_words(f[1], words), self.pending.len() - at));
                self.counts.frames += 1;
                at += FRAME_LEN;
            } else {
                if plausible {
                    self.counts.bad_checksums += 1;
                }
                self.counts.skipped_bytes += 1;
                at += 1;
            }
        }
        // What is left is shorter than a frame: keep it only from a header byte on.
        let tail = &self.pending[at..];
        let keep = tail.iter().position(|&b| b == HEADER).unwrap_or(tail.len());
        self.counts.skipped_bytes += keep as u64;
        self.pending.drain(..at + keep);
        frames
    }

    /// Bytes held that do not make a frame yet.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

/// Collects frames into readings. A WIT unit sends its outputs in type order every cycle, the
/// acceleration first, so a cycle ends where the next acceleration frame begins, where a part
/// it holds comes again (the next cycle's acceleration was lost), or where the stream ends. A
/// cycle without both an acceleration and an angular rate (a frame of it was damaged) gives no
/// reading and is counted.
#[derive(Debug, Default)]
pub struct Cycles {
    acceleration: Option<[f64; 3]>,
    angular_rate: Option<[f64; 3]>,
    angle: Option<[f64; 3]>,
    quaternion: Option<[f64; 4]>,
    /// Cycles given up because a part was missing.
    pub incomplete: u64,
}

impl Cycles {
    /// No cycle in progress.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one frame; returns the reading of the cycle it closed, if any.
    pub fn push(&mut self, frame: Frame) -> Option<Reading> {
        // A part the cycle holds already means the next cycle began without the acceleration
        // that opens it (a damaged frame): the parts must not mix across cycles.
        let opens = match frame {
            Frame::Acceleration(_) => true,
            Frame::AngularRate(_) => self.angular_rate.is_some(),
            Frame::Angle(_) => self.angle.is_some(),
            Frame::Quaternion(_) => self.quaternion.is_some(),
            Frame::Other(_) => false,
        };
        let closed = if opens { self.close() } else { None };
        match frame {
            Frame::Acceleration(a) => self.acceleration = Some(a),
            Frame::AngularRate(w) => self.angular_rate = Some(w),
            Frame::Angle(e) => self.angle = Some(e),
            Frame::Quaternion(q) => self.quaternion = Some(q),
            Frame::Other(_) => {}
        }
        closed
    }

    /// Ends the cycle in progress (the stream ended).
    pub fn close(&mut self) -> Option<Reading> {
        let held = self.acceleration.is_some() || self.angular_rate.is_some();
        let reading = match (self.acceleration.take(), self.angular_rate.take()) {
            (Some(a), Some(w)) => Some(Reading {
                acceleration_m_per_s2: a,
                angular_rate_rad_per_s: w,
                orientation: orientation(self.quaternion, self.angle),
            }),
            _ => None,
        };
        if held && reading.is_none() {
            self.incomplete += 1;
        }
        self.angle = None;
        self.quaternion = None;
        reading
    }
}

fn orientation(
    quaternion: Option<[f64; 4]>,
    angle: Option<[f64; 3]>,
) -> Option<UnitQuaternion<f64>> {
    let from_quaternion = quaternion.and_then(|[w, x, y, z]| {
        let q = nalgebra::Quaternion::new(w, x, y, z);
        (q.norm() > 0.5).then(|| UnitQuaternion::from_quaternion(q))
    });
    from_quaternion.or_else(|| angle.map(|[r, p, y]| UnitQuaternion::from_euler_angles(r, p, y)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cycle(a: [i16; 3], w: [i16; 3], e: [i16; 3]) -> Vec<u8> {
        [
            encode(TYPE_ACCELERATION, [a[0], a[1], a[2], 2500]),
            encode(TYPE_ANGULAR_RATE, [w[0], w[1], w[2], 330]),
            encode(TYPE_ANGLE, [e[0], e[1], e[2], 0]),
        ]
        .concat()
    }

    #[test]
    fn frames_are_scaled_to_si_units() {
        let mut d = Decoder::new();
        let frames = d.push(&cycle([2048, -2048, 2048], [1638, 0, -1638], [8192, 0, 0]));
        // 2048/32768 × 16 g = 1 g; 1638/32768 × 2000 °/s = 99.98 °/s; 8192/32768 × 180° = 45°.
        let g = STANDARD_GRAVITY_M_PER_S2;
        let Frame::Acceleration(a) = frames[0] else {
            panic!("{frames:?}")
        };
        assert_eq!(a, [g, -g, g]);
        let Frame::AngularRate(w) = frames[1] else {
            panic!("{frames:?}")
        };
        assert!((w[0] - 1638.0 / 32768.0 * 2000.0_f64.to_radians()).abs() < 1e-12);
        assert_eq!(w[1], 0.0);
        let Frame::Angle(e) = frames[2] else {
            panic!("{frames:?}")
        };
        assert!((e[0] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(
            d.counts,
            DecodeCounts {
                frames: 3,
                ..Default::default()
            }
        );
    }

    #[test]
    fn garbage_split_reads_and_bad_checksums_lose_only_the_damaged_frames() {
        let mut bytes = vec![0x00, 0x55, 0x13, 0xAA]; // noise, with a stray header byte
        bytes.extend(cycle([1, 2, 3], [4, 5, 6], [7, 8, 9]));
        let mut damaged = cycle([10, 20, 30], [40, 50, 60], [70, 80, 90]);
        damaged[11 + 10] ^= 0xFF; // the angular rate's checksum
        bytes.extend(damaged);
        bytes.extend(cycle([100, 200, 300], [400, 500, 600], [0, 0, 0]));
        let mut d = Decoder::new();
        let mut frames = Vec::new();
        for piece in bytes.chunks(5) {
            frames.extend(d.push(piece));
        }
        assert_eq!(frames.len(), 8);
        assert_eq!(d.counts.bad_checksums, 1);
        assert_eq!(d.counts.skipped_bytes, 4 + 11);
        let mut c = Cycles::new();
        let mut readings: Vec<Reading> = frames.into_iter().filter_map(|f| c.push(f)).collect();
        readings.extend(c.close());
        assert_eq!(readings.len(), 2, "the damaged cycle gives no reading");
        assert_eq!(c.incomplete, 1);
        let g = STANDARD_GRAVITY_M_PER_S2;
        assert!((readings[1].acceleration_m_per_s2[2] - 300.0 / 32768.0 * 16.0 * g).abs() < 1e-12);
    }

    #[test]
    fn a_lost_acceleration_does_not_mix_two_cycles() {
        let mut c = Cycles::new();
        let mut out = Vec::new();
        for (a, w) in [(1.0, 10.0), (2.0, 20.0)] {
            out.extend(c.push(Frame::Acceleration([a; 3])));
            out.extend(c.push(Frame::AngularRate([w; 3])));
        }
        // The third cycle's acceleration frame was damaged.
        out.extend(c.push(Frame::AngularRate([30.0; 3])));
        out.extend(c.push(Frame::Acceleration([4.0; 3])));
        out.extend(c.push(Frame::AngularRate([40.0; 3])));
        out.extend(c.close());
        let pairs: Vec<(f64, f64)> = out
            .iter()
            .map(|r| (r.acceleration_m_per_s2[0], r.angular_rate_rad_per_s[0]))
            .collect();
        assert_eq!(pairs, [(1.0, 10.0), (2.0, 20.0), (4.0, 40.0)]);
        assert_eq!(c.incomplete, 1);
    }

    #[test]
    fn the_quaternion_output_wins_over_the_angles() {
        let mut c = Cycles::new();
        c.push(Frame::Acceleration([0.0, 0.0, 9.8]));
        c.push(Frame::AngularRate([0.0; 3]));
        c.push(Frame::Angle([0.3, 0.0, 0.0]));
        let r = c.close().unwrap();
        assert!((r.orientation.unwrap().euler_angles().0 - 0.3).abs() < 1e-12);
        c.push(Frame::Acceleration([0.0, 0.0, 9.8]));
        c.push(Frame::AngularRate([0.0; 3]));
        c.push(Frame::Angle([0.3, 0.0, 0.0]));
        c.push(Frame::Quaternion([1.0, 0.0, 0.0, 0.0]));
        let r = c.close().unwrap();
        assert_eq!(r.orientation.unwrap().angle(), 0.0);
        c.push(Frame::Acceleration([0.0, 0.0, 9.8]));
        c.push(Frame::AngularRate([0.0; 3]));
        assert_eq!(c.close().unwrap().orientation, None);
    }
}
