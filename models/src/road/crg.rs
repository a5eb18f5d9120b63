//! OpenCRG road surfaces (`.crg`, ASAM): the header's blocks, the elevation grid in any of the
//! four data formats (LRFI, LDFI: text of 10 or 20 characters a number; KRBI, KDBI: big-endian
//! IEEE 4 or 8 bytes), and the two tracks a car of a given track width rides along the
//! reference line.
//!
//! The grid is taken as the file holds it: cross sections every `REFERENCE_LINE_INCREMENT`
//! along the reference line (u), long sections at the lateral positions (v, positive to the
//! left) the `D:` channels or `LONG_SECTION_V_*` give. A track's height is interpolated
//! linearly between the long sections on either side of it. The reference line's heading does
//! not change the profile; files that carry its slope or banking, apply modifiers or include
//! other files are refused, naming what.

use super::profile_file::ProfileFile;

/// The data formats, by their `#:` name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    /// Text, 10 characters a number, 8 a record, each cross section from a new record.
    Lrfi,
    /// Text, 20 characters a number, 4 a record, each cross section from a new record.
    Ldfi,
    /// Big-endian f32, records filled in turn.
    Krbi,
    /// Big-endian f64, records filled in turn.
    Kdbi,
}

/// An OpenCRG elevation grid.
#[derive(Debug, Clone, PartialEq)]
pub struct CrgGrid {
    /// u of the first cross section, m.
    pub start_u_m: f64,
    /// Distance between cross sections, m.
    pub step_u_m: f64,
    /// Each long section's lateral position, m (positive to the left), increasing.
    pub v_m: Vec<f64>,
    /// Elevation per cross section, per long section, m; NaN where the file has none.
    pub z_m: Vec<Vec<f64>>,
}

/// A channel of `$KD_Definition`.
#[derive(Debug, Clone, PartialEq)]
enum Channel {
    /// The reference line's u, m.
    U,
    /// The reference line's heading (does not change the profile).
    Phi,
    /// A long section, at its v if the name gives it.
    Section(Option<f64>),
}

impl CrgGrid {
    /// Parses a file's bytes; what was wrong, naming the block, key, channel or record.
    pub fn parse(bytes: &[u8]) -> Result<Self, String> {
        let end = find_separator(bytes).ok_or(
            "no `$$$$` line: expected the header's blocks, then a line of $ before the data",
        )?;
        let header: String = bytes[..end.0].iter().map(|&b| char::from(b)).collect();
        let data = &bytes[end.1..];
        let mut block = String::new();
        let mut road = std::collections::HashMap::new();
        let mut format = None;
        let mut channels = Vec::new();
        for (n, raw) in header.lines().enumerate() {
            let line = raw.trim_end();
            if line.starts_with('*') || line.starts_with("$!") {
                continue;
            }
            if let Some(name) = line.strip_prefix('$') {
                block = name
                    .split('!')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_ascii_uppercase();
                match block.as_str() {
                    "ROAD_CRG_MODS" => {
                        return Err(format!(
                            "line {}: a $ROAD_CRG_MODS block; its modifiers are not applied here \
                             (write the file with them applied)",
                            n + 1
                        ));
                    }
                    "ROAD_CRG_FILE" => {
                        return Err(format!(
                            "line {}: a $ROAD_CRG_FILE block refers to other files; give the \
                             file that holds the data",
                            n + 1
                        ));
                    }
                    _ => {}
                }
                continue;
            }
            let content = line.split('!').next().unwrap_or("").trim();
            if content.is_empty() {
                continue;
            }
            match block.as_str() {
                "ROAD_CRG" => {
                    if let Some((key, value)) = content.split_once('=') {
                        let key = key.trim().to_ascii_uppercase();
                        let value: f64 = value.trim().parse().map_err(|_| {
                            format!(
                                "line {}: $ROAD_CRG {key} = `{}`: expected a number",
                                n + 1,
                                value.trim()
                            )
                        })?;
                        road.insert(key, value);
                    }
                }
                "KD_DEFINITION" => {
                    if let Some(name) = content.strip_prefix("#:") {
                        format = Some(match name.trim().to_ascii_uppercase().as_str() {
                            "LRFI" => Format::Lrfi,
                            "LDFI" => Format::Ldfi,
                            "KRBI" => Format::Krbi,
                            "KDBI" => Format::Kdbi,
                            other => {
                                return Err(format!(
                                    "line {}: data format `{other}`; expected LRFI, LDFI, KRBI \
                                     or KDBI",
                                    n + 1
                                ));
                            }
                        });
                    } else if let Some(definition) = content.strip_prefix("D:") {
                        channels
                            .push(channel(definition).map_err(|e| format!("line {}: {e}", n + 1))?);
                    }
                }
                _ => {}
            }
        }
        let format = format.unwrap_or(Format::Krbi);
        if channels.is_empty() {
            return Err("$KD_Definition: no `D:` channel; expected the long sections".into());
        }
        let values = decode(data, format, channels.len())?;
        let rows = values.len() / channels.len();
        let mut table: Vec<Vec<f64>> = (0..rows)
            .map(|r| values[r * channels.len()..(r + 1) * channels.len()].to_vec())
            .collect();
        // Kernel formats fill their last record with NaN: rows of NaN alone are that filling.
        while table.last().is_some_and(|r| r.iter().all(|v| v.is_nan())) {
            table.pop();
        }
        if table.len() < 2 {
            return Err(format!(
                "data: {} cross section(s); expected at least 2",
                table.len()
            ));
        }
        Self::from_table(&road, &channels, &table)
    }

    /// The grid from the header's keys, the channels and the data's rows.
    fn from_table(
        road: &std::collections::HashMap<String, f64>,
        channels: &[Channel],
        table: &[Vec<f64>],
    ) -> Result<Self, String> {
        let key = |k: &str| road.get(k).copied();
        let u_column = channels.iter().position(|c| *c == Channel::U);
        let (start_u_m, step_u_m) = match u_column {
            Some(c) => {
                let (first, second) = (table[0][c], table[1][c]);
                let step = second - first;
                for (r, pair) in table.windows(2).enumerate() {
                    if ((pair[1][c] - pair[0][c]) - step).abs() > 1e-6 * step.abs().max(1.0) {
                        return Err(format!(
                            "data: the reference line's u steps from {} to {} m at cross section {}; expected even steps of {step} m",
                            pair[0][c],
                            pair[1][c],
                            r + 2
                        ));
                    }
                }
                (first, step)
            }
            None => (
                key("REFERENCE_LINE_START_U").unwrap_or(0.0),
                key("REFERENCE_LINE_INCREMENT").ok_or(
                    "$ROAD_CRG: no REFERENCE_LINE_INCREMENT and no u channel; expected the \
                     cross sections' spacing",
                )?,
            ),
        };
        if !(step_u_m.is_finite() && step_u_m > 0.0) {
            return Err(format!(
                "$ROAD_CRG REFERENCE_LINE_INCREMENT = {step_u_m}: expected a spacing > 0 m"
            ));
        }
        let sections: Vec<(usize, Option<f64>)> = channels
            .iter()
            .enumerate()
            .filter_map(|(i, c)| match c {
                Channel::Section(v) => Some((i, *v)),
                _ => None,
            })
            .collect();
        if sections.len() < 2 {
            return Err(format!(
                "$KD_Definition: {} long section(s); expected at least 2 across the road",
                sections.len()
            ));
        }
        let v_m: Vec<f64> = if sections.iter().all(|(_, v)| v.is_some()) {
            sections.iter().map(|(_, v)| v.unwrap_or(0.0)).collect()
        } else {
            let right = key("LONG_SECTION_V_RIGHT").ok_or(
                "$ROAD_CRG: no LONG_SECTION_V_RIGHT, and the long sections do not name their v",
            )?;
            let increment = match key("LONG_SECTION_V_INCREMENT") {
                Some(i) => i,
                None => {
                    let left = key("LONG_SECTION_V_LEFT").ok_or(
                        "$ROAD_CRG: no LONG_SECTION_V_LEFT or LONG_SECTION_V_INCREMENT, and the \
                         long sections do not name their v",
                    )?;
                    (left - right) / (sections.len() - 1) as f64
                }
            };
            (0..sections.len())
                .map(|k| right + k as f64 * increment)
                .collect()
        };
        if v_m.windows(2).any(|w| w[1] <= w[0]) {
            return Err(format!(
                "the long sections' v ({}) do not increase from right to left",
                v_m.iter()
                    .map(|v| format!("{v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        let z_m = table
            .iter()
            .map(|row| sections.iter().map(|(i, _)| row[*i]).collect())
            .collect();
        Ok(Self {
            start_u_m,
            step_u_m,
            v_m,
            z_m,
        })
    }

    /// The elevation `v` m left of the reference line at cross section `row`, interpolated
    /// between the long sections either side; an empty (NaN) long section takes the nearest
    /// value in its cross section. `None` outside the grid's width or in an empty cross
    /// section.
    pub fn at(&self, row: usize, v: f64) -> Option<f64> {
        let (first, last) = (self.v_m[0], self.v_m[self.v_m.len() - 1]);
        if !(first..=last).contains(&v) {
            return None;
        }
        let z = &self.z_m[row];
        let filled = |k: usize| -> Option<f64> {
            if !z[k].is_nan() {
                return Some(z[k]);
            }
            (1..z.len()).find_map(|d| {
                [k.checked_sub(d), Some(k + d)]
                    .into_iter()
                    .flatten()
                    .filter_map(|j| z.get(j).copied())
                    .find(|x| !x.is_nan())
            })
        };
        let k = self
            .v_m
            .windows(2)
            .position(|w| v <= w[1])
            .unwrap_or(self.v_m.len() - 2);
        let f = (v - self.v_m[k]) / (self.v_m[k + 1] - self.v_m[k]);
        Some(filled(k)? * (1.0 - f) + filled(k + 1)? * f)
    }

    /// The two tracks of a car of `track_m` centred on the reference line: the left wheels
    /// at v = +track/2, the right at −track/2, at every cross section.
    pub fn tracks(&self, track_m: f64) -> Result<ProfileFile, String> {
        let half = track_m / 2.0;
        let track = |v: f64| -> Result<Vec<f64>, String> {
            (0..self.z_m.len())
                .map(|row| {
                    self.at(row, v).ok_or_else(|| {
                        let u = self.start_u_m + row as f64 * self.step_u_m;
                        if (self.v_m[0]..=self.v_m[self.v_m.len() - 1]).contains(&v) {
                            format!("cross section at u = {u} m holds no elevation")
                        } else {
                            format!(
                                "the road spans v = {} to {} m; a track {track_m} m wide needs ±{half} m",
                                self.v_m[0],
                                self.v_m[self.v_m.len() - 1]
                            )
                        }
                    })
                })
                .collect()
        };
        Ok(ProfileFile {
            start_m: self.start_u_m,
            step_m: self.step_u_m,
            left_m: track(half)?,
            right_m: track(-half)?,
        })
    }
}

/// Where the header ends: the `$$$$` line's start and the data's first byte.
fn find_separator(bytes: &[u8]) -> Option<(usize, usize)> {
    let mut start = 0;
    while start < bytes.len() {
        let end = bytes[start..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |p| start + p);
        if bytes[start..end].starts_with(b"$$$$") {
            return Some((start, (end + 1).min(bytes.len())));
        }
        start = end + 1;
    }
    None
}

/// A `D:` channel from its definition `name,unit`.
fn channel(definition: &str) -> Result<Channel, String> {
    let (name, unit) = definition
        .split_once(',')
        .map_or((definition, ""), |(n, u)| {
            (n, u.split(',').next().unwrap_or(""))
        });
    let (name, unit) = (
        name.trim().to_ascii_lowercase(),
        unit.trim().to_ascii_lowercase(),
    );
    if name.starts_with("reference line u") {
        return Ok(Channel::U);
    }
    if name.starts_with("reference line phi") {
        return Ok(Channel::Phi);
    }
    if name.starts_with("reference line slope") || name.starts_with("reference line banking") {
        return Err(format!(
            "channel `{name}`: the reference line's slope and banking are not taken here; \
             expected elevations relative to a level reference line"
        ));
    }
    if name.starts_with("long section") {
        if unit != "m" {
            return Err(format!(
                "channel `{name}` in `{unit}`: expected elevations in m"
            ));
        }
        let v = name
            .split_once("v =")
            .or_else(|| name.split_once("v="))
            .map(|(_, v)| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("channel `{name}`: expected v = a number"))
            })
            .transpose()?;
        return Ok(Channel::Section(v));
    }
    Err(format!(
        "channel `{name}`: expected `reference line u`, `reference line phi` or `long section …`"
    ))
}

/// The data's numbers, row after row, `channels` a row.
fn decode(data: &[u8], format: Format, channels: usize) -> Result<Vec<f64>, String> {
    match format {
        Format::Krbi => Ok(data
            .chunks_exact(4)
            .map(|b| f64::from(f32::from_be_bytes([b[0], b[1], b[2], b[3]])))
            .collect()),
        Format::Kdbi => Ok(data
            .chunks_exact(8)
            .map(|b| f64::from_be_bytes(b.try_into().expect("8 bytes")))
            .collect()),
        Format::Lrfi | Format::Ldfi => {
            let width = if format == Format::Lrfi { 10 } else { 20 };
            let per_record = 80 / width;
            let records_per_row = channels.div_ceil(per_record);
            let text: String = data.iter().map(|&b| char::from(b)).collect();
            let lines: Vec<&str> = text
                .lines()
                .map(|l| l.trim_end_matches('\r'))
                .filter(|l| !l.trim().is_empty())
                .collect();
            let mut values = Vec::new();
            for (r, row) in lines.chunks(records_per_row).enumerate() {
                let mut cells = Vec::new();
                for line in row {
                    let chars: Vec<char> = line.chars().collect();
                    for field in chars.chunks(width) {
                        let s: String = field.iter().collect();
                        if !s.trim().is_empty() {
                            cells.push(s);
                        }
                    }
                }
                if cells.len() != channels {
                    return Err(format!(
                        "data: cross section {} holds {} numbers; expected {channels}, one per channel",
                        r + 1,
                        cells.len()
                    ));
                }
                for s in cells {
                    let t = s.trim();
                    values.push(if t.starts_with('*') {
                        f64::NAN
                    } else {
                        t.parse().map_err(|_| {
                            format!("data: cross section {}: `{t}` is not a number", r + 1)
                        })?
                    });
                }
            }
            Ok(values)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "$CT\nA straight test road\n$ROAD_CRG\nREFERENCE_LINE_START_U = 0.0\n\
        REFERENCE_LINE_END_U = 2.0\nREFERENCE_LINE_INCREMENT = 1.0\nLONG_SECTION_V_RIGHT = -1.0\n\
        LONG_SECTION_V_LEFT = 1.0\n$KD_Definition\n#:LRFI\nD:long section 1,m\n\
        D:long section 2,m\nD:long section 3,m\n$!***\n* a comment\n";

    #[test]
    fn a_text_grid_gives_both_tracks_between_its_long_sections() {
        let text = format!(
            "{HEADER}$$$$$$$$10$$$$$$$$20\n 0.0000000 0.0100000 0.0200000\n 0.0100000 *missing* 0.0300000\n 0.0200000 0.0200000 0.0200000\n"
        );
        let grid = CrgGrid::parse(text.as_bytes()).unwrap();
        assert_eq!(grid.v_m, [-1.0, 0.0, 1.0]);
        let p = grid.tracks(1.0).unwrap();
        assert_eq!(p.step_m, 1.0);
        // Left at v = +0.5: halfway between 0.01 and 0.02; right at −0.5.
        assert!((p.left_m[0] - 0.015).abs() < 1e-9 && (p.right_m[0] - 0.005).abs() < 1e-9);
        // The empty middle takes the nearest value of its cross section.
        assert!((p.left_m[1] - 0.02).abs() < 1e-9, "{:?}", p.left_m);
        let e = grid.tracks(3.0).unwrap_err();
        assert!(e.contains("needs ±1.5 m"), "{e}");
    }

    #[test]
    fn binary_grids_read_as_big_endian() {
        let header = HEADER.replace("#:LRFI", "#:KDBI");
        let mut bytes = format!("{header}$$$$\n").into_bytes();
        for v in [
            0.0,
            0.01,
            0.02,
            0.01,
            0.02,
            0.03,
            0.02,
            0.02,
            0.02,
            f64::NAN,
        ] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        let grid = CrgGrid::parse(&bytes).unwrap();
        assert_eq!(grid.z_m.len(), 3);
        assert_eq!(grid.z_m[1], [0.01, 0.02, 0.03]);
        let header = HEADER.replace("#:LRFI", "#:KRBI");
        let mut bytes = format!("{header}$$$$\n").into_bytes();
        for v in [0.0f32, 0.5, 1.0, 0.25, 0.5, 0.75] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(CrgGrid::parse(&bytes).unwrap().z_m[1], [0.25, 0.5, 0.75]);
    }

    #[test]
    fn what_is_not_taken_is_named() {
        for (text, want) in [
            (
                HEADER.replace("$CT", "$ROAD_CRG_MODS\nSCALE_Z = 2\n$CT"),
                "ROAD_CRG_MODS",
            ),
            (
                HEADER.replace("D:long section 1,m", "D:reference line slope,m/m"),
                "slope",
            ),
            (
                HEADER.replace("D:long section 1,m", "D:long section 1,mm"),
                "expected elevations in m",
            ),
            (HEADER.replace("#:LRFI", "#:XYZI"), "data format `XYZI`"),
        ] {
            let rows = " 0.0000000 0.0000000 0.0000000\n".repeat(2);
            let e = CrgGrid::parse(format!("{text}$$$$\n{rows}").as_bytes()).unwrap_err();
            assert!(e.contains(want), "{e}");
        }
        let e = CrgGrid::parse(HEADER.as_bytes()).unwrap_err();
        assert!(e.contains("$$$$"), "{e}");
        let rows = " 0.0000000 0.0000000\n 0.0000000 0.0000000 0.0000000\n";
        let e = CrgGrid::parse(format!("{HEADER}$$$$\n{rows}").as_bytes()).unwrap_err();
        assert!(e.contains("cross section 1 holds 2 numbers"), "{e}");
    }
}
