//! The monitor's time base: stereo frames paired by stamp, and the IMU attitude interpolated at
//! any stamp. Nothing depends on arrival order: frames and IMU samples may come in any order and
//! late; a frame whose partner does not come, or an attitude asked for across a gap in the IMU
//! stream, is reported as such rather than guessed.

use std::collections::{BTreeMap, VecDeque};

use bumpstop_models::Eye;
use nalgebra::UnitQuaternion;

/// What the pairer hands out.
#[derive(Debug, Clone, PartialEq)]
pub enum Paired<T> {
    Pair {
        stamp_ns: u64,
        left: T,
        right: T,
    },
    /// A frame whose partner did not arrive within the horizon.
    Alone {
        eye: Eye,
        stamp_ns: u64,
    },
}

/// Pairs left and right frames whose stamps agree within a tolerance.
#[derive(Debug)]
pub struct StereoPairer<T> {
    pending: [BTreeMap<u64, T>; 2],
    tolerance_ns: u64,
    horizon_ns: u64,
    newest_ns: u64,
}

fn index(eye: Eye) -> usize {
    match eye {
        Eye::Left => 0,
        Eye::Right => 1,
    }
}

impl<T> StereoPairer<T> {
    /// Frames pair when their stamps differ by at most `tolerance_ns`; a frame still alone when
    /// a frame `horizon_ns` newer has arrived is given up on.
    pub fn new(tolerance_ns: u64, horizon_ns: u64) -> Self {
        Self {
            pending: [BTreeMap::new(), BTreeMap::new()],
            tolerance_ns,
            horizon_ns,
            newest_ns: 0,
        }
    }

    /// Adds a frame; returns the pairs it completes and the frames given up on, oldest first.
    pub fn push(&mut self, eye: Eye, stamp_ns: u64, frame: T) -> Vec<Paired<T>> {
        let mut out = Vec::new();
        self.newest_ns = self.newest_ns.max(stamp_ns);
        let other = 1 - index(eye);
        let lo = stamp_ns.saturating_sub(self.tolerance_ns);
        let partner = self.pending[other]
            .range(lo..=stamp_ns + self.tolerance_ns)
            .min_by_key(|(s, _)| s.abs_diff(stamp_ns))
            .map(|(s, _)| *s);
        match partner {
            Some(s) => {
                let partner = self.pending[other].remove(&s).expect("found above");
                let (left, right) = match eye {
                    Eye::Left => (frame, partner),
                    Eye::Right => (partner, frame),
                };
                out.push(Paired::Pair {
                    stamp_ns: stamp_ns.min(s),
                    left,
                    right,
                });
            }
            None => {
                self.pending[index(eye)].insert(stamp_ns, frame);
            }
        }
        let cutoff = self.newest_ns.saturating_sub(self.horizon_ns);
        let mut alone = Vec::new();
        for (i, eye) in [(0, Eye::Left), (1, Eye::Right)] {
            let keep = self.pending[i].split_off(&cutoff);
            for (s, _) in std::mem::replace(&mut self.pending[i], keep) {
                alone.push(Paired::Alone { eye, stamp_ns: s });
            }
        }
        alone.sort_by_key(|p| match p {
            Paired::Alone { stamp_ns, .. } | Paired::Pair { stamp_ns, .. } => *stamp_ns,
        });
        out.extend(alone);
        out
    }

    /// Gives up on every frame still waiting (end of stream).
    pub fn flush(&mut self) -> Vec<Paired<T>> {
        let mut out: Vec<Paired<T>> = Vec::new();
        for (i, eye) in [(0, Eye::Left), (1, Eye::Right)] {
            for (s, _) in std::mem::take(&mut self.pending[i]) {
                out.push(Paired::Alone { eye, stamp_ns: s });
            }
        }
        out
    }
}

/// The attitude at a stamp, or why there is none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AttitudeAt {
    /// Interpolated between two samples at most the allowed gap apart.
    Known(UnitQuaternion<f64>),
    /// The samples around the stamp are further apart than the allowed gap; the interpolated
    /// value is given, flagged.
    Gap {
        attitude: UnitQuaternion<f64>,
        gap_ns: u64,
    },
    /// No sample at or after the stamp yet: ask again later.
    Pending,
    /// The stamp is older than every sample kept.
    Lost,
}

/// IMU attitude samples in stamp order, interpolated on the shorter arc.
#[derive(Debug)]
pub struct AttitudeTrack {
    samples: VecDeque<(u64, UnitQuaternion<f64>)>,
    max_gap_ns: u64,
    keep_ns: u64,
    /// Samples refused (not finite, zero quaternion).
    pub refused: u64,
}

impl AttitudeTrack {
    /// Samples further apart than `max_gap_ns` make a gap; samples older than `keep_ns` behind
    /// the newest are forgotten.
    pub fn new(max_gap_ns: u64, keep_ns: u64) -> Self {
        Self {
            samples: VecDeque::new(),
            max_gap_ns,
            keep_ns,
            refused: 0,
        }
    }

    /// Adds a sample (w, x, y, z); returns `false` for a sample that is no attitude (NaN, zero).
    pub fn push(&mut self, stamp_ns: u64, wxyz: [f64; 4]) -> bool {
        let [w, x, y, z] = wxyz;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 0.5 && n < 2.0) {
            self.refused += 1;
            return false;
        }
        let q = UnitQuaternion::from_quaternion(q);
        // Usually the newest: insert from the back.
        let at = self
            .samples
            .iter()
            .rposition(|(s, _)| *s <= stamp_ns)
            .map_or(0, |i| i + 1);
        if at > 0 && self.samples[at - 1].0 == stamp_ns {
            self.samples[at - 1].1 = q;
        } else {
            self.samples.insert(at, (stamp_ns, q));
        }
        let newest = self.samples.back().map_or(0, |s| s.0);
        while self
            .samples
            .front()
            .is_some_and(|s| s.0 + self.keep_ns < newest)
        {
            self.samples.pop_front();
        }
        true
    }

    /// Stamp of the newest sample.
    pub fn newest_ns(&self) -> Option<u64> {
        self.samples.back().map(|s| s.0)
    }

    pub fn at(&self, stamp_ns: u64) -> AttitudeAt {
        let Some(&(last, q_last)) = self.samples.back() else {
            return AttitudeAt::Pending;
        };
        if stamp_ns > last {
            return AttitudeAt::Pending;
        }
        if stamp_ns == last {
            return AttitudeAt::Known(q_last);
        }
        let i = self.samples.partition_point(|(s, _)| *s <= stamp_ns);
        if i == 0 {
            return AttitudeAt::Lost;
        }
        let (s0, q0) = self.samples[i - 1];
        let (s1, q1) = self.samples[i];
        let t = (stamp_ns - s0) as f64 / (s1 - s0) as f64;
        let q = q0.try_slerp(&q1, t, 1e-12).unwrap_or(q0);
        if s1 - s0 > self.max_gap_ns {
            AttitudeAt::Gap {
                attitude: q,
                gap_ns: s1 - s0,
            }
        } else {
            AttitudeAt::Known(q)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_pair_by_stamp_in_any_order_and_lone_frames_are_reported() {
        let mut p = StereoPairer::new(1_000_000, 50_000_000);
        assert!(p.push(Eye::Right, 11_111_111, "r1").is_empty());
        assert!(p.push(Eye::Left, 22_222_222, "l2").is_empty());
        assert_eq!(
            p.push(Eye::Left, 11_111_200, "l1"),
            vec![Paired::Pair {
                stamp_ns: 11_111_111,
                left: "l1",
                right: "r1"
            }]
        );
        // The partner of l2 never comes: given up once a frame 50 ms newer arrives.
        assert!(p.push(Eye::Left, 33_333_333, "l3").is_empty());
        assert_eq!(
            p.push(Eye::Right, 77_777_777, "r7"),
            vec![Paired::Alone {
                eye: Eye::Left,
                stamp_ns: 22_222_222
            }]
        );
        assert_eq!(
            p.flush(),
            vec![
                Paired::Alone {
                    eye: Eye::Left,
                    stamp_ns: 33_333_333
                },
                Paired::Alone {
                    eye: Eye::Right,
                    stamp_ns: 77_777_777
                }
            ]
        );
    }

    #[test]
    fn attitude_interpolates_flags_gaps_and_refuses_nan() {
        let mut a = AttitudeTrack::new(10_000_000, 1_000_000_000);
        let pitch = |deg: f64| {
            let q = UnitQuaternion::from_euler_angles(0.0, deg.to_radians(), 0.0);
            [q.w, q.i, q.j, q.k]
        };
        assert_eq!(a.at(0), AttitudeAt::Pending);
        a.push(0, pitch(0.0));
        a.push(5_000_000, pitch(1.0));
        a.push(2_500_000, pitch(0.5)); // late
        a.push(30_000_000, pitch(3.0)); // after a 25 ms gap
        assert!(!a.push(31_000_000, [f64::NAN, 0.0, 0.0, 0.0]));
        assert_eq!(a.refused, 1);
        let angle = |q: UnitQuaternion<f64>| q.euler_angles().1.to_degrees();
        match a.at(1_250_000) {
            AttitudeAt::Known(q) => assert!((angle(q) - 0.25).abs() < 1e-9),
            other => panic!("{other:?}"),
        }
        match a.at(17_500_000) {
            AttitudeAt::Gap { attitude, gap_ns } => {
                assert_eq!(gap_ns, 25_000_000);
                assert!((angle(attitude) - 2.0).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(a.at(30_000_001), AttitudeAt::Pending);
    }
}
