//! The board's inner corners in one image: found by OpenCV's sector-based detector
//! (`findChessboardCornersSB`: it takes curved, blurred and small boards the classic detector
//! misses, and gives up on a view without a whole board in tens of milliseconds, not seconds),
//! then refined to sub-pixel by `cornerSubPix` in a window sized from the view's own corner
//! spacing (the detector's own sub-pixel corners put fx 0.3–0.6 % high on the test sets,
//! docs/results/2026-12-24-calibration.md).

use opencv::calib3d;
use opencv::core::{self, Point2f, Size, TermCriteria, Vector};

use super::{Board, CalibrationError, Corners, Gray};

/// Which of OpenCV's chessboard detectors finds the corners before they are refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Detector {
    /// `findChessboardCornersSB` (normalised image, exhaustive search).
    #[default]
    Sector,
    /// `findChessboardCorners` (adaptive threshold, normalised image): what `calibrate` used
    /// before, kept for comparison.
    Classic,
}

/// The refinement window's half-size as a share of the view's smallest corner spacing. ROS's
/// camera_calibration takes a half; 0.35 put the principal point nearest the truth on the
/// simulator's views and the development sets, with fx and the baseline alike
/// (docs/results/2026-12-24-calibration.md).
pub const SPACING_SHARE: f64 = 0.35;

/// How large the sub-pixel refinement's window is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CornerWindow {
    /// [`SPACING_SHARE`] of the smallest distance between neighbouring corners in the view,
    /// rounded up: large enough to reach the corner from the detector's guess, too small to
    /// take in a neighbouring square's edges even blurred, whatever the board's size in the
    /// image.
    #[default]
    FromSpacing,
    /// A fixed half-size, px (the window is `2 × half + 1` pixels across).
    Fixed(u32),
}

impl CornerWindow {
    /// The window's half-size for the detected `corners` of `board`, px.
    pub fn half_size(&self, corners: &[[f32; 2]], board: &Board) -> u32 {
        match *self {
            Self::Fixed(half) => half,
            Self::FromSpacing => (smallest_spacing(corners, board) * SPACING_SHARE)
                .ceil()
                .max(2.0) as u32,
        }
    }
}

/// The smallest distance between two corners that neighbour each other along a row or a
/// column of the board, px.
pub fn smallest_spacing(corners: &[[f32; 2]], board: &Board) -> f64 {
    let (columns, rows) = (board.columns as usize, board.rows as usize);
    let at = |r: usize, c: usize| corners[r * columns + c];
    let distance = |a: [f32; 2], b: [f32; 2]| f64::from((a[0] - b[0]).hypot(a[1] - b[1]));
    let mut smallest = f64::INFINITY;
    for r in 0..rows {
        for c in 0..columns {
            if c + 1 < columns {
                smallest = smallest.min(distance(at(r, c), at(r, c + 1)));
            }
            if r + 1 < rows {
                smallest = smallest.min(distance(at(r, c), at(r + 1, c)));
            }
        }
    }
    smallest
}

/// The board's inner corners in `image`, found by the sector-based detector and refined to
/// sub-pixel in `window`; `None` where the whole board is not seen.
pub fn find(
    image: &Gray,
    board: &Board,
    window: CornerWindow,
) -> Result<Option<Corners>, CalibrationError> {
    Ok(find_each(image, board, Detector::Sector, &[window])?.map(|mut c| c.remove(0)))
}

/// The board's inner corners in `image`, found once by `detector` and refined in each of
/// `windows`; `None` where the whole board is not seen.
pub fn find_each(
    image: &Gray,
    board: &Board,
    detector: Detector,
    windows: &[CornerWindow],
) -> Result<Option<Vec<Corners>>, CalibrationError> {
    let mat = image.mat()?;
    let mut found_corners: Vector<Point2f> = Vector::new();
    let found = match detector {
        Detector::Sector => calib3d::find_chessboard_corners_sb(
            &mat,
            board.size(),
            &mut found_corners,
            calib3d::CALIB_CB_NORMALIZE_IMAGE | calib3d::CALIB_CB_EXHAUSTIVE,
        )?,
        Detector::Classic => calib3d::find_chessboard_corners(
            &mat,
            board.size(),
            &mut found_corners,
            calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE,
        )?,
    };
    if !found || found_corners.len() != (board.columns * board.rows) as usize {
        return Ok(None);
    }
    let guess: Corners = found_corners.iter().map(|p| [p.x, p.y]).collect();
    let criteria = TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 100, 1e-4)?;
    windows
        .iter()
        .map(|window| {
            let half = window.half_size(&guess, board) as i32;
            let mut corners = found_corners.clone();
            opencv::imgproc::corner_sub_pix(
                &mat,
                &mut corners,
                Size::new(half, half),
                Size::new(-1, -1),
                criteria,
            )?;
            Ok(corners.iter().map(|p| [p.x, p.y]).collect())
        })
        .collect::<Result<Vec<_>, CalibrationError>>()
        .map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_is_a_share_of_the_closest_neighbours_distance() {
        let board = Board {
            columns: 3,
            rows: 2,
            square_m: 0.05,
        };
        // Columns 20 px apart, rows 13 px apart (a board tilted about its columns).
        let corners: Corners = (0..2)
            .flat_map(|r| (0..3).map(move |c| [20.0 * c as f32, 13.0 * r as f32]))
            .collect();
        assert_eq!(smallest_spacing(&corners, &board), 13.0);
        assert_eq!(CornerWindow::FromSpacing.half_size(&corners, &board), 5);
        assert_eq!(CornerWindow::Fixed(11).half_size(&corners, &board), 11);
    }
}
