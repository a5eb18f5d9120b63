//! The road as MuJoCo height fields: tiles of [`TILE_M`], each at every level of detail of
//! [`ROAD_STRIDES`], so that a renderer draws each at the detail its distance needs.

use std::fmt::Write;

use super::f;
use crate::Scenario;

/// Length of a road tile (m): the road is drawn as tiles, so that a renderer draws each at the
/// detail its distance needs.
pub const TILE_M: f64 = 10.0;

/// The road's levels of detail: every how many profile samples each copy of a tile keeps.
/// Level 0 is the profile itself.
pub const ROAD_STRIDES: [usize; 4] = [1, 4, 10, 40];

/// Geom group of the tiles' coarser copies: hidden in MuJoCo's viewer, which shows level 0.
pub const COARSE_GROUP: usize = 4;

/// A random profile as MuJoCo height fields, one tile per [`TILE_M`] of road, each at every
/// level of detail of [`ROAD_STRIDES`]: rows across the road
/// at −w/2, −t/2, 0, t/2, w/2 (each track runs exactly along a row), columns at the profile's
/// samples, so the visible surface is the one the tires feel. Between the tracks the surface
/// blends linearly; outside them it holds the track's height. Neighbouring tiles share their
/// edge column.
#[derive(Default)]
pub(super) struct RoadTiles {
    tiles: Vec<Tile>,
    /// Length of the whole road (m), over which the asphalt's texture repeats 400 times.
    length_m: f64,
}

struct Tile {
    /// Name of the tile's height field and geom.
    name: String,
    level: usize,
    nrow: usize,
    ncol: usize,
    /// Normalised to [0, 1] as MuJoCo stores it, row-major.
    elevation: Vec<f64>,
    lowest_m: f64,
    span_m: f64,
    x_range_m: (f64, f64),
}

/// Name of road tile `k`'s height field and geom at level of detail `level`.
pub fn road_tile(level: usize, k: usize) -> String {
    format!("road_{level}_{k}")
}

impl RoadTiles {
    pub(super) fn new(s: &Scenario, p: &crate::road::RandomProfile) -> Self {
        let (w, t) = (s.scene.road_width_m / 2.0, s.vehicle.track_m / 2.0);
        let ys = [-w, -t, 0.0, t, w];
        let n = p.left_m.len();
        let height = |y: f64, i: usize| {
            let u = ((y + t) / (2.0 * t)).clamp(0.0, 1.0);
            p.right_m[i] * (1.0 - u) + p.left_m[i] * u
        };
        let dx = p.step_m;
        let coarsest = ROAD_STRIDES[ROAD_STRIDES.len() - 1];
        let per_tile = ((TILE_M / dx).round() as usize).max(coarsest);
        let mut tiles = Vec::new();
        let mut start = 0;
        let mut k = 0;
        while start + 1 < n {
            let end = (start + per_tile).min(n - 1);
            for (level, &stride) in ROAD_STRIDES.iter().enumerate() {
                let mut columns: Vec<usize> = (start..=end).step_by(stride).collect();
                if columns.last() != Some(&end) {
                    columns.push(end);
                }
                let raw: Vec<f64> = ys
                    .iter()
                    .flat_map(|&y| columns.iter().map(move |&i| height(y, i)))
                    .collect();
                let (lo, hi) = raw
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
                let span = (hi - lo).max(1e-6);
                tiles.push(Tile {
                    name: road_tile(level, k),
                    level,
                    nrow: ys.len(),
                    ncol: columns.len(),
                    elevation: raw.iter().map(|v| (v - lo) / span).collect(),
                    lowest_m: lo,
                    span_m: span,
                    x_range_m: (p.start_m + start as f64 * dx, p.start_m + end as f64 * dx),
                });
            }
            start = end;
            k += 1;
        }
        Self {
            tiles,
            length_m: p.end_m() - p.start_m,
        }
    }

    /// Whether there is no road profile (the road is a flat box).
    pub(super) fn is_empty(&self) -> bool {
        self.tiles.is_empty()
    }

    pub(super) fn write_assets(&self, x: &mut String, road_width_m: f64) {
        for t in &self.tiles {
            let data: Vec<String> = t.elevation.iter().map(|v| format!("{v:.6}")).collect();
            let length = t.x_range_m.1 - t.x_range_m.0;
            let _ = writeln!(
                x,
                "    <hfield name=\"{}\" nrow=\"{}\" ncol=\"{}\" size=\"{} {} {} 0.05\" elevation=\"{}\"/>",
                t.name,
                t.nrow,
                t.ncol,
                f(length / 2.0),
                f(road_width_m / 2.0),
                f(t.span_m),
                data.join(" ")
            );
            // The texture's repeats spread over the tiles as over the whole road.
            let _ = writeln!(
                x,
                "    <material name=\"{}\" texture=\"asphalt\" texrepeat=\"{} 2\"/>",
                t.name,
                f(400.0 * length / self.length_m)
            );
        }
    }

    pub(super) fn write_geoms(&self, x: &mut String) {
        for t in &self.tiles {
            let group = if t.level > 0 { COARSE_GROUP } else { 0 };
            let _ = writeln!(
                x,
                "    <geom name=\"{}\" type=\"hfield\" hfield=\"{}\" pos=\"{} 0 {}\" material=\"{}\" group=\"{group}\"/>",
                t.name,
                t.name,
                f((t.x_range_m.0 + t.x_range_m.1) / 2.0),
                f(t.lowest_m),
                t.name
            );
        }
    }
}
