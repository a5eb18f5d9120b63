//! Stereo views of a chessboard through a known lens pair: the calibration's test set, made
//! outside the simulator's scene. Each pixel is traced back through its eye's lens (the
//! distortion inverted by Newton's method) onto the board's plane and supersampled; the image is
//! then vignetted, blurred and noised. The truth is the rig the views were made with.
//!
//! A set holds whole views (every inner corner inside both eyes, at least a square's width from
//! the edge), partial views (the board cut by an edge of at least one eye) and one pair whose
//! eyes saw different poses, as an unsynchronised capture gives.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::calibration::{Board, Gray};

mod lens;
pub use lens::{Distortion, Eye};

/// A stereo pair as made: both eyes, the image size, and the right eye's pose
/// (`x_right = rotation · x_left + translation`, OpenCV's `R`, `T`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rig {
    /// Left, then right.
    pub eyes: [Eye; 2],
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Rotation from the left eye's frame into the right eye's.
    pub rotation: Rotation3<f64>,
    /// The left eye's origin in the right eye's frame, m.
    pub translation: Vector3<f64>,
}

impl Rig {
    /// The distance between the eyes' centres, m.
    pub fn baseline_m(&self) -> f64 {
        self.translation.norm()
    }
}

/// The lens families a set can be made with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LensFamily {
    /// A wide lens with strong barrel distortion (k1 ≈ −0.28, k2, small tangential terms),
    /// 752 × 480 eyes, 110 mm apart: the plumb-bob model with k3 fits it.
    Wide,
    /// A wide lens whose distortion flattens out towards the edges as a polynomial in r² does
    /// not (the rational model: numerator and denominator nearly cancel).
    Rational,
    /// A fisheye (equidistant) lens of about 150° across, 752 × 480 eyes.
    Fisheye,
}

impl LensFamily {
    /// Every family.
    pub const ALL: [Self; 3] = [Self::Wide, Self::Rational, Self::Fisheye];

    /// Its name on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Wide => "wide",
            Self::Rational => "rational",
            Self::Fisheye => "fisheye",
        }
    }

    /// The family named `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// One rig of the family, drawn from `rng`.
    fn rig(&self, rng: &mut ChaCha8Rng) -> Rig {
        let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
        let (width, height) = (752, 480);
        let f = match self {
            Self::Wide | Self::Rational => u(430.0, 490.0),
            Self::Fisheye => u(230.0, 260.0),
        };
        let eye = |u: &mut dyn FnMut(f64, f64) -> f64| {
            let distortion = match self {
                Self::Wide => Distortion::Polynomial {
                    k: [u(-0.31, -0.25), u(0.06, 0.09), u(-0.01, 0.0), 0.0, 0.0, 0.0],
                    p: [u(-4e-4, 4e-4), u(-4e-4, 4e-4)],
                },
                Self::Rational => {
                    let (k1, k2) = (u(2.0, 3.0), u(0.3, 0.8));
                    Distortion::Polynomial {
                        k: [
                            k1,
                            k2,
                            u(0.0, 0.05),
                            k1 + u(0.3, 0.6),
                            k2 + u(0.5, 0.9),
                            u(0.05, 0.15),
                        ],
                        p: [u(-4e-4, 4e-4), u(-4e-4, 4e-4)],
                    }
                }
                Self::Fisheye => Distortion::Equidistant {
                    k: [u(-0.02, 0.02), u(-0.01, 0.01), u(-0.002, 0.002), 0.0],
                },
            };
            Eye {
                fx: f * u(0.995, 1.005),
                fy: f * u(0.995, 1.005),
                cx: f64::from(width) / 2.0 + u(-12.0, 12.0),
                cy: f64::from(height) / 2.0 + u(-8.0, 8.0),
                distortion,
            }
        };
        let eyes = [eye(&mut u), eye(&mut u)];
        let rotation =
            Rotation3::from_euler_angles(u(-0.005, 0.005), u(-0.005, 0.005), u(-0.005, 0.005));
        let centre = Vector3::new(u(0.105, 0.115), u(-0.001, 0.001), u(-0.001, 0.001));
        Rig {
            eyes,
            width,
            height,
            translation: -(rotation * centre),
            rotation,
        }
    }
}

/// What a set is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetSpec {
    /// The lens family.
    pub lens: LensFamily,
    /// The seed of the rig, the poses, the blur and the noise.
    pub seed: u64,
    /// The board (9x6 inner corners of 60 mm squares by default).
    pub board: Board,
    /// Views with the board whole in both eyes.
    pub whole_views: usize,
    /// Views with the board cut by an image edge.
    pub partial_views: usize,
    /// A square's smallest and largest size in the image, px, at the board's centre.
    pub square_px: (f64, f64),
}

impl SetSpec {
    /// 40 whole views of a 9 × 6 board of 60 mm squares, 4 partial views; the squares span
    /// 16–40 px (12–28 px through the fisheye, whose large boards curve past what the
    /// corner finder takes).
    pub fn new(lens: LensFamily, seed: u64) -> Self {
        Self {
            lens,
            seed,
            board: Board {
                columns: 9,
                rows: 6,
                square_m: 0.06,
            },
            whole_views: 40,
            partial_views: 4,
            square_px: match lens {
                LensFamily::Fisheye => (12.0, 28.0),
                _ => (16.0, 40.0),
            },
        }
    }
}

/// One stereo view of the set.
#[derive(Debug, Clone)]
pub struct View {
    /// The file name both eyes' images get.
    pub name: String,
    /// What was meant: `whole`, `partial`, or `unsynchronised` (the eyes saw different poses).
    pub kind: &'static str,
    /// The left and the right image.
    pub images: [Gray; 2],
    /// Where each inner corner truly is in each eye, px (row by row, as on the board).
    pub corners: [Vec<[f64; 2]>; 2],
}

/// A made set: the rig and its views.
#[derive(Debug, Clone)]
pub struct CalibrationSet {
    /// The spec it was made to.
    pub spec: SetSpec,
    /// The truth.
    pub rig: Rig,
    /// Whole views, then partial views, then the unsynchronised pair, in a shuffled order of
    /// names.
    pub views: Vec<View>,
}

/// A board pose in the left eye's frame: `x_left = rotation · x_board + translation`.
#[derive(Debug, Clone, Copy)]
struct Pose {
    rotation: Rotation3<f64>,
    translation: Vector3<f64>,
}

/// Makes the set `spec` describes.
pub fn make(spec: &SetSpec) -> CalibrationSet {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let rig = spec.lens.rig(&mut rng);
    let mut poses: Vec<(&'static str, Pose, Pose)> = Vec::new();
    // Whole: the board and its rim inside both eyes. Partial: at least half of the inner
    // corners in each eye, and not all of them in at least one.
    let draw = |want_whole: bool, rng: &mut ChaCha8Rng| loop {
        let pose = draw_pose(&rig, spec, want_whole, rng);
        let seen = [0, 1].map(|e| visibility(&rig, e, &spec.board, &pose));
        let whole = seen.iter().all(|v| v.0);
        let partial = seen.iter().all(|v| v.1) && seen.iter().any(|v| !v.2);
        if (want_whole && whole) || (!want_whole && partial) {
            return pose;
        }
    };
    for _ in 0..spec.whole_views {
        let p = draw(true, &mut rng);
        poses.push(("whole", p, p));
    }
    for _ in 0..spec.partial_views {
        let p = draw(false, &mut rng);
        poses.push(("partial", p, p));
    }
    let (a, b) = (draw(true, &mut rng), draw(true, &mut rng));
    poses.push(("unsynchronised", a, b));
    // Names in a shuffled order, so no rule can lean on a view's place in the folder.
    let mut order: Vec<usize> = (0..poses.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let rays = [0, 1].map(|e| RayMap::of(&rig, e));
    let views = poses
        .iter()
        .enumerate()
        .map(|(i, (kind, left, right))| {
            let blur = rng.random_range(0.4..1.4);
            let noise_seed = rng.random::<u64>();
            let images = [
                render(&rig, &rays[0], &spec.board, left, blur, noise_seed),
                render(
                    &rig,
                    &rays[1],
                    &spec.board,
                    right,
                    blur,
                    noise_seed ^ 0x5eed,
                ),
            ];
            let corners = [0, 1].map(|e| {
                let pose = if e == 0 { left } else { right };
                board_corners(&spec.board)
                    .iter()
                    .map(|c| {
                        rig.eyes[e]
                            .project(&in_eye(&rig, e, pose, c))
                            .unwrap_or([f64::NAN; 2])
                    })
                    .collect()
            });
            View {
                name: format!("{:04}.png", order[i]),
                kind,
                images,
                corners,
            }
        })
        .collect();
    CalibrationSet {
        spec: *spec,
        rig,
        views,
    }
}

impl CalibrationSet {
    /// The truth as JSON: the lens family and seed, the board, each eye's intrinsics and
    /// distortion, the right eye's pose, and each view's name and kind.
    pub fn truth_json(&self) -> serde_json::Value {
        let eye = |e: &Eye| {
            serde_json::json!({
                "fx": e.fx, "fy": e.fy, "cx": e.cx, "cy": e.cy,
                "distortion_model": e.distortion.model(),
                "d": e.distortion.coefficients(),
            })
        };
        let r = self.rig.rotation.matrix();
        serde_json::json!({
            "lens": self.spec.lens.name(),
            "seed": self.spec.seed,
            "board": format!("{}x{}", self.spec.board.columns, self.spec.board.rows),
            "square_mm": self.spec.board.square_m * 1e3,
            "width": self.rig.width,
            "height": self.rig.height,
            "left": eye(&self.rig.eyes[0]),
            "right": eye(&self.rig.eyes[1]),
            "rotation": (0..3).map(|i| (0..3).map(|j| r[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
            "translation_m": self.rig.translation.as_slice(),
            "baseline_m": self.rig.baseline_m(),
            "views": self.views.iter().map(|v| serde_json::json!({"name": v.name, "kind": v.kind})).collect::<Vec<_>>(),
        })
    }

    /// Writes the set as `calibrate --images` reads it: `left/` and `right/` PNGs of one name
    /// per view, and `truth.json`. `dir` must not exist; the set is written beside it and moved
    /// into place whole.
    pub fn write(&self, dir: &std::path::Path) -> anyhow::Result<()> {
        use anyhow::Context;
        if dir.exists() {
            anyhow::bail!("{}: exists; give a folder that does not", dir.display());
        }
        let parent = dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        let name = dir
            .file_name()
            .ok_or_else(|| anyhow::anyhow!("{}: not a folder name", dir.display()))?;
        let staging = parent.join(format!(".{}.partial", name.to_string_lossy()));
        let _ = std::fs::remove_dir_all(&staging);
        let written = (|| -> anyhow::Result<()> {
            for eye in ["left", "right"] {
                std::fs::create_dir_all(staging.join(eye))
                    .with_context(|| format!("{}: cannot create", staging.join(eye).display()))?;
            }
            for view in &self.views {
                for (eye, image) in ["left", "right"].iter().zip(&view.images) {
                    let path = staging.join(eye).join(&view.name);
                    image::GrayImage::from_raw(image.width, image.height, image.data.clone())
                        .expect("a full image")
                        .save(&path)
                        .with_context(|| format!("{}: cannot write", path.display()))?;
                }
            }
            std::fs::write(
                staging.join("truth.json"),
                serde_json::to_string_pretty(&self.truth_json())?,
            )?;
            Ok(())
        })();
        if let Err(e) = written.and_then(|()| {
            std::fs::rename(&staging, dir)
                .with_context(|| format!("{}: cannot move the set into place", dir.display()))
        }) {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
        Ok(())
    }
}

/// The board's inner corners in its own frame, row by row.
fn board_corners(board: &Board) -> Vec<Vector3<f64>> {
    (0..board.rows)
        .flat_map(|r| {
            (0..board.columns).map(move |c| {
                Vector3::new(
                    f64::from(c) * board.square_m,
                    f64::from(r) * board.square_m,
                    0.0,
                )
            })
        })
        .collect()
}

/// A board point in eye `e`'s frame.
fn in_eye(rig: &Rig, e: usize, pose: &Pose, p: &Vector3<f64>) -> Vector3<f64> {
    let left = pose.rotation * p + pose.translation;
    if e == 0 {
        left
    } else {
        rig.rotation * left + rig.translation
    }
}

/// Whether eye `e` sees the whole board, its white rim included, 2 px inside the image;
/// whether it sees at least half of the inner corners; and whether it sees them all.
fn visibility(rig: &Rig, e: usize, board: &Board, pose: &Pose) -> (bool, bool, bool) {
    let eye = &rig.eyes[e];
    let (w, h) = (f64::from(rig.width), f64::from(rig.height));
    let inside = |p: &Vector3<f64>, margin: f64| {
        eye.project(&in_eye(rig, e, pose, p)).is_some_and(|[u, v]| {
            (margin..w - margin).contains(&u) && (margin..h - margin).contains(&v)
        })
    };
    // The rim's outline, sampled along each edge (the lens bends straight edges).
    let s = board.square_m;
    let (a0, a1) = (-2.0 * s, (f64::from(board.columns) + 1.0) * s);
    let (b0, b1) = (-2.0 * s, (f64::from(board.rows) + 1.0) * s);
    let rim = (0..=20).flat_map(|i| {
        let f = f64::from(i) / 20.0;
        let (a, b) = (a0 + f * (a1 - a0), b0 + f * (b1 - b0));
        [
            Vector3::new(a, b0, 0.0),
            Vector3::new(a, b1, 0.0),
            Vector3::new(a0, b, 0.0),
            Vector3::new(a1, b, 0.0),
        ]
    });
    let whole = rim.into_iter().all(|p| inside(&p, 2.0));
    let corners = board_corners(board);
    let seen = corners.iter().filter(|c| inside(c, 0.0)).count();
    (whole, 2 * seen >= corners.len(), seen == corners.len())
}

/// A board pose: the square's size in the image drawn from the spec's range, tilted up to 30°
/// about each of its axes and turned up to 30° in its plane, its centre over a drawn pixel (any
/// pixel for a partial view; well inside for a whole one).
fn draw_pose(rig: &Rig, spec: &SetSpec, whole: bool, rng: &mut ChaCha8Rng) -> Pose {
    let eye = &rig.eyes[0];
    let board = &spec.board;
    let square_px = rng.random_range(spec.square_px.0..spec.square_px.1);
    let depth = eye.fx * board.square_m / square_px;
    let deg = std::f64::consts::PI / 180.0;
    let rotation = Rotation3::from_euler_angles(
        rng.random_range(-30.0..30.0) * deg,
        rng.random_range(-30.0..30.0) * deg,
        rng.random_range(-30.0..30.0) * deg,
    );
    let (w, h) = (f64::from(rig.width), f64::from(rig.height));
    let (u, v) = if whole {
        (
            rng.random_range(0.15 * w..0.85 * w),
            rng.random_range(0.15 * h..0.85 * h),
        )
    } else {
        (
            rng.random_range(-0.05 * w..1.05 * w),
            rng.random_range(-0.05 * h..1.05 * h),
        )
    };
    let ray = eye
        .ray(u.clamp(1.0, w - 1.0), v.clamp(1.0, h - 1.0))
        .unwrap_or(Vector3::z());
    let centre = Vector3::new(
        f64::from(board.columns - 1) * board.square_m / 2.0,
        f64::from(board.rows - 1) * board.square_m / 2.0,
        0.0,
    );
    Pose {
        translation: ray * depth - rotation * centre,
        rotation,
    }
}

/// Samples a pixel takes, along each axis.
const SAMPLES: usize = 3;

/// The ray of every sample of one eye's pixels (`SAMPLES²` a pixel, row by row), and each
/// pixel's vignetting; a set's views share them.
struct RayMap {
    eye: usize,
    rays: Vec<Option<Vector3<f32>>>,
    vignetting: Vec<f32>,
}

impl RayMap {
    fn of(rig: &Rig, e: usize) -> Self {
        let eye = &rig.eyes[e];
        let (w, h) = (rig.width as usize, rig.height as usize);
        let mut rays = Vec::with_capacity(w * h * SAMPLES * SAMPLES);
        let mut vignetting = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                for sy in 0..SAMPLES {
                    for sx in 0..SAMPLES {
                        let u = x as f64 + (sx as f64 + 0.5) / SAMPLES as f64 - 0.5;
                        let v = y as f64 + (sy as f64 + 0.5) / SAMPLES as f64 - 0.5;
                        rays.push(eye.ray(u, v).map(|d| d.cast::<f32>()));
                    }
                }
                let r2 = ((x as f64 - eye.cx).powi(2) + (y as f64 - eye.cy).powi(2))
                    / (w as f64).powi(2);
                vignetting.push((1.0 - 0.8 * r2) as f32);
            }
        }
        Self {
            eye: e,
            rays,
            vignetting,
        }
    }
}

/// The eye's image of the board at `pose`: `SAMPLES²` samples a pixel, then vignetting, a
/// Gaussian blur of `blur_px` and noise of 2 grey levels.
fn render(rig: &Rig, rays: &RayMap, board: &Board, pose: &Pose, blur_px: f64, seed: u64) -> Gray {
    // The board's frame seen from this eye: x_eye = rotation · x_board + translation.
    let (rotation, translation) = if rays.eye == 0 {
        (pose.rotation, pose.translation)
    } else {
        (
            rig.rotation * pose.rotation,
            rig.rotation * pose.translation + rig.translation,
        )
    };
    let normal = (rotation * Vector3::z()).cast::<f32>();
    let offset = normal.dot(&translation.cast::<f32>());
    let to_board: Matrix3<f32> = rotation.inverse().into_inner().cast::<f32>();
    let translation = translation.cast::<f32>();
    let s = board.square_m as f32;
    let (columns, rows) = (board.columns as f32, board.rows as f32);
    const WALL: f32 = 0.42;
    let shade = |a: f32, b: f32| -> f32 {
        // The printed squares span one square beyond the outer inner corners, with a white rim
        // of a square beyond them, on a mid-grey wall.
        let (i, j) = ((a / s).floor(), (b / s).floor());
        if i < -2.0 || j < -2.0 || i > columns || j > rows {
            WALL
        } else if i < -1.0 || j < -1.0 || i >= columns || j >= rows {
            0.92
        } else if (i + j).rem_euclid(2.0) == 0.0 {
            0.08
        } else {
            0.92
        }
    };
    let per_pixel = SAMPLES * SAMPLES;
    let level: Vec<f32> = rays
        .rays
        .chunks_exact(per_pixel)
        .zip(&rays.vignetting)
        .map(|(samples, vignetting)| {
            let sum: f32 = samples
                .iter()
                .map(|ray| match ray {
                    None => 0.0,
                    Some(d) => {
                        let along = normal.dot(d);
                        let t = offset / along;
                        if along.abs() < 1e-9 || t <= 0.0 {
                            WALL
                        } else {
                            let p = to_board * (d * t - translation);
                            shade(p.x, p.y)
                        }
                    }
                })
                .sum();
            sum / per_pixel as f32 * vignetting * 255.0
        })
        .collect();
    let blurred = gaussian_blur(&level, rig.height, blur_px);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = blurred
        .iter()
        .map(|&g| {
            // Box–Muller, two grey levels.
            let (a, b): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
            let n = (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos() * 2.0;
            (f64::from(g) + n).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    Gray {
        width: rig.width,
        height: rig.height,
        data,
    }
}

/// OpenCV's Gaussian blur of standard deviation `sigma` px.
fn gaussian_blur(image: &[f32], height: u32, sigma: f64) -> Vec<f32> {
    use opencv::core::{BORDER_REPLICATE, Mat, Size};
    use opencv::prelude::*;
    let blur = || -> opencv::Result<Vec<f32>> {
        let flat = Mat::new_rows_cols_with_data(1, image.len() as i32, image)?;
        let src = flat.reshape(1, height as i32)?;
        let mut dst = Mat::default();
        opencv::imgproc::gaussian_blur(
            &src,
            &mut dst,
            Size::new(0, 0),
            sigma,
            sigma,
            BORDER_REPLICATE,
        )?;
        Ok(dst.data_typed::<f32>()?.to_vec())
    };
    blur().expect("a Gaussian blur of an f32 image")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_holds_the_views_it_was_asked_for_with_their_corners_where_the_truth_puts_them() {
        let spec = SetSpec {
            whole_views: 3,
            partial_views: 2,
            ..SetSpec::new(LensFamily::Wide, 7)
        };
        let set = make(&spec);
        assert_eq!(set.views.len(), 6);
        let kinds: Vec<_> = set.views.iter().map(|v| v.kind).collect();
        assert_eq!(kinds.iter().filter(|k| **k == "whole").count(), 3);
        assert_eq!(kinds.iter().filter(|k| **k == "partial").count(), 2);
        let whole = set.views.iter().find(|v| v.kind == "whole").unwrap();
        // A black square's inside is dark and the corners lie inside the image.
        for (e, corners) in whole.corners.iter().enumerate() {
            assert_eq!(corners.len(), 54);
            for c in corners {
                assert!(
                    c[0] > 0.0 && c[0] < 752.0 && c[1] > 0.0 && c[1] < 480.0,
                    "eye {e}: {c:?}"
                );
            }
            let (a, b) = (corners[0], corners[10]);
            let (u, v) = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0);
            let image = &whole.images[e];
            let g = image.data[v.round() as usize * image.width as usize + u.round() as usize];
            assert!(
                g < 80,
                "eye {e}: the first square's middle is {g}, expected black"
            );
        }
    }
}
