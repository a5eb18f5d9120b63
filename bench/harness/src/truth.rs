//! The monitor's displacement against the simulator's truth (`<ns>/truth/camera_pose`): peak and
//! RMS error per method, and the flags it raised.

use bumpstop_transport::messages::{PoseStamped, decode};
use serde::Serialize;

use bumpstop_monitor::{Counts, Sample};

/// One method's error against truth.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MethodErrors {
    /// Samples of the method that truth covers.
    pub samples: usize,
    /// The method's peak displacement, mm.
    pub peak_mm: f64,
    /// Its peak less truth's, mm (NaN without a truth peak).
    pub peak_error_mm: f64,
    /// RMS of its error against truth over those samples, mm.
    pub rms_error_mm: f64,
}

/// A monitor run against truth.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Samples taken, with or without truth.
    pub samples: usize,
    /// Peak of the true displacement from the first sample's stamp, mm; none without truth.
    pub truth_peak_mm: Option<f64>,
    /// `exact`'s errors; none when no sample of it met truth.
    pub exact: Option<MethodErrors>,
    /// `paper`'s errors; none when no sample of it met truth.
    pub paper: Option<MethodErrors>,
    /// `vision`'s errors; none when no sample of it met truth.
    pub vision: Option<MethodErrors>,
    /// The monitor's counts of what it saw and refused.
    pub counts: Counts,
    /// How many samples raised each flag.
    pub flagged: FlagCounts,
}

/// How many samples raised each quality flag.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct FlagCounts {
    /// Samples with no usable marker.
    pub marker_lost: usize,
    /// Samples at which the set of markers behind the output changed.
    pub handover: usize,
    /// Samples whose attitude was interpolated across a gap in the IMU stream.
    pub imu_gap: usize,
}

/// Truth heights of the rig by stamp.
#[derive(Debug, Default)]
pub struct Truth {
    poses: Vec<(u64, f64)>,
    /// Whether `poses` is out of stamp order (poses usually arrive in order).
    unsorted: bool,
    newest_ns: Option<u64>,
}

impl Truth {
    /// The truth of these `<ns>/truth/camera_pose` payloads, in order.
    pub fn from_messages(messages: &[Vec<u8>]) -> Self {
        let mut truth = Self::default();
        for m in messages {
            truth.push(m);
        }
        truth
    }

    /// Takes one `<ns>/truth/camera_pose` payload; one that does not decode is ignored.
    pub fn push(&mut self, bytes: &[u8]) {
        if let Ok(p) = decode::<PoseStamped>(bytes) {
            let stamp = p.header.stamp.nanoseconds();
            self.unsorted |= self.poses.last().is_some_and(|l| l.0 > stamp);
            self.poses.push((stamp, p.pose.position.z));
            self.newest_ns = Some(self.newest_ns.map_or(stamp, |n| n.max(stamp)));
        }
    }

    /// Stamp of the newest pose.
    pub fn newest_ns(&self) -> Option<u64> {
        self.newest_ns
    }

    /// Forgets the poses before `stamp_ns` but the last one (which still interpolates it).
    pub fn forget_before(&mut self, stamp_ns: u64) {
        self.sort();
        let i = self.poses.partition_point(|p| p.0 < stamp_ns);
        if i > 1 {
            self.poses.drain(..i - 1);
        }
    }

    fn sort(&mut self) {
        if self.unsorted {
            self.poses.sort_by_key(|p| p.0);
            self.unsorted = false;
        }
    }

    /// Poses held.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether no pose is held.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Height at a stamp, linearly interpolated.
    pub fn at(&mut self, stamp_ns: u64) -> Option<f64> {
        self.sort();
        let i = self.poses.partition_point(|p| p.0 < stamp_ns);
        let (s1, z1) = *self.poses.get(i)?;
        if s1 == stamp_ns || i == 0 {
            return (s1 == stamp_ns).then_some(z1);
        }
        let (s0, z0) = self.poses[i - 1];
        Some(z0 + (z1 - z0) * (stamp_ns - s0) as f64 / (s1 - s0) as f64)
    }
}

/// Compares the samples with truth (displacement from the first sample's stamp); truth is
/// left whole.
pub fn compare(samples: &[Sample], truth: &mut Truth, counts: &Counts) -> Report {
    let mut c = Comparison::new(true);
    for s in samples {
        c.push(*s, truth);
    }
    c.finish(truth, counts)
}

/// One method's error, summed as samples come.
#[derive(Debug, Clone, Copy, Default)]
struct Running {
    samples: usize,
    peak_m: f64,
    squares: f64,
}

impl Running {
    fn add(&mut self, value: Option<f64>, truth: Option<f64>) {
        let (Some(v), Some(t)) = (value, truth) else {
            return;
        };
        self.peak_m = if self.samples == 0 {
            v
        } else {
            self.peak_m.max(v)
        };
        self.samples += 1;
        self.squares += (v - t).powi(2);
    }

    fn errors(&self, truth_peak: Option<f64>) -> Option<MethodErrors> {
        (self.samples > 0).then(|| MethodErrors {
            samples: self.samples,
            peak_mm: self.peak_m * 1e3,
            peak_error_mm: truth_peak.map_or(f64::NAN, |t| (self.peak_m - t) * 1e3),
            rms_error_mm: (self.squares / self.samples as f64).sqrt() * 1e3,
        })
    }
}

/// The comparison with truth as samples come, in bounded memory: a sample waits until truth
/// has passed its stamp (truth usually runs ahead of the monitor, whose frames wait for the
/// IMU), then is summed and dropped, and truth before it is forgotten. A sample waits at most
/// [`Comparison::MAX_WAIT_NS`] of sensor time behind the newest: where no truth comes (real
/// sensors) it counts towards the flags only.
#[derive(Debug, Default)]
pub struct Comparison {
    waiting: std::collections::VecDeque<Sample>,
    /// Truth at the first sample's stamp (the displacement's zero), once known; whether the
    /// first sample has been taken.
    zero: Option<f64>,
    started: bool,
    last_taken_ns: Option<u64>,
    samples: usize,
    truth_peak: Option<f64>,
    exact: Running,
    paper: Running,
    vision: Running,
    flagged: FlagCounts,
    /// Whether truth is kept whole rather than forgotten behind the samples.
    keep_truth: bool,
}

impl Comparison {
    /// A comparison that keeps truth whole (`keep_truth`: for a CSV of the run, or a caller
    /// that reads truth after) or forgets it behind the samples.
    pub fn new(keep_truth: bool) -> Self {
        Self {
            keep_truth,
            ..Self::default()
        }
    }

    /// How long a sample waits for truth, ns of sensor time.
    pub const MAX_WAIT_NS: u64 = 5_000_000_000;

    /// Takes a sample; those truth has passed are summed.
    pub fn push(&mut self, sample: Sample, truth: &mut Truth) {
        self.waiting.push_back(sample);
        self.settle(truth, false);
    }

    fn settle(&mut self, truth: &mut Truth, end: bool) {
        let newest = self.waiting.back().map_or(0, |s| s.stamp_ns);
        while let Some(s) = self.waiting.front() {
            let covered = truth.newest_ns().is_some_and(|t| t >= s.stamp_ns);
            if !(end || covered || s.stamp_ns + Self::MAX_WAIT_NS < newest) {
                break;
            }
            let s = self.waiting.pop_front().expect("front exists");
            self.take(&s, truth);
        }
        // Truth is kept from the oldest sample still to come: the one waiting, else the newest
        // taken (samples come in stamp order).
        let oldest = self
            .waiting
            .front()
            .map(|s| s.stamp_ns)
            .or(self.last_taken_ns);
        if let (false, Some(oldest)) = (self.keep_truth, oldest) {
            truth.forget_before(oldest);
        }
    }

    fn take(&mut self, s: &Sample, truth: &mut Truth) {
        self.last_taken_ns = Some(s.stamp_ns);
        if !self.started {
            self.started = true;
            self.zero = truth.at(s.stamp_ns);
        }
        self.samples += 1;
        self.flagged.marker_lost += s.flags.marker_lost as usize;
        self.flagged.handover += s.flags.handover as usize;
        self.flagged.imu_gap += s.flags.imu_gap as usize;
        let t = self.zero.and_then(|z| Some(truth.at(s.stamp_ns)? - z));
        if let Some(t) = t {
            self.truth_peak = Some(self.truth_peak.map_or(t, |p| p.max(t)));
        }
        self.exact.add(s.exact_m, t);
        self.paper.add(s.paper_m, t);
        self.vision.add(s.vision_m, t);
    }

    /// Sums what still waits and reports.
    pub fn finish(mut self, truth: &mut Truth, counts: &Counts) -> Report {
        self.settle(truth, true);
        let peak = self.truth_peak;
        Report {
            samples: self.samples,
            truth_peak_mm: peak.map(|p| p * 1e3),
            exact: self.exact.errors(peak),
            paper: self.paper.errors(peak),
            vision: self.vision.errors(peak),
            counts: counts.clone(),
            flagged: self.flagged,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_transport::messages::{Header, Point, Pose, Quaternion, Time, encode};

    fn pose(stamp_ns: u64, z: f64) -> Vec<u8> {
        encode(&PoseStamped {
            header: Header {
                stamp: Time::from_nanoseconds(stamp_ns),
                frame_id: "world".into(),
            },
            pose: Pose {
                position: Point { x: 0.0, y: 0.0, z },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        })
    }

    fn sample(stamp_ns: u64, exact: Option<f64>) -> Sample {
        Sample {
            stamp_ns,
            exact_m: exact,
            paper_m: None,
            vision_m: None,
            markers: 5,
            flags: bumpstop_monitor::decoupling::Flags {
                marker_lost: exact.is_none(),
                ..Default::default()
            },
        }
    }

    #[test]
    fn the_running_comparison_sums_what_the_whole_run_would_and_forgets_truth_behind_it() {
        // Truth at 1 kHz, 0.1 s ahead of the samples (100 Hz): z = 1 + 0.01·t; the samples
        // read the displacement 2 mm high, every tenth lost.
        let z = |ns: u64| 1.0 + 0.01 * ns as f64 * 1e-9;
        let mut truth = Truth::default();
        let mut running = Comparison::default();
        let mut largest = 0;
        let (frames, step) = (6_000u64, 10_000_000u64);
        for t in (0..100_000_000).step_by(1_000_000) {
            truth.push(&pose(t, z(t)));
        }
        for k in 0..frames {
            let stamp = k * step;
            for j in 0..10 {
                let t = stamp + 100_000_000 + j * 1_000_000;
                truth.push(&pose(t, z(t)));
            }
            let value = (k % 10 != 3).then(|| z(stamp) - z(0) + 0.002);
            running.push(sample(stamp, value), &mut truth);
            largest = largest.max(truth.len());
        }
        assert!(largest < 200, "truth kept: {largest} poses");
        let report = running.finish(&mut truth, &Counts::default());
        assert_eq!(report.samples, frames as usize);
        assert_eq!(report.flagged.marker_lost, frames as usize / 10);
        let exact = report.exact.expect("errors");
        assert_eq!(exact.samples, frames as usize * 9 / 10);
        assert!((exact.rms_error_mm - 2.0).abs() < 1e-6, "{exact:?}");
        let truth_peak = report.truth_peak_mm.expect("truth");
        // The last lost sample is frame 5993; the peak is 2 mm above truth's at the last frame.
        assert!(
            (truth_peak - 0.01 * 59.99 * 1e3).abs() < 1e-6,
            "{truth_peak}"
        );
        assert!((exact.peak_error_mm - 2.0).abs() < 1e-6, "{exact:?}");
    }

    #[test]
    fn a_comparison_of_a_whole_run_leaves_truth_whole() {
        let mut truth = Truth::default();
        for k in 0..1_000u64 {
            truth.push(&pose(k * 1_000_000, 1.0));
        }
        let samples: Vec<Sample> = (0..100u64)
            .map(|k| sample(k * 10_000_000, Some(0.0)))
            .collect();
        let report = compare(&samples, &mut truth, &Counts::default());
        assert_eq!(report.exact.expect("errors").samples, 100);
        assert_eq!(truth.len(), 1_000, "callers read truth after comparing");
    }

    #[test]
    fn samples_without_truth_count_their_flags_and_wait_no_longer_than_the_limit() {
        let mut truth = Truth::default();
        let mut running = Comparison::default();
        for k in 0..2_000u64 {
            running.push(sample(k * 10_000_000, Some(0.0)), &mut truth);
        }
        // 5 s at 100 Hz wait; the rest were summed without truth.
        assert!(running.waiting.len() <= 501, "{}", running.waiting.len());
        let report = running.finish(&mut truth, &Counts::default());
        assert_eq!(report.samples, 2_000);
        assert!(report.exact.is_none() && report.truth_peak_mm.is_none());
    }
}
