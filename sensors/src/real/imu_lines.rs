//! The plain line protocol, for an IMU that speaks anything but WIT's frames (a microcontroller
//! printing its readings, a converter script): one reading per line, fields separated by
//! commas, in the rig's axes (x forward, y left, z up):
//!
//! ```text
//! ax,ay,az,gx,gy,gz                 specific force m/s² (+g on z at rest), angular rate rad/s
//! ax,ay,az,gx,gy,gz,qw,qx,qy,qz     … and the orientation, sensor to world, as a quaternion
//! speed,v                           the vehicle's speed over the road, m/s (from its CAN or GNSS)
//! ```
//!
//! Lines end in `\n` (a `\r` before it is allowed). Blank lines and lines starting with `#` are
//! passed over, and so is a first line that is not numbers (a header). Any other line that does
//! not hold 6 or 10 finite numbers, or `speed` and one, is refused and counted; the first few
//! are kept for the report with their line numbers.

use nalgebra::{Quaternion, UnitQuaternion};

pub use super::Reading;

/// What one line gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Line {
    /// An IMU reading.
    Reading(Reading),
    /// The vehicle's forward speed over the road, m/s.
    Speed(f64),
}

impl Line {
    /// The IMU reading, where the line is one.
    pub fn reading(self) -> Option<Reading> {
        match self {
            Self::Reading(r) => Some(r),
            Self::Speed(_) => None,
        }
    }
}

/// A line longer than this without an end is refused (and not held in memory).
pub const MAX_LINE_BYTES: usize = 1024;
/// How many refused lines the report quotes.
const QUOTED: usize = 5;

/// What the decoder met, for the source's report.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct LineCounts {
    /// Lines decoded into readings.
    pub readings: u64,
    /// Lines decoded into speeds.
    pub speeds: u64,
    /// Lines refused.
    pub bad_lines: u64,
    /// The first refused lines: `line N: why`.
    pub first_bad: Vec<String>,
}

/// Turns a byte stream, read in pieces of any size, into readings.
#[derive(Debug, Default)]
pub struct LineDecoder {
    pending: Vec<u8>,
    /// The pending line outgrew [`MAX_LINE_BYTES`]: the rest of it is dropped.
    overlong: bool,
    /// Bytes of the line in progress, its newline included once it comes.
    line_bytes: usize,
    line: u64,
    /// What it has met so far.
    pub counts: LineCounts,
}

impl LineDecoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `bytes` and returns what every line they complete gives.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Line> {
        self.push_placed(bytes)
            .into_iter()
            .map(|(r, _)| r)
            .collect()
    }

    /// As [`LineDecoder::push`], each line's content with the number of bytes from its first
    /// byte to the end of `bytes` (so its arrival can be timed back from when the read
    /// returned).
    pub fn push_placed(&mut self, bytes: &[u8]) -> Vec<(Line, usize)> {
        let mut readings = Vec::new();
        let mut read = 0;
        for piece in bytes.split_inclusive(|&b| b == b'\n') {
            read += piece.len();
            let ends = piece.last() == Some(&b'\n');
            let body = if ends {
                &piece[..piece.len() - 1]
            } else {
                piece
            };
            self.line_bytes += piece.len();
            if !self.overlong {
                if self.pending.len() + body.len() > MAX_LINE_BYTES {
                    self.overlong = true;
                    self.pending.clear();
                } else {
                    self.pending.extend_from_slice(body);
                }
            }
            if ends {
                let from_start = self.line_bytes + (bytes.len() - read);
                readings.extend(self.end_line().map(|r| (r, from_start)));
            }
        }
        readings
    }

    /// Ends the stream: a last line without its newline still counts.
    pub fn finish(&mut self) -> Option<Line> {
        (!self.pending.is_empty() || self.overlong)
            .then(|| self.end_line())
            .flatten()
    }

    fn end_line(&mut self) -> Option<Line> {
        self.line += 1;
        self.line_bytes = 0;
        let line = std::mem::take(&mut self.pending);
        if std::mem::take(&mut self.overlong) {
            self.refuse(format!("longer than {MAX_LINE_BYTES} bytes"));
            return None;
        }
        let text = match std::str::from_utf8(&line) {
            Ok(t) => t.trim_end_matches('\r').trim(),
            Err(_) => {
                self.refuse("not text".into());
                return None;
            }
        };
        if text.is_empty() || text.starts_with('#') {
            return None;
        }
        match parse(text) {
            Ok(line) => {
                match line {
                    Line::Reading(_) => self.counts.readings += 1,
                    Line::Speed(_) => self.counts.speeds += 1,
                }
                Some(line)
            }
            Err(_) if self.line == 1 && self.counts.readings == 0 && looks_like_header(text) => {
                None
            }
            Err(why) => {
                self.refuse(why);
                None
            }
        }
    }

    fn refuse(&mut self, why: String) {
        self.counts.bad_lines += 1;
        if self.counts.first_bad.len() < QUOTED {
            self.counts
                .first_bad
                .push(format!("line {}: {why}", self.line));
        }
    }
}

fn looks_like_header(text: &str) -> bool {
    text.split(',')
        .all(|f| f.trim().parse::<f64>().is_err() && !f.trim().is_empty())
}

fn parse(text: &str) -> Result<Line, String> {
    let fields: Vec<&str> = text.split(',').map(str::trim).collect();
    if fields[0].eq_ignore_ascii_case("speed") {
        return match fields[1..] {
            [v] => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .map(Line::Speed)
                .ok_or_else(|| format!("speed {v:?}; expected a finite number (m/s)")),
            _ => Err(format!(
                "speed with {} values; expected one (speed,v in m/s)",
                fields.len() - 1
            )),
        };
    }
    if fields.len() != 6 && fields.len() != 10 {
        return Err(format!(
            "{} fields; expected 6 (ax,ay,az,gx,gy,gz) or 10 (… ,qw,qx,qy,qz)",
            fields.len()
        ));
    }
    let mut v = [0.0; 10];
    for (k, f) in fields.iter().enumerate() {
        v[k] = f
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("field {} is {f:?}; expected a finite number", k + 1))?;
    }
    let orientation = if fields.len() == 10 {
        let q = Quaternion::new(v[6], v[7], v[8], v[9]);
        if (q.norm() - 1.0).abs() > 0.01 {
            return Err(format!(
                "quaternion of norm {:.4}; expected a unit quaternion",
                q.norm()
            ));
        }
        Some(UnitQuaternion::from_quaternion(q))
    } else {
        None
    };
    Ok(Line::Reading(Reading {
        acceleration_m_per_s2: [v[0], v[1], v[2]],
        angular_rate_rad_per_s: [v[3], v[4], v[5]],
        orientation,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_split_anywhere_give_their_readings_and_bad_ones_are_named() {
        let text = "ax,ay,az,gx,gy,gz\n\
                    0.1,0.2,9.8,0.01,0.02,0.03\r\n\
                    # a comment\n\
                    \n\
                    1,2,3,4,5\n\
                    1,2,3,4,5,nan\n\
                    0,0,9.8,0,0,0,1,0,0,0\n\
                    0,0,9.8,0,0,0,2,0,0,0\n\
                    speed,5.25\n\
                    speed,fast\n\
                    speed,1,2\n\
                    0.5,0,9.8,0,0,0";
        let mut d = LineDecoder::new();
        let mut lines = Vec::new();
        for piece in text.as_bytes().chunks(7) {
            lines.extend(d.push(piece));
        }
        lines.extend(d.finish());
        let readings: Vec<Reading> = lines.iter().filter_map(|l| l.reading()).collect();
        assert_eq!(lines[2], Line::Speed(5.25));
        assert_eq!(readings.len(), 3);
        assert_eq!(readings[0].acceleration_m_per_s2, [0.1, 0.2, 9.8]);
        assert_eq!(readings[0].angular_rate_rad_per_s, [0.01, 0.02, 0.03]);
        assert_eq!(readings[1].orientation.unwrap().angle(), 0.0);
        assert_eq!(readings[2].acceleration_m_per_s2[0], 0.5);
        assert_eq!(d.counts.readings, 3);
        assert_eq!(d.counts.speeds, 1);
        assert_eq!(d.counts.bad_lines, 5);
        assert!(
            d.counts.first_bad[0].starts_with("line 5: 5 fields"),
            "{:?}",
            d.counts
        );
        assert!(d.counts.first_bad[1].starts_with("line 6: field 6 is \"nan\""));
        assert!(d.counts.first_bad[2].starts_with("line 8: quaternion of norm 2"));
        assert!(d.counts.first_bad[3].starts_with("line 10: speed \"fast\""));
        assert!(d.counts.first_bad[4].starts_with("line 11: speed with 2 values"));
    }

    #[test]
    fn an_endless_line_is_refused_in_bounded_memory() {
        let mut d = LineDecoder::new();
        for _ in 0..1000 {
            assert!(d.push(&[b'1'; 1000]).is_empty());
        }
        assert!(d.pending.len() <= MAX_LINE_BYTES);
        assert_eq!(d.push(b"\n0,0,9.8,0,0,0\n").len(), 1);
        assert_eq!(d.counts.bad_lines, 1);
        assert!(d.counts.first_bad[0].contains("longer than 1024 bytes"));
    }
}
