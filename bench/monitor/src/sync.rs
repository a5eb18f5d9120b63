//! The monitor's time base: stereo frames paired by stamp, and the IMU attitude interpolated at
//! any stamp. Nothing depends on arrival order: frames and IMU samples may come in any order and
//! late; a frame whose partner does not come, or an attitude asked for across a gap in the IMU
//! stream, is reported as such rather than guessed.

use std::collections::{BTreeMap, VecDeque};

use bumpstop_models::Eye;
use nalgebra::{UnitQuaternion, Vector3};

/// What the pairer hands out.
#[derive(Debug, Clone, PartialEq)]
pub enum Paired<T> {
    /// A left and a right frame whose stamps agree within the tolerance.
    Pair {
        /// The older of the two stamps, ns.
        stamp_ns: u64,
        /// The left eye's frame.
        left: T,
        /// The right eye's frame.
        right: T,
    },
    /// A frame whose partner did not arrive within the horizon.
    Alone {
        /// The eye the frame came from.
        eye: Eye,
        /// The frame's stamp, ns.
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
        let other = 1 - eye.index();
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
                self.pending[eye.index()].insert(stamp_ns, frame);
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
        /// The attitude interpolated across the gap (world ← IMU).
        attitude: UnitQuaternion<f64>,
        /// Time between the samples around the stamp, ns.
        gap_ns: u64,
    },
    /// No sample at or after the stamp yet: ask again later.
    Pending,
    /// The stamp is older than every sample kept.
    Lost,
}

/// Standard gravity, m/s²: the accelerometer's specific force minus this is the acceleration
/// (a local difference is the accelerometer-bias state's to absorb).
pub const GRAVITY: f64 = 9.80665;

/// One IMU sample: attitude (world ← IMU) and specific force in the IMU frame, when known.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ImuSample {
    stamp_ns: u64,
    attitude: UnitQuaternion<f64>,
    accel: Option<Vector3<f64>>,
    /// Angular rate in the IMU frame, rad/s, when known.
    gyro: Option<Vector3<f64>>,
}

/// Gain with which the monitor's own attitude (the gyro integrated) is pulled towards the IMU's
/// reported orientation, 1/s. The IMU's onboard filter corrects its tilt from the accelerometer,
/// which on a pitching body feels the lever-arm accelerations (h·θ̈ at the rig): an error in
/// quadrature with the motion at the body modes. Through this gain only k/ω of it reaches the
/// band (0.5 % at 1.5 Hz), while the gyro's bias leaves a lasting tilt of bias/k (consumer
/// grade, 8 °/h: 0.8 mrad) and its noise a slow wander of N/√(2k) (0.8 mrad over ≈ 20 s) — both
/// below the band, where the marker heights absorb a lasting tilt. Chosen, not tuned.
pub const GYRO_TILT_GAIN_PER_S: f64 = 0.05;

impl ImuSample {
    /// World-vertical acceleration, m/s² (specific force rotated to the world, minus gravity).
    fn vertical(&self) -> Option<f64> {
        self.accel.map(|f| (self.attitude * f).z - GRAVITY)
    }
}

/// How the rig moved vertically between two stamps, from the accelerometer: the change of
/// vertical velocity `∫a dt` and the displacement beyond the initial velocity's,
/// `∫(t₁ − s)·a(s) ds` (a linear between samples).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalMotion {
    /// Change of vertical velocity, m/s.
    pub dv_m_s: f64,
    /// Displacement beyond the initial velocity's, m.
    pub dd_m: f64,
}

/// IMU samples in stamp order: attitude interpolated on the shorter arc, acceleration
/// integrated between stamps.
#[derive(Debug)]
pub struct AttitudeTrack {
    samples: VecDeque<ImuSample>,
    max_gap_ns: u64,
    keep_ns: u64,
    /// Samples from this stamp on are kept beyond `keep_ns` (up to [`Self::MAX_HOLD_NS`]): the
    /// accelerometer is integrated from the last frame decoupled, however long ago it was.
    hold_from_ns: Option<u64>,
    /// Whether the attitude is the monitor's own, the gyro integrated and pulled towards the
    /// reported orientation with [`GYRO_TILT_GAIN_PER_S`] (where samples carry a gyro), rather
    /// than the orientation as reported.
    pub from_gyro: bool,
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
            hold_from_ns: None,
            from_gyro: true,
            refused: 0,
        }
    }

    /// Adds a sample without a gyro; see [`Self::push_with_gyro`].
    pub fn push(&mut self, stamp_ns: u64, wxyz: [f64; 4], accel: [f64; 3]) -> bool {
        self.push_with_gyro(stamp_ns, wxyz, accel, [f64::NAN; 3])
    }

    /// Adds a sample: attitude (w, x, y, z), specific force (x, y, z, m/s²) and angular rate (x,
    /// y, z, rad/s; a non-finite vector is kept as unknown); returns `false` for a sample that is
    /// no attitude (NaN, zero). With [`Self::from_gyro`], a sample after the newest carries the
    /// attitude integrated from the newest's by the mean of their rates and pulled towards its
    /// own orientation; a late sample, one after a gap or one without a gyro takes its
    /// orientation as reported.
    pub fn push_with_gyro(
        &mut self,
        stamp_ns: u64,
        wxyz: [f64; 4],
        accel: [f64; 3],
        gyro: [f64; 3],
    ) -> bool {
        let [w, x, y, z] = wxyz;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 0.5 && n < 2.0) {
            self.refused += 1;
            return false;
        }
        let finite = |v: [f64; 3]| v.iter().all(|a| a.is_finite()).then(|| Vector3::from(v));
        let mut sample = ImuSample {
            stamp_ns,
            attitude: UnitQuaternion::from_quaternion(q),
            accel: finite(accel),
            gyro: finite(gyro),
        };
        if let (true, Some(last), Some(w1)) = (self.from_gyro, self.samples.back(), sample.gyro)
            && let Some(w0) = last.gyro
            && stamp_ns > last.stamp_ns
            && stamp_ns - last.stamp_ns <= self.max_gap_ns
        {
            let dt = (stamp_ns - last.stamp_ns) as f64 * 1e-9;
            // Body rates: the rotation acts on the right (world ← IMU).
            let turned = last.attitude * UnitQuaternion::from_scaled_axis((w0 + w1) * (dt / 2.0));
            let pull = (GYRO_TILT_GAIN_PER_S * dt).min(1.0);
            sample.attitude = turned
                .try_slerp(&sample.attitude, pull, 1e-12)
                .unwrap_or(turned);
        }
        // Usually the newest: insert from the back.
        let at = self
            .samples
            .iter()
            .rposition(|s| s.stamp_ns <= stamp_ns)
            .map_or(0, |i| i + 1);
        if at > 0 && self.samples[at - 1].stamp_ns == stamp_ns {
            self.samples[at - 1] = sample;
        } else {
            self.samples.insert(at, sample);
        }
        let newest = self.samples.back().map_or(0, |s| s.stamp_ns);
        while let Some(front) = self.samples.front()
            && front.stamp_ns + self.keep_ns < newest
        {
            // The last sample at or before the hold still covers it.
            let held = self.hold_from_ns.is_some_and(|h| {
                front.stamp_ns + Self::MAX_HOLD_NS >= newest
                    && self.samples.get(1).is_none_or(|s| s.stamp_ns > h)
            });
            if held {
                break;
            }
            self.samples.pop_front();
        }
        true
    }

    /// The body's angular rate at `stamp_ns` (x forward, y left, z up; rad/s) from the attitude
    /// `half_ns` either side, or `None` where the samples do not cover both.
    pub fn body_rates(&self, stamp_ns: u64, half_ns: u64) -> Option<Vector3<f64>> {
        let q = |t: u64| match self.at(t) {
            AttitudeAt::Known(q) => Some(q),
            _ => None,
        };
        let (q0, q1) = (q(stamp_ns.checked_sub(half_ns)?)?, q(stamp_ns + half_ns)?);
        Some((q0.inverse() * q1).scaled_axis() / (2.0 * half_ns as f64 * 1e-9))
    }

    /// The longest a hold keeps samples behind the newest, ns (24 000 samples at 400 Hz).
    pub const MAX_HOLD_NS: u64 = 60_000_000_000;

    /// Keeps the samples from `stamp_ns` on, however old, until the next hold (within
    /// [`Self::MAX_HOLD_NS`]): [`Self::vertical_motion`] from there stays known across a span
    /// without frames (an eye lost for seconds).
    pub fn hold_from(&mut self, stamp_ns: u64) {
        self.hold_from_ns = Some(stamp_ns);
    }

    /// Stamp of the newest sample.
    pub fn newest_ns(&self) -> Option<u64> {
        self.samples.back().map(|s| s.stamp_ns)
    }

    /// The attitude (world ← IMU) at `stamp_ns`, interpolated on the shorter arc, or why none.
    pub fn at(&self, stamp_ns: u64) -> AttitudeAt {
        let Some(newest) = self.samples.back() else {
            return AttitudeAt::Pending;
        };
        let last = newest.stamp_ns;
        if stamp_ns > last {
            return AttitudeAt::Pending;
        }
        if stamp_ns == last {
            return AttitudeAt::Known(newest.attitude);
        }
        let i = self.samples.partition_point(|s| s.stamp_ns <= stamp_ns);
        if i == 0 {
            return AttitudeAt::Lost;
        }
        let (s0, q0) = (self.samples[i - 1].stamp_ns, self.samples[i - 1].attitude);
        let (s1, q1) = (self.samples[i].stamp_ns, self.samples[i].attitude);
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

    /// The vertical motion from the accelerometer between `t0_ns` and `t1_ns`, or `None` where
    /// the samples do not cover the span without a gap or hold no acceleration.
    pub fn vertical_motion(&self, t0_ns: u64, t1_ns: u64) -> Option<VerticalMotion> {
        if t1_ns < t0_ns {
            return None;
        }
        let first = self.samples.partition_point(|s| s.stamp_ns <= t0_ns);
        let last = self.samples.partition_point(|s| s.stamp_ns < t1_ns);
        if first == 0 || last >= self.samples.len() {
            return None;
        }
        // Knots: t0, the samples strictly inside, t1; acceleration linear between samples.
        let value = |i: usize| self.samples[i].vertical();
        let at = |t: u64, i: usize| -> Option<f64> {
            // `i` is the first sample after t (or at it).
            let (s0, s1) = (&self.samples[i - 1], &self.samples[i]);
            if s1.stamp_ns - s0.stamp_ns > self.max_gap_ns {
                return None;
            }
            let w = (t - s0.stamp_ns) as f64 / (s1.stamp_ns - s0.stamp_ns) as f64;
            Some(value(i - 1)? * (1.0 - w) + value(i)? * w)
        };
        let mut knots = vec![(t0_ns, at(t0_ns, first)?)];
        for i in first..last {
            knots.push((self.samples[i].stamp_ns, value(i)?));
        }
        let end = if self.samples[last].stamp_ns == t1_ns {
            value(last)?
        } else {
            at(t1_ns, last)?
        };
        knots.push((t1_ns, end));
        let (mut dv, mut dd) = (0.0, 0.0);
        for k in knots.windows(2) {
            let ((s0, a0), (s1, a1)) = (k[0], k[1]);
            if s1 - s0 > self.max_gap_ns {
                return None;
            }
            let h = (s1 - s0) as f64 * 1e-9;
            let (u0, u1) = ((t1_ns - s0) as f64 * 1e-9, (t1_ns - s1) as f64 * 1e-9);
            dv += h * (a0 + a1) / 2.0;
            dd += h * (a0 * (2.0 * u0 + u1) + a1 * (u0 + 2.0 * u1)) / 6.0;
        }
        Some(VerticalMotion {
            dv_m_s: dv,
            dd_m: dd,
        })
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
        let g = [0.0, 0.0, GRAVITY];
        a.push(0, pitch(0.0), g);
        a.push(5_000_000, pitch(1.0), g);
        a.push(2_500_000, pitch(0.5), g); // late
        a.push(30_000_000, pitch(3.0), g); // after a 25 ms gap
        assert!(!a.push(31_000_000, [f64::NAN, 0.0, 0.0, 0.0], g));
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

    #[test]
    fn vertical_acceleration_integrates_exactly_for_a_linear_ramp() {
        // a(t) = 2t m/s² upwards (level), sampled at 400 Hz: v = t², d = t³/3 from rest.
        let mut track = AttitudeTrack::new(10_000_000, 10_000_000_000);
        let level = [1.0, 0.0, 0.0, 0.0];
        for k in 0..=400u64 {
            let t = k as f64 / 400.0;
            track.push(k * 2_500_000, level, [0.0, 0.0, GRAVITY + 2.0 * t]);
        }
        // From 0.1 s to 0.6 s (stamps between samples too).
        let m = track.vertical_motion(100_000_000, 600_000_000).unwrap();
        let (t0, t1) = (0.1f64, 0.6f64);
        assert!((m.dv_m_s - (t1 * t1 - t0 * t0)).abs() < 1e-12, "{m:?}");
        // d(t1) − d(t0) − v(t0)·(t1 − t0)
        let dd = (t1.powi(3) - t0.powi(3)) / 3.0 - t0 * t0 * (t1 - t0);
        assert!((m.dd_m - dd).abs() < 1e-12, "{m:?}");
        let m = track.vertical_motion(101_000_000, 101_700_000).unwrap();
        assert!((m.dv_m_s - (0.1017f64.powi(2) - 0.101f64.powi(2))).abs() < 1e-12);
        // Beyond the newest sample, or with the accelerometer unknown: nothing.
        assert!(track.vertical_motion(900_000_000, 1_100_000_000).is_none());
        track.push(1_002_500_000, level, [f64::NAN, 0.0, 0.0]);
        assert!(track.vertical_motion(999_000_000, 1_001_000_000).is_none());
    }

    #[test]
    fn a_hold_keeps_the_motion_known_across_seconds_without_frames() {
        // 2 s of attitude kept; a = 1 m/s² upwards for 5 s at 400 Hz. The last frame was at
        // 0.5 s (held there), the next comes at 4.5 s: 4 s of motion, all of it.
        let level = [1.0, 0.0, 0.0, 0.0];
        let run = |hold: bool| {
            let mut track = AttitudeTrack::new(20_000_000, 2_000_000_000);
            for k in 0..=2000u64 {
                if hold && k == 200 {
                    track.hold_from(500_000_000);
                }
                track.push(k * 2_500_000, level, [0.0, 0.0, GRAVITY + 1.0]);
            }
            track.vertical_motion(500_000_000, 4_500_000_000)
        };
        assert!(
            run(false).is_none(),
            "without a hold the start is forgotten"
        );
        let m = run(true).expect("held");
        assert!((m.dv_m_s - 4.0).abs() < 1e-9, "{m:?}");
        assert!((m.dd_m - 8.0).abs() < 1e-9, "{m:?}");
    }

    #[test]
    fn the_gyro_carries_the_motion_past_an_attitude_filters_error() {
        // Pitching at 1.5 Hz (3 mrad), the reported orientation off by 2 mrad at that frequency
        // (as an onboard filter's tilt correction from lever-arm accelerations is; it starts
        // level, as the sim's filter does): integrated from the gyro and pulled slowly towards
        // the orientation, the attitude keeps k/ω = 0.5 % of that error; as reported, all of it.
        let w = 2.0 * std::f64::consts::PI * 1.5;
        let truth = |t: f64| 0.003 * (w * t).sin();
        let pitch_of = |q: UnitQuaternion<f64>| q.euler_angles().1;
        let worst = |from_gyro: bool| {
            let mut track = AttitudeTrack::new(10_000_000, 1_000_000_000);
            track.from_gyro = from_gyro;
            let mut worst: f64 = 0.0;
            for k in 0..4000u64 {
                let t = k as f64 / 400.0;
                let reported = truth(t) + 0.002 * (w * t).sin();
                let q = UnitQuaternion::from_euler_angles(0.0, reported, 0.0);
                let rate = 0.003 * w * (w * t).cos();
                track.push_with_gyro(
                    k * 2_500_000,
                    [q.w, q.i, q.j, q.k],
                    [0.0, 0.0, GRAVITY],
                    [0.0, rate, 0.0],
                );
                if t > 5.0 {
                    let AttitudeAt::Known(q) = track.at(k * 2_500_000) else {
                        panic!("known at the newest sample")
                    };
                    worst = worst.max((pitch_of(q) - truth(t)).abs());
                }
            }
            worst
        };
        assert!(worst(true) < 2.5e-5, "from the gyro: {} rad", worst(true));
        assert!(worst(false) > 1.9e-3, "as reported: {} rad", worst(false));
    }
}
