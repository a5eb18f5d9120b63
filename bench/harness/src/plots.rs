//! PNG plots of a modal identification: the stabilisation diagram of every band and the mode
//! shapes on the four body corners (as the paper's Fig. 13 draws them). Text uses DejaVu Sans
//! from Debian's fonts-dejavu-core, which the set-up installs.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use bumpstop_models::channels::ChannelRole;
use nalgebra::Complex;
use plotters::prelude::*;

use bumpstop_modal::identify::{Identification, IdentifiedMode};
use bumpstop_modal::stabilisation::Stability;

/// The TrueType font the plots' text is drawn in (DejaVu Sans, from fonts-dejavu-core).
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Why a plot was not drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The font at `path` did not load; `message` says why.
    #[error("{}: cannot load the plot font ({message}); install fonts-dejavu-core (.ci/setup does)", path.display())]
    Font {
        /// The font file.
        path: PathBuf,
        /// What the font loader said.
        message: String,
    },
    /// Drawing the plot to `path` failed; `message` says why.
    #[error("{}: cannot draw: {message}", path.display())]
    Draw {
        /// The PNG being drawn.
        path: PathBuf,
        /// What the drawing backend said.
        message: String,
    },
}

fn font() -> Result<(), PlotError> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let bytes = std::fs::read(FONT_PATH).map_err(|e| e.to_string())?;
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| "not a TrueType font".to_string())
        })
        .clone()
        .map_err(|message| PlotError::Font {
            path: FONT_PATH.into(),
            message,
        })
}

fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Stabilisation diagram: model order against frequency, one panel per band; stable poles
/// filled, frequency-only hollow, new ones as dots; identified modes as vertical lines.
pub fn stabilisation_diagram(path: &Path, ident: &Identification) -> Result<(), PlotError> {
    font()?;
    let err = draw_err(path);
    let height = 420 * ident.bands.len().max(1) as u32;
    let root = BitMapBackend::new(path, (1100, height)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let panels = root.split_evenly((ident.bands.len().max(1), 1));
    for (band, area) in ident.bands.iter().zip(panels.iter()) {
        let max_order = band.diagram.iter().map(|p| p.order).max().unwrap_or(2) as f64;
        let (lo, hi) = band.band_hz;
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{:?}: {} ({} Hz, {} block rows, lags from {})",
                    ident.method,
                    band.name,
                    band.rate_hz,
                    band.block_rows,
                    band.lag_offset + 1
                ),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(lo.max(0.0)..hi, 0.0..max_order + 2.0)
            .map_err(&err)?;
        chart
            .configure_mesh()
            .x_desc("frequency [Hz]")
            .y_desc("model order")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(&err)?;
        let points = |kind: Stability| {
            band.diagram
                .iter()
                .filter(move |p| p.stability == kind)
                .map(|p| (p.frequency_hz, p.order as f64))
        };
        chart
            .draw_series(
                points(Stability::New).map(|c| Circle::new(c, 1, BLACK.mix(0.35).filled())),
            )
            .map_err(&err)?;
        chart
            .draw_series(
                points(Stability::Frequency).map(|c| Circle::new(c, 3, RGBColor(230, 120, 0))),
            )
            .map_err(&err)?;
        chart
            .draw_series(points(Stability::Stable).map(|c| Circle::new(c, 3, BLUE.filled())))
            .map_err(&err)?
            .label("stable (f, ζ, MAC)")
            .legend(|(x, y)| Circle::new((x, y), 3, BLUE.filled()));
        for m in ident
            .modes
            .iter()
            .filter(|m| m.frequency_hz >= lo && m.frequency_hz <= hi)
        {
            let colour = if m.label.is_some() {
                RED
            } else {
                RGBColor(120, 120, 120)
            };
            chart
                .draw_series(LineSeries::new(
                    [(m.frequency_hz, 0.0), (m.frequency_hz, max_order + 2.0)],
                    colour.stroke_width(1),
                ))
                .map_err(&err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    m.label.map_or_else(|| "?".to_string(), |l| l.name()),
                    (m.frequency_hz, max_order + 1.0),
                    ("sans-serif", 13).into_font().color(&colour),
                )))
                .map_err(&err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(&err)?;
    }
    root.present().map_err(&err)
}

/// The shape of a mode on the body corners FL, FR, RL, RR, if the channels allow it.
fn corner_shape(m: &IdentifiedMode, roles: &[ChannelRole]) -> Option<[Complex<f64>; 4]> {
    if let Some(c) = &m.corner_shape {
        return Some(std::array::from_fn(|i| Complex::new(c[i].re, c[i].im)));
    }
    let at = |k: usize| {
        roles
            .iter()
            .position(|r| *r == ChannelRole::CornerAcceleration(bumpstop_models::Corner::ALL[k]))
            .map(|i| m.shape_values[i])
    };
    Some([at(0)?, at(1)?, at(2)?, at(3)?])
}

/// Mode shapes on the body corners: one panel per mode, real part as bars (phase-aligned, largest
/// corner = 1), imaginary part as dots.
pub fn mode_shapes(
    path: &Path,
    ident: &Identification,
    roles: &[ChannelRole],
) -> Result<(), PlotError> {
    font()?;
    let err = draw_err(path);
    let modes: Vec<(&IdentifiedMode, [Complex<f64>; 4])> = ident
        .modes
        .iter()
        .filter_map(|m| corner_shape(m, roles).map(|s| (m, s)))
        .collect();
    let cols = 4usize;
    let rows = modes.len().div_ceil(cols).max(1);
    let root = BitMapBackend::new(path, (300 * cols as u32, 260 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    for ((m, shape), area) in modes.iter().zip(root.split_evenly((rows, cols)).iter()) {
        let big = *shape
            .iter()
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .expect("four corners");
        let s: Vec<Complex<f64>> = shape.iter().map(|c| c / big).collect();
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{} {:.3} Hz",
                    m.label
                        .map_or_else(|| "unlabelled".to_string(), |l| l.name()),
                    m.frequency_hz
                ),
                ("sans-serif", 15),
            )
            .margin(8)
            .x_label_area_size(24)
            .y_label_area_size(36)
            .build_cartesian_2d((0..3).into_segmented(), -1.1..1.1)
            .map_err(&err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) => ["FL", "FR", "RL", "RR"]
                    .get(*i as usize)
                    .unwrap_or(&"")
                    .to_string(),
                _ => String::new(),
            })
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(&err)?;
        chart
            .draw_series(s.iter().enumerate().map(|(i, c)| {
                let (y0, y1) = if c.re >= 0.0 {
                    (0.0, c.re)
                } else {
                    (c.re, 0.0)
                };
                Rectangle::new(
                    [
                        (SegmentValue::Exact(i as i32), y0),
                        (SegmentValue::Exact(i as i32 + 1), y1),
                    ],
                    BLUE.mix(0.6).filled(),
                )
            }))
            .map_err(&err)?;
        chart
            .draw_series(s.iter().enumerate().map(|(i, c)| {
                Circle::new((SegmentValue::CenterOf(i as i32), c.im), 3, RED.filled())
            }))
            .map_err(&err)?;
    }
    root.present().map_err(&err)
}

/// Measured vs true vertical displacement of the camera over time for one demo run (as the
/// paper's Fig. 19–20 draw it).
#[cfg(feature = "render")]
pub fn displacement(path: &Path, run: &crate::demo::DemoRun) -> Result<(), PlotError> {
    font()?;
    let err = draw_err(path);
    let mm = |v: Option<f64>| v.map(|v| v * 1e3);
    let (t0, t1) = (
        run.series.first().map_or(0.0, |s| s.time_s),
        run.series.last().map_or(1.0, |s| s.time_s),
    );
    let values: Vec<f64> = run
        .series
        .iter()
        .flat_map(|s| [mm(s.truth_m), mm(s.exact_m)])
        .flatten()
        .collect();
    let lo = values.iter().copied().fold(0.0, f64::min) - 10.0;
    let hi = values.iter().copied().fold(0.0, f64::max) + 15.0;
    let root = BitMapBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "70 mm bump at {:.0} km/h: camera vertical displacement",
                run.speed_kmh
            ),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("displacement [mm]")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(&err)?;
    let series = |pick: fn(&crate::demo::SeriesPoint) -> Option<f64>| {
        run.series
            .iter()
            .filter_map(move |s| pick(s).map(|v| (s.time_s, (v * 1e3).clamp(lo, hi))))
            .collect::<Vec<_>>()
    };
    for (name, color, points) in [
        ("truth (MuJoCo)", RED, series(|s| s.truth_m)),
        (
            "paper eq. (3)-(7)",
            RGBColor(150, 150, 150),
            series(|s| s.paper_m),
        ),
        (
            "vision (markers agree, IMU prior)",
            RGBColor(0, 150, 0),
            series(|s| s.vision_m),
        ),
        ("exact (stereo + IMU)", BLUE, series(|s| s.exact_m)),
    ] {
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(&err)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(&err)?;
    root.present().map_err(&err)
}

/// A validation's fault degrees: the model-based verdict's ratio (with its 95 % interval)
/// against the true one, and the diagonal they should lie on.
pub fn degree_plot(path: &Path, points: &[(f64, f64, [f64; 2])]) -> Result<(), PlotError> {
    font()?;
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (640, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let hi = points
        .iter()
        .map(|p| p.0.max(p.2[1]))
        .fold(1.05f64, f64::max)
        .min(1.6);
    let lo = points
        .iter()
        .map(|p| p.0.min(p.2[0]))
        .fold(0.5f64, f64::min)
        .max(0.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("fault degree: fitted against true", ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(52)
        .build_cartesian_2d(lo..hi, lo..hi)
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("true ratio of the faulted part")
        .y_desc("fitted ratio (95 % interval)")
        .draw()
        .map_err(&err)?;
    chart
        .draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.mix(0.4)))
        .map_err(&err)?;
    // Runs of one truth are spread sideways a little so their intervals stay apart.
    let spread = 0.004;
    let mut seen: Vec<(f64, usize)> = Vec::new();
    let placed: Vec<(f64, f64, [f64; 2])> = points
        .iter()
        .map(|&(t, r, i)| {
            let k = match seen.iter_mut().find(|(v, _)| (*v - t).abs() < 1e-9) {
                Some((_, n)) => {
                    *n += 1;
                    *n
                }
                None => {
                    seen.push((t, 0));
                    0
                }
            };
            (t + spread * (k as f64 - 2.0), r, i)
        })
        .collect();
    chart
        .draw_series(placed.iter().map(|&(x, _, [a, b])| {
            PathElement::new([(x, a), (x, b)], BLUE.mix(0.6).stroke_width(1))
        }))
        .map_err(&err)?;
    chart
        .draw_series(
            placed
                .iter()
                .map(|&(x, r, _)| Circle::new((x, r), 3, BLUE.filled())),
        )
        .map_err(&err)?;
    root.present().map_err(&err)?;
    Ok(())
}

/// A fault sweep as the paper draws it (Figs. 14, 16, 17): the body modes' natural frequency,
/// damping ratio and shape change (1 − MAC) against the faulted part's ratio.
pub fn sweep_plot(
    path: &Path,
    title: &str,
    points: &[crate::sweep::SweepPoint],
) -> Result<(), PlotError> {
    use bumpstop_models::ModeLabel;
    font()?;
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (1500, 460)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let panels = root.split_evenly((1, 3));
    let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
        (a.min(p.ratio), b.max(p.ratio))
    });
    let series = |label: ModeLabel, pick: fn(&crate::sweep::SweptMode) -> f64| {
        points
            .iter()
            .filter_map(move |p| {
                let m = p.modes.iter().find(|m| m.label == label)?;
                Some((p.ratio, pick(m)))
            })
            .collect::<Vec<_>>()
    };
    type Pick = fn(&crate::sweep::SweptMode) -> f64;
    let picks: [(&str, Pick); 3] = [
        ("natural frequency [Hz]", |m| m.frequency_hz),
        ("damping ratio", |m| m.damping_ratio),
        ("shape change 1 − MAC", |m| m.shape_change),
    ];
    let colours = [BLUE, RED, RGBColor(230, 140, 0)];
    for ((name, pick), area) in picks.iter().zip(panels.iter()) {
        let all: Vec<f64> = [ModeLabel::Bounce, ModeLabel::Pitch, ModeLabel::Roll]
            .iter()
            .flat_map(|&l| series(l, *pick).into_iter().map(|p| p.1))
            .collect();
        let (ymin, ymax) = all
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let pad = ((ymax - ymin) * 0.08).max(1e-6);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{title}: {name}"), ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(lo..hi, (ymin - pad)..(ymax + pad))
            .map_err(&err)?;
        chart
            .configure_mesh()
            .x_desc("ratio of the faulted part")
            .y_desc(*name)
            .draw()
            .map_err(&err)?;
        for (label, colour) in [ModeLabel::Bounce, ModeLabel::Pitch, ModeLabel::Roll]
            .iter()
            .zip(colours)
        {
            chart
                .draw_series(LineSeries::new(
                    series(*label, *pick),
                    colour.stroke_width(2),
                ))
                .map_err(&err)?
                .label(label.name())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3))
            .draw()
            .map_err(&err)?;
    }
    root.present().map_err(&err)?;
    Ok(())
}

/// A change detector's ROC: per threshold, false alarms per hour of healthy driving against
/// the share of faults detected within their target; the design threshold ringed.
pub fn roc_plot(path: &Path, points: &[(f64, f64, f64)], design: f64) -> Result<(), PlotError> {
    font()?;
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (640, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let hi = points.iter().map(|p| p.1).fold(0.2f64, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "change detector: ROC over the threshold h",
            ("sans-serif", 20),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..hi, 0.0..1.05)
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("false alarms per hour (healthy driving)")
        .y_desc("faults detected within target")
        .draw()
        .map_err(&err)?;
    chart
        .draw_series(LineSeries::new(
            points.iter().map(|p| (p.1, p.2)),
            BLUE.stroke_width(2),
        ))
        .map_err(&err)?;
    chart
        .draw_series(
            points
                .iter()
                .map(|p| Circle::new((p.1, p.2), 3, BLUE.filled())),
        )
        .map_err(&err)?;
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.0 == design)
                .map(|p| Circle::new((p.1, p.2), 8, RED.stroke_width(2))),
        )
        .map_err(&err)?;
    root.present().map_err(&err)
}

/// Times to detect per fault group (`(name, delays s)`), one column of points each.
pub fn delay_plot(path: &Path, groups: &[(String, Vec<f64>)]) -> Result<(), PlotError> {
    font()?;
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (640, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let hi = groups
        .iter()
        .flat_map(|g| g.1.iter().copied())
        .fold(60.0f64, f64::max)
        * 1.1;
    let n = groups.len();
    let mut chart = ChartBuilder::on(&root)
        .caption("time to detect from the onset", ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(52)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..hi)
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_labels(n.max(1))
        .x_label_formatter(&|x| {
            let k = x.round();
            if (x - k).abs() < 0.01 && k >= 0.0 {
                groups
                    .get(k as usize)
                    .map_or(String::new(), |g| g.0.clone())
            } else {
                String::new()
            }
        })
        .y_desc("s")
        .draw()
        .map_err(&err)?;
    for (k, (_, delays)) in groups.iter().enumerate() {
        let m = delays.len().max(1) as f64;
        chart
            .draw_series(delays.iter().enumerate().map(|(i, &d)| {
                let x = k as f64 + 0.3 * (i as f64 / m - 0.5);
                Circle::new((x, d), 3, BLUE.mix(0.7).filled())
            }))
            .map_err(&err)?;
    }
    root.present().map_err(&err)
}

/// A profile's displacement PSD per track against ISO 8608's class limits (log–log): each
/// track's bins and its fitted slope(s), the limits between classes A–H as grey lines.
pub fn road_psd(
    path: &Path,
    tracks: &[(&str, &bumpstop_models::road::classify::TrackClass)],
) -> Result<(), PlotError> {
    use bumpstop_models::road::N0_CYCLES_PER_M;
    font()?;
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (720, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let (lo, hi) = (0.01_f64, 3.0_f64);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "displacement PSD against ISO 8608's classes",
            ("sans-serif", 20),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d((lo..hi).log_scale(), (1e-9_f64..1e-1).log_scale())
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("spatial frequency n, cycles/m")
        .y_desc("Gd(n), m³")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(&err)?;
    // The limits between classes: Gd(n0) = 32e-6 · 4^k, waviness 2.
    for k in 0..8 {
        let g = 32e-6 * 4f64.powi(k);
        chart
            .draw_series(LineSeries::new(
                [lo, hi].map(|n| (n, g * (n / N0_CYCLES_PER_M).powi(-2))),
                RGBColor(190, 190, 190),
            ))
            .map_err(&err)?;
    }
    let colours = [BLUE, RED];
    for ((name, t), colour) in tracks.iter().zip(colours) {
        chart
            .draw_series(
                t.psd
                    .iter()
                    .map(|b| Circle::new((b.n_cycles_per_m, b.gd_m3), 3, colour.filled())),
            )
            .map_err(&err)?
            .label(format!(
                "{name}: class {:?}, w {:.2}",
                t.class,
                t.reported().waviness
            ))
            .legend(move |(x, y)| Circle::new((x, y), 4, colour.filled()));
        let s = t.reported();
        let line = |n: f64| {
            let w = match s.waviness_low {
                Some(low) if n < N0_CYCLES_PER_M => low,
                _ => s.waviness,
            };
            (n, s.gd_n0_m3 * (n / N0_CYCLES_PER_M).powf(-w))
        };
        let [a, b] = t.band_cycles_per_m;
        let points: Vec<(f64, f64)> = (0..=40)
            .map(|i| line(a * (b / a).powf(i as f64 / 40.0)))
            .collect();
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(&err)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(&err)?;
    root.present().map_err(&err)
}
