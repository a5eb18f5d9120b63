//! A longitudinal road profile as a CSV file: a header naming the columns and their unit —
//! `distance_m` (or `_mm`), `left_m`, `right_m` (or `_mm`) — then one row per sample, evenly
//! spaced along the road. Written by `bumpstop export road`; read by `bumpstop road`, which
//! takes an OpenCRG surface ([`super::crg`]) as well.

use std::fmt::Write as _;
use std::path::Path;

use super::RandomProfile;

/// A profile read from a file: both tracks on a regular grid, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileFile {
    /// Distance of the first sample, m.
    pub start_m: f64,
    /// Spacing, m.
    pub step_m: f64,
    /// Left-track heights, m.
    pub left_m: Vec<f64>,
    /// Right-track heights, m.
    pub right_m: Vec<f64>,
}

/// Why a profile file could not be read: the file and what was wrong, in one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {what}")]
pub struct ProfileError {
    /// The file.
    pub file: String,
    /// What was wrong and where.
    pub what: String,
}

/// How far a spacing may stray from the first one before it is a gap, or an uneven grid.
const SPACING_TOLERANCE: f64 = 0.01;

/// The columns' scale to metres, from a header name `<name>_m` or `<name>_mm`.
fn unit(header: &str, name: &str) -> Option<f64> {
    match header.trim().strip_prefix(name)? {
        "_m" => Some(1.0),
        "_mm" => Some(1e-3),
        _ => None,
    }
}

impl ProfileFile {
    /// Reads `path`: an OpenCRG surface (`.crg`), its tracks at ±`track_m`/2 of the reference
    /// line, or a CSV profile, its two tracks as they are.
    pub fn read_for(path: &Path, track_m: f64) -> Result<Self, ProfileError> {
        let is_crg = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("crg"));
        if !is_crg {
            return Self::read(path);
        }
        let fail = |what: String| ProfileError {
            file: path.display().to_string(),
            what,
        };
        let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read: {e}")))?;
        super::crg::CrgGrid::parse(&bytes)
            .and_then(|grid| grid.tracks(track_m))
            .map_err(fail)
    }

    /// Reads the CSV profile `path`.
    pub fn read(path: &Path) -> Result<Self, ProfileError> {
        let fail = |what: String| ProfileError {
            file: path.display().to_string(),
            what,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(format!("cannot read: {e}")))?;
        Self::parse(&text).map_err(fail)
    }

    /// Parses the file's `text`; what was wrong, naming the line or column.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or("empty: expected a header `distance_m,left_m,right_m`")?;
        let names: Vec<&str> = header.split(',').collect();
        let expected = ["distance", "left", "right"];
        if names.len() != 3 {
            return Err(format!(
                "header `{header}`: expected 3 columns, `distance_m,left_m,right_m` (or _mm)"
            ));
        }
        let mut scale = [0.0; 3];
        for (k, (name, want)) in names.iter().zip(expected).enumerate() {
            scale[k] = unit(name, want).ok_or_else(|| {
                format!(
                    "column {} is `{}`: expected {want}_m or {want}_mm",
                    k + 1,
                    name.trim()
                )
            })?;
        }
        let mut rows: Vec<[f64; 3]> = Vec::new();
        for (i, line) in lines {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != 3 {
                return Err(format!(
                    "line {}: {} fields, expected 3",
                    i + 1,
                    fields.len()
                ));
            }
            let mut row = [0.0; 3];
            for (k, f) in fields.iter().enumerate() {
                let v: f64 = f.trim().parse().map_err(|_| {
                    format!(
                        "line {}, column {} ({}): `{}` is not a number",
                        i + 1,
                        k + 1,
                        names[k].trim(),
                        f.trim()
                    )
                })?;
                if !v.is_finite() {
                    return Err(format!("line {}, column {}: not finite", i + 1, k + 1));
                }
                row[k] = v * scale[k];
            }
            rows.push(row);
        }
        if rows.len() < 2 {
            return Err(format!("{} samples: expected at least 2", rows.len()));
        }
        let step = rows[1][0] - rows[0][0];
        if step <= 0.0 {
            return Err("the distance must increase from row to row".into());
        }
        for (k, w) in rows.windows(2).enumerate() {
            let d = w[1][0] - w[0][0];
            if (d - step).abs() > SPACING_TOLERANCE * step {
                let what = if d > step {
                    "a gap"
                } else {
                    "an uneven spacing"
                };
                return Err(format!(
                    "{what} at {:.3} m (data row {}): {:.4} m after a spacing of {:.4} m; \
                     expected samples evenly spaced",
                    w[0][0],
                    k + 2,
                    d,
                    step
                ));
            }
        }
        let span = rows[rows.len() - 1][0] - rows[0][0];
        Ok(Self {
            start_m: rows[0][0],
            step_m: span / (rows.len() - 1) as f64,
            left_m: rows.iter().map(|r| r[1]).collect(),
            right_m: rows.iter().map(|r| r[2]).collect(),
        })
    }

    /// The profile's CSV text, metres.
    pub fn csv(&self) -> String {
        let mut s = String::from("distance_m,left_m,right_m\n");
        for (k, (l, r)) in self.left_m.iter().zip(&self.right_m).enumerate() {
            let _ = writeln!(
                s,
                "{:.4},{:.7},{:.7}",
                self.start_m + k as f64 * self.step_m,
                l,
                r
            );
        }
        s
    }
}

impl From<&RandomProfile> for ProfileFile {
    fn from(p: &RandomProfile) -> Self {
        Self {
            start_m: p.start_m,
            step_m: p.step_m,
            left_m: p.left_m.clone(),
            right_m: p.right_m.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_profile_round_trips_through_its_csv() {
        let p = RandomProfile::generate(super::super::RoadClass::B, 3, 0.0, 50.0, 0.05);
        let file = ProfileFile::from(&p);
        let back = ProfileFile::parse(&file.csv()).expect("its own CSV");
        assert_eq!(back.left_m.len(), p.left_m.len());
        assert!((back.step_m - 0.05).abs() < 1e-9);
        for (a, b) in back.left_m.iter().zip(&p.left_m) {
            assert!((a - b).abs() < 1e-7);
        }
    }

    #[test]
    fn millimetres_are_read_as_millimetres() {
        let p = ProfileFile::parse("distance_mm,left_mm,right_m\n0,1,0.001\n100,2,0.002\n")
            .expect("mm");
        assert_eq!(p.step_m, 0.1);
        assert_eq!(p.left_m, [0.001, 0.002]);
        assert_eq!(p.right_m, [0.001, 0.002]);
    }

    #[test]
    fn bad_files_are_refused_naming_what_and_where() {
        for (text, says) in [
            ("", "empty"),
            (
                "distance_m,left_in,right_m\n0,0,0\n",
                "column 2 is `left_in`",
            ),
            ("distance_m,left_m\n0,0\n", "expected 3 columns"),
            (
                "distance_m,left_m,right_m\n0,0,0\n0.1,x,0\n",
                "line 3, column 2 (left_m): `x`",
            ),
            (
                "distance_m,left_m,right_m\n0,0,0\n0.1,0\n",
                "line 3: 2 fields",
            ),
            (
                "distance_m,left_m,right_m\n0,0,0\n0.1,0,0\n0.2,0,0\n0.5,0,0\n",
                "a gap at 0.200 m",
            ),
            ("distance_m,left_m,right_m\n0,0,0\n0,0,0\n", "must increase"),
            ("distance_m,left_m,right_m\n0,0,0\n", "1 samples"),
        ] {
            let e = ProfileFile::parse(text).expect_err(text);
            assert!(e.contains(says), "{text:?}: {e}");
        }
        let e = ProfileFile::read(Path::new("/nonexistent/road.csv")).expect_err("missing");
        assert!(
            e.to_string()
                .starts_with("/nonexistent/road.csv: cannot read"),
            "{e}"
        );
    }
}
