//! The monitor's displacement against the simulator's truth (`<ns>/truth/camera_pose`): peak and
//! RMS error per method, and the flags it raised.

use bumpstop_sensors::messages::{PoseStamped, decode};
use serde::Serialize;

use super::{Counts, Sample};

/// One method's error against truth.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MethodErrors {
    pub samples: usize,
    pub peak_mm: f64,
    pub peak_error_mm: f64,
    pub rms_error_mm: f64,
}

/// A monitor run against truth.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub samples: usize,
    pub truth_peak_mm: Option<f64>,
    pub exact: Option<MethodErrors>,
    pub paper: Option<MethodErrors>,
    pub vision: Option<MethodErrors>,
    pub counts: Counts,
    pub flagged: FlagCounts,
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct FlagCounts {
    pub marker_lost: usize,
    pub handover: usize,
    pub imu_gap: usize,
}

/// Truth heights of the rig by stamp.
#[derive(Debug, Default)]
pub struct Truth {
    poses: Vec<(u64, f64)>,
    /// Whether `poses` is out of stamp order (poses usually arrive in order).
    unsorted: bool,
}

impl Truth {
    pub fn push(&mut self, bytes: &[u8]) {
        if let Ok(p) = decode::<PoseStamped>(bytes) {
            let stamp = p.header.stamp.nanoseconds();
            self.unsorted |= self.poses.last().is_some_and(|l| l.0 > stamp);
            self.poses.push((stamp, p.pose.position.z));
        }
    }

    /// Height at a stamp, linearly interpolated.
    pub fn at(&mut self, stamp_ns: u64) -> Option<f64> {
        if self.unsorted {
            self.poses.sort_by_key(|p| p.0);
            self.unsorted = false;
        }
        let i = self.poses.partition_point(|p| p.0 < stamp_ns);
        let (s1, z1) = *self.poses.get(i)?;
        if s1 == stamp_ns || i == 0 {
            return (s1 == stamp_ns).then_some(z1);
        }
        let (s0, z0) = self.poses[i - 1];
        Some(z0 + (z1 - z0) * (stamp_ns - s0) as f64 / (s1 - s0) as f64)
    }
}

/// Compares the samples with truth (displacement from the first sample's stamp).
pub fn compare(samples: &[Sample], truth: &mut Truth, counts: &Counts) -> Report {
    let mut flagged = FlagCounts::default();
    for s in samples {
        flagged.marker_lost += s.flags.marker_lost as usize;
        flagged.handover += s.flags.handover as usize;
        flagged.imu_gap += s.flags.imu_gap as usize;
    }
    let zero = samples.first().and_then(|s| truth.at(s.stamp_ns));
    let truth_dz: Vec<Option<f64>> = samples
        .iter()
        .map(|s| Some(truth.at(s.stamp_ns)? - zero?))
        .collect();
    let truth_peak = truth_dz.iter().flatten().copied().reduce(f64::max);
    let errors = |get: fn(&Sample) -> Option<f64>| -> Option<MethodErrors> {
        let pairs: Vec<(f64, f64)> = samples
            .iter()
            .zip(&truth_dz)
            .filter_map(|(s, t)| Some((get(s)?, (*t)?)))
            .collect();
        if pairs.is_empty() {
            return None;
        }
        let peak = pairs.iter().map(|p| p.0).fold(f64::MIN, f64::max);
        let rms =
            (pairs.iter().map(|p| (p.0 - p.1).powi(2)).sum::<f64>() / pairs.len() as f64).sqrt();
        Some(MethodErrors {
            samples: pairs.len(),
            peak_mm: peak * 1e3,
            peak_error_mm: (peak - truth_peak?) * 1e3,
            rms_error_mm: rms * 1e3,
        })
    };
    Report {
        samples: samples.len(),
        truth_peak_mm: truth_peak.map(|p| p * 1e3),
        exact: errors(|s| s.exact_m),
        paper: errors(|s| s.paper_m),
        vision: errors(|s| s.vision_m),
        counts: counts.clone(),
        flagged,
    }
}
