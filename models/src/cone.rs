//! The road cones the monitor tracks (paper Fig. 5): their shape, which the scene builds
//! (`mjcf.rs`), and what it means for the tip silhouette's area centroid.

/// The scene's cone design: an orange frustum, base radius 0.18 m per 0.7 m of height, top
/// radius 0.02 m, with a white band over it from 0.45 to 0.7 of the height, standing
/// [`BAND_PROUD_M`] proud of the cone.
pub fn base_radius_m(cone_height_m: f64) -> f64 {
    0.18 * cone_height_m / 0.7
}
/// Radius of the scene cone's top, m.
pub const TOP_RADIUS_M: f64 = 0.02;
/// The band's bottom and top, as fractions of the cone's height.
pub const BAND: [f64; 2] = [0.45, 0.7];
/// How far the white band stands out from the cone's surface, m.
pub const BAND_PROUD_M: f64 = 0.004;

/// The cone's radius at height `z` above its base.
pub fn radius_at(cone_height_m: f64, z: f64) -> f64 {
    let r = base_radius_m(cone_height_m);
    r + (TOP_RADIUS_M - r) * z / cone_height_m
}

/// The orange tip of the cones, the part above the white band: a frustum. Default: the
/// scene's 0.7 m cone; [`ConeTip::scaled`] for other heights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeTip {
    /// Radius at the tip's bottom (the top of the white band), m.
    pub bottom_radius_m: f64,
    /// Radius at the tip's top, m.
    pub top_radius_m: f64,
    /// Height of the tip, m.
    pub height_m: f64,
}

impl Default for ConeTip {
    fn default() -> Self {
        Self::scaled(0.7)
    }
}

/// Height above its base of the scene cone's centre of mass (a solid frustum): where MuJoCo
/// puts a mesh geom's frame, so `geom_pos` minus this is the base.
pub fn mesh_centre_height_m(cone_height_m: f64) -> f64 {
    let (h, r0, r1) = (cone_height_m, base_radius_m(cone_height_m), TOP_RADIUS_M);
    h * (r0 * r0 + 2.0 * r0 * r1 + 3.0 * r1 * r1) / (4.0 * (r0 * r0 + r0 * r1 + r1 * r1))
}

impl ConeTip {
    /// The scene's cone design at `cone_height_m`.
    pub fn scaled(cone_height_m: f64) -> Self {
        let h = cone_height_m;
        Self {
            bottom_radius_m: radius_at(h, BAND[1] * h),
            top_radius_m: TOP_RADIUS_M,
            height_m: (1.0 - BAND[1]) * h,
        }
    }

    /// Height of the tip silhouette's area centroid above the tip's bottom, seen from
    /// `elevation` rad above the horizon (orthographic: the cone is small against its range):
    /// the silhouette is the hull of the bottom and top circles' ellipses, column by column.
    pub fn centroid_height(&self, elevation: f64) -> f64 {
        const COLUMNS: usize = 400;
        const LEVELS: usize = 100;
        let (r0, r1, h) = (self.bottom_radius_m, self.top_radius_m, self.height_m);
        let (c, s) = (elevation.cos(), elevation.sin());
        let (mut area, mut moment) = (0.0, 0.0);
        for i in 0..COLUMNS {
            let u = -r0 + (i as f64 + 0.5) * 2.0 * r0 / COLUMNS as f64;
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for k in 0..=LEVELS {
                let z = h * k as f64 / LEVELS as f64;
                let r = r0 + (r1 - r0) * z / h;
                if u.abs() <= r {
                    let half = s * (r * r - u * u).sqrt();
                    lo = lo.min(z * c - half);
                    hi = hi.max(z * c + half);
                }
            }
            if hi > lo {
                area += hi - lo;
                moment += (hi * hi - lo * lo) / 2.0;
            }
        }
        // Image height back to height on the axis.
        moment / area / c
    }

    /// How far the centroid's apparent height drops per unit sine of the line of sight's
    /// depression, metres (≈ 0.029 m for the 0.7 m cone): seen more from above as the car
    /// nears, the bottom ellipse widens the silhouette downwards.
    pub fn centroid_drop_m(&self) -> f64 {
        let e: f64 = 0.08;
        (self.centroid_height(0.0) - self.centroid_height(e)) / e.sin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tip_centroid_drops_as_the_cone_is_seen_from_above() {
        let tip = ConeTip::default();
        assert!((tip.bottom_radius_m - 0.068).abs() < 1e-12, "{tip:?}");
        // Side on: the frustum's trapezoid, centroid h·(r0 + 2·r1)/(3·(r0 + r1)).
        let (r0, r1, h) = (tip.bottom_radius_m, tip.top_radius_m, tip.height_m);
        let trapezoid = h * (r0 + 2.0 * r1) / (3.0 * (r0 + r1));
        assert!((tip.centroid_height(0.0) - trapezoid).abs() < 2e-4);
        let beta = tip.centroid_drop_m();
        assert!((0.02..0.04).contains(&beta), "{beta}");
        // Linear in the sine over the depressions the camera sees cones at (0.03–0.12 rad).
        for e in [0.03f64, 0.12] {
            let drop = tip.centroid_height(0.0) - tip.centroid_height(e);
            assert!((drop / e.sin() - beta).abs() < 0.05 * beta, "{e}: {drop}");
        }
        assert!((ConeTip::scaled(1.4).centroid_drop_m() - 2.0 * beta).abs() < 0.1 * beta);
    }
}
