//! How well the views cover what a calibration must see, as ROS's camera_calibration measures
//! it: per view, the board's place across (X) and down (Y) the image, its size and its skew,
//! each in 0–1; over the views, each one's span against the span a good set reaches (X and Y
//! 0.7, size 0.4, skew 0.5). A set is enough when every span is reached.

use super::{Board, Corners};

/// The four measures, in order.
pub const MEASURES: [&str; 4] = ["X", "Y", "size", "skew"];

/// The span over the views each measure needs: X, Y, size, skew.
pub const NEEDED_SPAN: [f64; 4] = [0.7, 0.7, 0.4, 0.5];

/// Where one view puts the board: X, Y, size and skew, each 0–1.
pub fn of_view(corners: &Corners, board: &Board, width: u32, height: u32) -> [f64; 4] {
    let (columns, rows) = (board.columns as usize, board.rows as usize);
    let p = |i: usize| [f64::from(corners[i][0]), f64::from(corners[i][1])];
    // The outer corners, going round: first, end of the first row, last, start of the last row.
    let quad = [
        p(0),
        p(columns - 1),
        p(columns * rows - 1),
        p(columns * (rows - 1)),
    ];
    let area = 0.5
        * (0..4)
            .map(|i| {
                let (a, b) = (quad[i], quad[(i + 1) % 4]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            .abs();
    let (w, h) = (f64::from(width), f64::from(height));
    let border = area.sqrt();
    let n = corners.len() as f64;
    let mean = |k: usize| corners.iter().map(|c| f64::from(c[k])).sum::<f64>() / n;
    let place = |m: f64, extent: f64| ((m - border / 2.0) / (extent - border)).clamp(0.0, 1.0);
    // The angle at the first row's end between the board's edges; a square board seen
    // face-on has a right angle there.
    let (a, b, c) = (quad[0], quad[1], quad[2]);
    let (u, v) = ([a[0] - b[0], a[1] - b[1]], [c[0] - b[0], c[1] - b[1]]);
    let angle = ((u[0] * v[0] + u[1] * v[1]) / (u[0].hypot(u[1]) * v[0].hypot(v[1])))
        .clamp(-1.0, 1.0)
        .acos();
    let skew = (2.0 * (std::f64::consts::FRAC_PI_2 - angle).abs()).min(1.0);
    [
        place(mean(0), w),
        place(mean(1), h),
        (area / (w * h)).sqrt(),
        skew,
    ]
}

/// What the views cover.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Each measure's lowest and highest value over the views.
    pub range: [(f64, f64); 4],
    /// Each measure's span as a share of [`NEEDED_SPAN`], at most 1.
    pub progress: [f64; 4],
}

impl Coverage {
    /// The coverage of the views whose corners are `views` (one eye's).
    pub fn of(views: &[&Corners], board: &Board, width: u32, height: u32) -> Self {
        let mut range = [(f64::INFINITY, f64::NEG_INFINITY); 4];
        for corners in views {
            for (r, v) in range.iter_mut().zip(of_view(corners, board, width, height)) {
                *r = (r.0.min(v), r.1.max(v));
            }
        }
        let progress = std::array::from_fn(|i| {
            let (lo, hi) = range[i];
            if hi >= lo {
                ((hi - lo) / NEEDED_SPAN[i]).min(1.0)
            } else {
                0.0
            }
        });
        Self { range, progress }
    }

    /// Whether every measure's span was reached.
    pub fn enough(&self) -> bool {
        self.progress.iter().all(|&p| p >= 1.0)
    }

    /// The measures whose span falls short, each with what more views should do.
    pub fn short(&self) -> Vec<&'static str> {
        let advice = [
            "move the board across the image (X)",
            "move the board up and down the image (Y)",
            "bring the board nearer and farther (size)",
            "tilt the board more (skew)",
        ];
        (0..4)
            .filter(|&i| self.progress[i] < 1.0)
            .map(|i| advice[i])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(x0: f32, y0: f32, step: f32, shear: f32) -> Corners {
        (0..6)
            .flat_map(|r| {
                (0..9).map(move |c| {
                    [
                        x0 + step * c as f32 + shear * r as f32,
                        y0 + step * r as f32,
                    ]
                })
            })
            .collect()
    }

    #[test]
    fn a_face_on_board_has_no_skew_and_a_sheared_one_has() {
        let board = Board {
            columns: 9,
            rows: 6,
            square_m: 0.05,
        };
        let [x, y, size, skew] = of_view(&grid(100.0, 100.0, 20.0, 0.0), &board, 640, 480);
        assert!(skew < 1e-9, "{skew}");
        // The board is 160 x 100 px: its area's root against the image's.
        assert!((size - (160.0f64 * 100.0 / (640.0 * 480.0)).sqrt()).abs() < 1e-9);
        assert!(x > 0.0 && x < 0.5 && y > 0.0 && y < 0.5, "{x} {y}");
        let [.., skewed] = of_view(&grid(100.0, 100.0, 20.0, 8.0), &board, 640, 480);
        assert!(skewed > 0.3, "{skewed}");
    }

    #[test]
    fn views_all_in_one_place_are_not_enough_and_say_what_to_vary() {
        let board = Board {
            columns: 9,
            rows: 6,
            square_m: 0.05,
        };
        let one = grid(100.0, 100.0, 20.0, 0.0);
        let coverage = Coverage::of(&[&one, &one], &board, 640, 480);
        assert!(!coverage.enough());
        assert_eq!(coverage.short().len(), 4);
        let spread = [
            grid(0.0, 0.0, 10.0, 0.0),
            grid(540.0, 420.0, 10.0, 0.0),
            grid(100.0, 60.0, 50.0, 30.0),
        ];
        let coverage = Coverage::of(&spread.iter().collect::<Vec<_>>(), &board, 640, 480);
        assert!(
            coverage.progress[0] >= 1.0 && coverage.progress[1] >= 1.0,
            "{coverage:?}"
        );
    }
}
