//! Marker tracks across frames: each stereo marker joins the track whose last image position
//! and disparity it is nearest (a cone moves a few pixels a frame at 90 Hz), or starts a new
//! one; a track not seen for a few frames ends. The decoupling keeps what it needs of each
//! track's past itself.

use super::stereo::StereoMarker;

/// One observation of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Stamp of the frame, ns.
    pub stamp_ns: u64,
    /// The stereo marker seen.
    pub marker: StereoMarker,
}

/// A marker followed over frames.
#[derive(Debug, Clone)]
pub struct Track {
    /// Id, unique within its tracker; ids increase in order of creation.
    pub id: u64,
    last: Observation,
    /// Frames in a row the track has gone unseen (0: seen in the newest frame).
    pub missed: u32,
    /// Frames seen in all.
    pub seen: u64,
}

impl Track {
    /// The newest observation.
    pub fn last(&self) -> &Observation {
        &self.last
    }
}

/// Tracking settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSettings {
    /// Largest image motion between frames, pixels.
    pub gate_px: f64,
    /// Largest relative disparity change between frames.
    pub disparity_gate: f64,
    /// Frames a track may go unseen before it ends.
    pub max_missed: u32,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            gate_px: 15.0,
            disparity_gate: 0.2,
            max_missed: 3,
        }
    }
}

/// The set of live tracks.
#[derive(Debug, Default)]
pub struct Tracker {
    /// The tracking settings.
    pub settings: TrackerSettings,
    /// The live tracks.
    pub tracks: Vec<Track>,
    next_id: u64,
}

impl Tracker {
    /// A tracker with `settings` and no tracks.
    pub fn new(settings: TrackerSettings) -> Self {
        Self {
            settings,
            tracks: Vec::new(),
            next_id: 0,
        }
    }

    /// Adds one frame's markers; returns the ids of the tracks that ended.
    pub fn update(&mut self, stamp_ns: u64, markers: &[StereoMarker]) -> Vec<u64> {
        let s = self.settings;
        let mut pairs = Vec::new();
        for (ti, t) in self.tracks.iter().enumerate() {
            let last = t.last().marker;
            for (mi, m) in markers.iter().enumerate() {
                let moved = (m.left.u - last.left.u).hypot(m.left.v - last.left.v);
                let dd = (m.disparity_px - last.disparity_px).abs() / last.disparity_px;
                if moved <= s.gate_px * (1 + t.missed) as f64 && dd <= s.disparity_gate {
                    pairs.push((moved, ti, mi));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut track_used = vec![false; self.tracks.len()];
        let mut marker_used = vec![false; markers.len()];
        for (_, ti, mi) in pairs {
            if track_used[ti] || marker_used[mi] {
                continue;
            }
            track_used[ti] = true;
            marker_used[mi] = true;
            let t = &mut self.tracks[ti];
            t.last = Observation {
                stamp_ns,
                marker: markers[mi],
            };
            t.missed = 0;
            t.seen += 1;
        }
        for (ti, t) in self.tracks.iter_mut().enumerate() {
            if !track_used[ti] {
                t.missed += 1;
            }
        }
        let mut ended = Vec::new();
        self.tracks.retain(|t| {
            let keep = t.missed <= s.max_missed;
            if !keep {
                ended.push(t.id);
            }
            keep
        });
        for (mi, m) in markers.iter().enumerate() {
            if !marker_used[mi] {
                self.tracks.push(Track {
                    id: self.next_id,
                    last: Observation {
                        stamp_ns,
                        marker: *m,
                    },
                    missed: 0,
                    seen: 1,
                });
                self.next_id += 1;
            }
        }
        ended
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::Blob;

    fn marker(u: f64, v: f64, d: f64) -> StereoMarker {
        let blob = |u| Blob {
            u,
            v,
            area: 100,
            bbox: [0, 0, 1, 1],
        };
        StereoMarker {
            left: blob(u),
            right: blob(u - d),
            disparity_px: d,
            position_m: [0.0, 0.0, 185.0 / d],
        }
    }

    #[test]
    fn markers_keep_their_track_and_tracks_end_when_unseen() {
        let mut t = Tracker::new(TrackerSettings::default());
        t.update(0, &[marker(500.0, 350.0, 17.0), marker(200.0, 330.0, 12.0)]);
        let ids: Vec<u64> = t.tracks.iter().map(|t| t.id).collect();
        assert_eq!(ids, [0, 1]);
        // Both move a little; a new one appears.
        t.update(
            1,
            &[
                marker(203.0, 331.0, 12.2),
                marker(503.0, 352.0, 17.3),
                marker(100.0, 300.0, 6.0),
            ],
        );
        assert_eq!(t.tracks.len(), 3);
        assert_eq!(t.tracks[0].last().marker.left.u, 503.0);
        assert_eq!(t.tracks[1].last().marker.left.u, 203.0);
        assert_eq!(t.tracks[2].id, 2);
        // Track 0 leaves the view: it ends after 4 frames unseen.
        for k in 2..6 {
            let ended = t.update(k, &[marker(206.0, 332.0, 12.4), marker(101.0, 300.0, 6.0)]);
            assert_eq!(ended, if k == 5 { vec![0] } else { vec![] }, "frame {k}");
        }
        assert_eq!(t.tracks.iter().map(|t| t.id).collect::<Vec<_>>(), [1, 2]);
    }
}
