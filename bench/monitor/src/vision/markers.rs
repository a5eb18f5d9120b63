//! Marker segmentation: the orange road cones of the scene (paper Fig. 5), each with a white
//! band. Colour threshold, morphological opening, connected components (OpenCV); a cone's
//! marker is the area centroid of its orange tip — the component directly above the band — in
//! pixel coordinates with pixel centres at integers (the convention of CameraInfo).
//!
//! The threshold is a test on the RGB bytes in Rust: a cone's orange keeps its hue under any
//! lighting (g/r ≈ 0.42, b ≈ 0), which excludes the yellow bump, the white band, road, grass and
//! sky; that is several times cheaper than converting the frame to HSV first. A coarse pass
//! (every second pixel of every second row) finds the 16-pixel tiles that hold orange; only
//! they get the full-resolution mask, and morphology and components run per region of such
//! tiles (the same blobs in a fraction of the time:
//! docs/results/2026-12-22-constants.md#marker-segmentation).

use opencv::core::{self, Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;

pub use bumpstop_models::cone::ConeTip;

/// A cone tip found in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Area centroid, pixels (column, row).
    pub u: f64,
    /// Row of the area centroid, pixels.
    pub v: f64,
    /// Area of the tip, pixels.
    pub area: u32,
    /// Bounding box: left, top, width, height.
    pub bbox: [i32; 4],
}

/// What can go wrong in segmentation.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// The image buffer's length does not match its size as rgb8.
    #[error("image {width}x{height} with {bytes} bytes: expected {expected} bytes of rgb8")]
    Size {
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
        /// Bytes the image holds.
        bytes: usize,
        /// Bytes rgb8 needs at that size.
        expected: usize,
    },
    /// The camera info does not describe a usable stereo pair.
    #[error("{0}")]
    Calibration(String),
    /// An OpenCV call failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Segmentation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSettings {
    /// Smallest tip area, pixels (smaller tips are too far for useful depth).
    pub min_area: u32,
    /// Largest gap between a tip and the band's lower orange part, as a fraction of the tip's height.
    pub band_gap: f64,
}

impl Default for MarkerSettings {
    fn default() -> Self {
        Self {
            min_area: 20,
            band_gap: 0.8,
        }
    }
}

/// Whether an RGB pixel is cone orange.
#[inline]
pub fn is_orange(r: u8, g: u8, b: u8) -> bool {
    let (r, g, b) = (r as u16, g as u16, b as u16);
    r >= 90 && 4 * g >= r && 100 * g <= 65 * r && 10 * b <= 3 * r
}

/// That `rgb` holds `width` × `height` rgb8 pixels.
fn check_size(rgb: &[u8], width: u32, height: u32) -> Result<(), VisionError> {
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected {
        return Err(VisionError::Size {
            width,
            height,
            bytes: rgb.len(),
            expected,
        });
    }
    Ok(())
}

/// Side of the tiles the coarse search marks, pixels.
const TILE: usize = 16;

/// The orange mask where it matters and the regions (rows r0..r1, columns c0..c1) that hold
/// orange. A coarse pass tests every second pixel of every second row (any blob the 3×3
/// opening keeps is at least 3 pixels across, so it is hit) and marks 16-pixel tiles; the
/// marked tiles and their neighbours get the full-resolution mask, and each connected group of
/// them is one region, at least a tile of non-orange margin around every hit. Elsewhere the
/// mask is 0, as the full test would leave it.
#[allow(clippy::type_complexity)]
fn orange_regions(
    rgb: &[u8],
    width: u32,
    height: u32,
) -> Result<(Vec<u8>, Vec<[usize; 4]>), VisionError> {
    check_size(rgb, width, height)?;
    let tiles = Tiles::new(width as usize, height as usize);
    let hit = tiles.coarse_hits(rgb);
    // Grow by a tile, then fill the mask there.
    let marked = tiles.grown(&hit);
    let mask = tiles.fine_mask(rgb, &marked);
    let mut regions = tiles.connected_groups(&marked);
    merge_overlapping(&mut regions);
    Ok((mask, regions))
}

/// The image cut into [`TILE`]-pixel tiles: its size in pixels and in tiles, row-major tile
/// indices.
#[derive(Debug, Clone, Copy)]
struct Tiles {
    /// Image width and height, pixels.
    w: usize,
    h: usize,
    /// Tiles across and down (the last ones may be partial).
    tw: usize,
    th: usize,
}

impl Tiles {
    /// The tiling of a `w` × `h` image.
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            tw: w.div_ceil(TILE),
            th: h.div_ceil(TILE),
        }
    }

    /// Per tile, whether the coarse pass (every second pixel of every second row) found orange
    /// in it.
    fn coarse_hits(&self, rgb: &[u8]) -> Vec<bool> {
        let Self { w, h, tw, th } = *self;
        let mut hit = vec![false; tw * th];
        for v in (0..h).step_by(2) {
            let row = &rgb[v * w * 3..(v + 1) * w * 3];
            for u in (0..w).step_by(2) {
                let p = &row[u * 3..u * 3 + 3];
                if is_orange(p[0], p[1], p[2]) {
                    hit[(v / TILE) * tw + u / TILE] = true;
                }
            }
        }
        hit
    }

    /// The tiles `hit` and their eight neighbours: where a blob found by the coarse pass may
    /// reach.
    fn grown(&self, hit: &[bool]) -> Vec<bool> {
        let Self { tw, th, .. } = *self;
        let mut marked = vec![false; tw * th];
        for ty in 0..th {
            for tx in 0..tw {
                if hit[ty * tw + tx] {
                    for y in ty.saturating_sub(1)..(ty + 2).min(th) {
                        for x in tx.saturating_sub(1)..(tx + 2).min(tw) {
                            marked[y * tw + x] = true;
                        }
                    }
                }
            }
        }
        marked
    }

    /// The full-resolution orange mask (255 orange, 0 not) inside the `marked` tiles, 0
    /// elsewhere.
    fn fine_mask(&self, rgb: &[u8], marked: &[bool]) -> Vec<u8> {
        let Self { w, h, tw, th } = *self;
        let mut mask = vec![0u8; w * h];
        for ty in 0..th {
            for tx in 0..tw {
                if !marked[ty * tw + tx] {
                    continue;
                }
                let (u0, u1) = (tx * TILE, ((tx + 1) * TILE).min(w));
                for v in ty * TILE..((ty + 1) * TILE).min(h) {
                    let src = &rgb[(v * w + u0) * 3..(v * w + u1) * 3];
                    let dst = &mut mask[v * w + u0..v * w + u1];
                    for (m, p) in dst.iter_mut().zip(src.chunks_exact(3)) {
                        *m = if is_orange(p[0], p[1], p[2]) { 255 } else { 0 };
                    }
                }
            }
        }
        mask
    }

    /// Connected groups (8-neighbourhood) of `marked` tiles, each as the pixel rectangle
    /// [r0, r1, c0, c1] of its tiles' bounding box.
    fn connected_groups(&self, marked: &[bool]) -> Vec<[usize; 4]> {
        let Self { w, h, tw, th } = *self;
        let mut seen = vec![false; tw * th];
        let mut regions = Vec::new();
        for start in 0..tw * th {
            if !marked[start] || seen[start] {
                continue;
            }
            let (mut x0, mut x1, mut y0, mut y1) = (tw, 0, th, 0);
            let mut stack = vec![start];
            seen[start] = true;
            while let Some(i) = stack.pop() {
                let (x, y) = (i % tw, i / tw);
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                for (dx, dy) in (-1i64..=1).flat_map(|dx| (-1i64..=1).map(move |dy| (dx, dy))) {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= tw as i64 || ny >= th as i64 {
                        continue;
                    }
                    let j = ny as usize * tw + nx as usize;
                    if marked[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            regions.push([
                y0 * TILE,
                ((y1 + 1) * TILE).min(h),
                x0 * TILE,
                ((x1 + 1) * TILE).min(w),
            ]);
        }
        regions
    }
}

/// Merges regions whose rectangles overlap into their common bounding box until none do, so
/// that no component is seen from two regions.
fn merge_overlapping(regions: &mut Vec<[usize; 4]>) {
    let overlap =
        |a: &[usize; 4], b: &[usize; 4]| a[0] < b[1] && b[0] < a[1] && a[2] < b[3] && b[2] < a[3];
    let mut merged = true;
    while merged {
        merged = false;
        'pairs: for i in 0..regions.len() {
            for j in i + 1..regions.len() {
                if overlap(&regions[i], &regions[j]) {
                    let b = regions.swap_remove(j);
                    let a = &mut regions[i];
                    *a = [
                        a[0].min(b[0]),
                        a[1].max(b[1]),
                        a[2].min(b[2]),
                        a[3].max(b[3]),
                    ];
                    merged = true;
                    break 'pairs;
                }
            }
        }
    }
}

/// Centroid of the mask's pixels inside `bbox` grown by a pixel sideways and upwards through
/// the tip's thin rows (which the opening trimmed) as long as each row above has orange in the
/// box's columns; never downwards, towards the band: the whole tip silhouette.
fn silhouette_centroid(
    mask: &[u8],
    width: u32,
    height: u32,
    bbox: [i32; 4],
) -> Option<(f64, f64, u32)> {
    let [l, t, w, h] = bbox;
    let (u0, u1) = (
        (l - 1).max(0) as usize,
        ((l + w + 1).min(width as i32)) as usize,
    );
    let row = |v: i32| &mask[v as usize * width as usize..][..width as usize][u0..u1];
    let mut top = t;
    while top > 0 && t - top < h && row(top - 1).iter().any(|&m| m != 0) {
        top -= 1;
    }
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0u32);
    for v in top..(t + h).min(height as i32) {
        for (i, &m) in row(v).iter().enumerate() {
            if m != 0 {
                su += (u0 + i) as f64;
                sv += v as f64;
                n += 1;
            }
        }
    }
    (n > 0).then(|| (su / n as f64, sv / n as f64, n))
}

/// The cone tips in an rgb8 image.
pub fn detect(
    rgb: &[u8],
    width: u32,
    height: u32,
    settings: &MarkerSettings,
) -> Result<Vec<Blob>, VisionError> {
    let (raw, regions) = orange_regions(rgb, width, height)?;
    let w = width as usize;
    let kernel = imgproc::get_structuring_element_def(imgproc::MORPH_RECT, Size::new(3, 3))?;
    let mut parts = Vec::new();
    for [r0, r1, c0, c1] in regions {
        let band =
            Mat::new_rows_cols_with_data((r1 - r0) as i32, width as i32, &raw[r0 * w..r1 * w])?;
        let mask = Mat::roi(
            &band,
            core::Rect::new(c0 as i32, 0, (c1 - c0) as i32, (r1 - r0) as i32),
        )?;
        let mut opened = Mat::default();
        imgproc::morphology_ex_def(&mask, &mut opened, imgproc::MORPH_OPEN, &kernel)?;
        let (mut labels, mut stats, mut centroids) =
            (Mat::default(), Mat::default(), Mat::default());
        let n = imgproc::connected_components_with_stats(
            &opened,
            &mut labels,
            &mut stats,
            &mut centroids,
            8,
            core::CV_32S,
        )?;
        for label in 1..n {
            let stat = |k: i32| -> Result<i32, VisionError> { Ok(*stats.at_2d::<i32>(label, k)?) };
            let area = stat(imgproc::CC_STAT_AREA)?;
            if area < 4 {
                continue;
            }
            parts.push(Blob {
                u: *centroids.at_2d::<f64>(label, 0)? + c0 as f64,
                v: *centroids.at_2d::<f64>(label, 1)? + r0 as f64,
                area: area as u32,
                bbox: [
                    stat(imgproc::CC_STAT_LEFT)? + c0 as i32,
                    stat(imgproc::CC_STAT_TOP)? + r0 as i32,
                    stat(imgproc::CC_STAT_WIDTH)?,
                    stat(imgproc::CC_STAT_HEIGHT)?,
                ],
            });
        }
    }
    // A tip has the band's lower orange part just below it, wider, overlapping its columns.
    let tips = parts
        .iter()
        .filter(|tip| {
            if tip.area < settings.min_area {
                return false;
            }
            let [l, t, w, h] = tip.bbox;
            let bottom = t + h;
            let gap = (settings.band_gap * h as f64).ceil() as i32 + 1;
            parts.iter().any(|base| {
                let [bl, bt, bw, _] = base.bbox;
                base.area > tip.area
                    && bt >= bottom
                    && bt <= bottom + gap
                    && bl <= l
                    && bl + bw >= l + w
                    && base.u > l as f64
                    && base.u < (l + w) as f64
                    && bt > t
            })
        })
        .filter_map(|tip| {
            // The tip's bounding box ends at the band: only the tip's own pixels are in it.
            let (u, v, area) = silhouette_centroid(&raw, width, height, tip.bbox)?;
            Some(Blob { u, v, area, ..*tip })
        })
        .collect();
    Ok(tips)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_orange_is_told_from_the_bump_the_band_road_grass_and_sky() {
        for (rgb, orange) in [
            ([255, 107, 0], true),
            ([150, 63, 0], true),
            ([240, 200, 30], false),
            ([240, 240, 240], false),
            ([90, 90, 90], false),
            ([40, 90, 30], false),
            ([170, 200, 235], false),
        ] {
            assert_eq!(is_orange(rgb[0], rgb[1], rgb[2]), orange, "{rgb:?}");
        }
    }

    #[test]
    fn the_coarse_search_masks_every_blob_the_opening_could_keep() {
        // Orange rectangles, 3 to 9 pixels across, anywhere (tile borders included), on grey.
        let (w, h) = (640u32, 480u32);
        let mut img = vec![90u8; (w * h * 3) as usize];
        let mut state = 7u64;
        let mut next = |n: u64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % n
        };
        for _ in 0..60 {
            let (bw, bh) = (3 + next(7) as u32, 3 + next(7) as u32);
            let (u0, v0) = (next((w - bw) as u64) as u32, next((h - bh) as u64) as u32);
            for v in v0..v0 + bh {
                for u in u0..u0 + bw {
                    img[((v * w + u) * 3) as usize..][..3].copy_from_slice(&[255, 107, 0]);
                }
            }
        }
        let (mask, regions) = orange_regions(&img, w, h).unwrap();
        // The whole frame tested pixel by pixel gives the same mask.
        let full: Vec<u8> = img
            .chunks_exact(3)
            .map(|p| if is_orange(p[0], p[1], p[2]) { 255 } else { 0 })
            .collect();
        assert!(mask == full);
        for (i, a) in regions.iter().enumerate() {
            for b in &regions[i + 1..] {
                assert!(
                    !(a[0] < b[1] && b[0] < a[1] && a[2] < b[3] && b[2] < a[3]),
                    "{a:?} overlaps {b:?}"
                );
            }
        }
    }

    #[test]
    fn a_drawn_banded_cone_gives_its_tip_centroid() {
        // A 9-wide, 12-high tip triangle above a 3-row white band and a wider base.
        let (w, h) = (40u32, 40u32);
        let mut img = vec![0u8; (w * h * 3) as usize];
        let mut paint = |u: u32, v: u32, c: [u8; 3]| {
            img[((v * w + u) * 3) as usize..][..3].copy_from_slice(&c);
        };
        let mut sum = (0.0, 0.0, 0.0);
        for v in 10..22u32 {
            let half = (v - 10) / 3;
            for u in 20 - half..=20 + half {
                paint(u, v, [255, 107, 0]);
                sum = (sum.0 + u as f64, sum.1 + v as f64, sum.2 + 1.0);
            }
        }
        for v in 22..25 {
            for u in 15..=25 {
                paint(u, v, [240, 240, 240]);
            }
        }
        for v in 25..35 {
            for u in 13..=27 {
                paint(u, v, [255, 107, 0]);
            }
        }
        let tips = detect(&img, w, h, &MarkerSettings::default()).unwrap();
        assert_eq!(tips.len(), 1, "{tips:?}");
        let t = tips[0];
        // The whole silhouette, thin rows included.
        assert!((t.u - sum.0 / sum.2).abs() < 1e-9, "{t:?}");
        assert!(
            (t.v - sum.1 / sum.2).abs() < 1e-9,
            "{t:?} vs {}",
            sum.1 / sum.2
        );
        assert_eq!(t.area, sum.2 as u32);
        let e = detect(&img[3..], w, h, &MarkerSettings::default()).unwrap_err();
        assert!(e.to_string().contains("expected 4800 bytes"), "{e}");
    }
}
