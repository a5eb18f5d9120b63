//! Each decoupled frame's cone tips, with their tracks and the methods measuring by them,
//! kept when a live view asks for them.

use std::collections::BTreeSet;

use serde::Serialize;

use crate::vision::StereoMarker;
use crate::{Monitor, Waiting};

/// One decoupled frame's cone tips as each eye saw them (image pixels), with the track of each
/// tip the stereo matching paired: what a live view draws on the images.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameMarkers {
    /// Stamp of the stereo pair, ns.
    pub stamp_ns: u64,
    /// Per eye (left, right): every tip detected, in image pixels.
    pub eyes: [Vec<MarkedTip>; 2],
    /// Whether a filter handed its reference over to other markers at this frame.
    pub handover: bool,
}

/// A detected tip in one eye.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarkedTip {
    /// Column, pixels.
    pub u: f64,
    /// Row, pixels.
    pub v: f64,
    /// The track it belongs to, when the stereo matching paired it.
    pub track: Option<u64>,
    /// Which methods measure by its track.
    pub used: UsedBy,
}

/// Which methods measure the displacement by a track.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct UsedBy {
    /// `exact`'s filter holds a state for it.
    pub exact: bool,
    /// `vision`'s filter holds a state for it.
    pub vision: bool,
    /// It is `paper`'s main marker.
    pub paper: bool,
}

impl FrameMarkers {
    /// The tips of `eyes` (as detected), each given the track of the stereo marker whose
    /// rectified tip lies nearest it (within [`Self::MATCH_PX`]) and the methods `used` says
    /// measure by that track.
    pub fn of(
        stamp_ns: u64,
        eyes: [&[crate::vision::Blob]; 2],
        markers: &[crate::vision::StereoMarker],
        track_ids: &[Option<u64>],
        used: &dyn Fn(u64) -> UsedBy,
        handover: bool,
    ) -> Self {
        let eye = |k: usize| {
            eyes[k]
                .iter()
                .map(|b| {
                    let track = markers
                        .iter()
                        .zip(track_ids)
                        .filter_map(|(m, &id)| {
                            let t = if k == 0 { m.left } else { m.right };
                            Some(((t.u - b.u).hypot(t.v - b.v), id?))
                        })
                        .filter(|(d, _)| *d <= Self::MATCH_PX)
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .map(|(_, id)| id);
                    MarkedTip {
                        u: b.u,
                        v: b.v,
                        track,
                        used: track.map(used).unwrap_or_default(),
                    }
                })
                .collect()
        };
        Self {
            stamp_ns,
            eyes: [eye(0), eye(1)],
            handover,
        }
    }

    /// How far a detected tip may lie from its rectified position and still be named by its
    /// track, pixels (the lens's distortion moves tips by less near the centre).
    pub const MATCH_PX: f64 = 6.0;
}

impl Monitor {
    /// Keeps each decoupled frame's tips from now on, for [`Self::take_frame_markers`] (a live
    /// view draws them on the images).
    pub fn keep_frame_markers(&mut self) {
        self.frame_markers.get_or_insert_with(Vec::new);
    }

    /// The frames' tips kept since the last call (none unless [`Self::keep_frame_markers`]).
    pub fn take_frame_markers(&mut self) -> Vec<FrameMarkers> {
        self.frame_markers
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// Keeps the tips of the pair `w` just decoupled (`markers`: its stereo markers), when
    /// asked to.
    pub(crate) fn log_frame_markers(
        &mut self,
        w: &Waiting,
        markers: &[StereoMarker],
        handover: bool,
    ) {
        let Some(log) = self.frame_markers.as_mut() else {
            return;
        };
        // The track each marker joined (or began) in this frame.
        let track_ids: Vec<Option<u64>> = markers
            .iter()
            .map(|m| {
                self.tracker
                    .tracks
                    .iter()
                    .find(|t| t.missed == 0 && t.last().marker == *m)
                    .map(|t| t.id)
            })
            .collect();
        let (exact, vision): (BTreeSet<u64>, BTreeSet<u64>) = (
            self.exact.marker_ids().collect(),
            self.vision.marker_ids().collect(),
        );
        let main = self.paper.main_marker();
        log.push(FrameMarkers::of(
            w.stamp_ns,
            [&w.left, &w.right],
            markers,
            &track_ids,
            &|id| UsedBy {
                exact: exact.contains(&id),
                vision: vision.contains(&id),
                paper: main == Some(id),
            },
            handover,
        ));
    }
}
