//! The SSI benchmark (`bumpstop bench ssi`): 600 s × 4 channels at 100 Hz (the reference
//! model's class-B response at 20 km/h), 40 block rows, orders 2…80, full stabilisation and
//! clustering, one core: the plain pass alone and with the jackknife, the correlations, the
//! road-model fit, and the peak memory of an hour streamed from CSV and from MCAP.

use anyhow::Result;
use serde::Serialize;

/// What the benchmark measured (times are medians of the repetitions).
#[derive(Debug, Clone, Serialize)]
pub struct SsiFigures {
    /// Samples per channel of the 600 s record.
    pub samples: usize,
    /// Channels identified (the corners' accelerations).
    pub channels: usize,
    /// One identification of the record without the jackknife, ms.
    pub identify_ms: f64,
    /// The fastest of those repetitions, ms.
    pub identify_fastest_ms: f64,
    /// Repetitions of each timing (at least 1).
    pub repeat: usize,
    /// The record's correlations alone, ms.
    pub correlations_ms: f64,
    /// One identification with the default jackknife, ms.
    pub identify_with_jackknife_ms: f64,
    /// The identification target, ms ([`TARGET_MS`]).
    pub target_ms: f64,
    /// Size of the hour's CSV file, MB (10⁶ bytes).
    pub hour_csv_mb: f64,
    /// How far identifying the hour streamed from CSV raised the peak resident set, MiB.
    pub hour_peak_rss_growth_mb: f64,
    /// Size of the hour's MCAP recording, MB (10⁶ bytes).
    pub hour_mcap_mb: f64,
    /// How far identifying the hour streamed from MCAP raised the peak resident set, MiB.
    pub hour_mcap_peak_rss_growth_mb: f64,
    /// How far reading that MCAP whole into memory raised it (the control), MiB.
    pub hour_mcap_in_memory_growth_mb: f64,
    /// The road-model fit with its jackknife on the record's spectra, timed once, ms.
    pub road_model_fit_ms: f64,
    /// Iterations the road-model fit took.
    pub road_model_iterations: usize,
    /// Windows averaged into the spectra the road model fits.
    pub road_model_windows: usize,
    /// Jackknife groups of the default identification (not serialised).
    #[serde(skip)]
    pub jackknife_groups: usize,
    /// Jackknife replicates of the road-model fit (not serialised).
    #[serde(skip)]
    pub road_model_replicates: usize,
}

/// The identification target of one 600 s record, ms.
pub const TARGET_MS: f64 = 30.0;

/// Runs the benchmark, each timing `repeat` times.
pub fn measure(repeat: usize) -> Result<SsiFigures> {
    use bumpstop_models::Scenario;
    use bumpstop_models::linear_run::{Noise, linear_road_record};

    use bumpstop_modal::identify::IdentifyConfig;
    use bumpstop_modal::labels::Projection;
    let s = Scenario::from_toml(
        "speed_kmh = 20.0\nduration_s = 600.0\n[road]\nclass = \"B\"\nseed = 1\n",
        "bench",
    )?;
    let full = linear_road_record(
        &s,
        100.0,
        Some(Noise {
            fraction: 0.05,
            seed: 1,
        }),
    )?;
    let record = full
        .select(&bumpstop_models::channels::CORNER_ACCELERATIONS)
        .map_err(|m| anyhow::anyhow!("missing channel {m}"))?;
    let exact = s.reference().modes();
    let projection = Projection {
        car: s.reference(),
        camera_x_m: s.camera.mount(&s.vehicle).x_m,
    };
    let timings = IdentifyTimings::measure(&record, &projection, &exact, repeat)?;
    let road = RoadModelRun::measure(&s, &record, &projection)?;
    let spectra = road.input.spectra.as_ref().expect("the road is known");
    let hour = HourMemory::measure(&full, &record, &projection, &exact)?;
    Ok(SsiFigures {
        samples: record.len(),
        channels: record.names.len(),
        identify_ms: timings.plain_s * 1e3,
        identify_fastest_ms: timings.fastest_s * 1e3,
        repeat: repeat.max(1),
        correlations_ms: timings.correlations_s * 1e3,
        identify_with_jackknife_ms: timings.with_jackknife_s * 1e3,
        target_ms: TARGET_MS,
        hour_csv_mb: hour.csv_mb,
        hour_peak_rss_growth_mb: hour.csv_growth_mb,
        hour_mcap_mb: hour.mcap_mb,
        hour_mcap_peak_rss_growth_mb: hour.mcap_growth_mb,
        hour_mcap_in_memory_growth_mb: hour.in_memory_growth_mb,
        road_model_fit_ms: road.fit_s * 1e3,
        road_model_iterations: road.fit.iterations,
        road_model_windows: spectra.windows,
        jackknife_groups: IdentifyConfig::default().jackknife_groups,
        road_model_replicates: road.fit.replicates.len(),
    })
}

/// The median and the fastest of `repeat` (at least 1) runs of `run`, s: on a shared machine
/// the slow ones are its other work, not the code's.
fn median_and_fastest_s(repeat: usize, run: &dyn Fn() -> Result<()>) -> Result<(f64, f64)> {
    use std::time::Instant;
    let mut runs = Vec::new();
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        run()?;
        runs.push(t.elapsed().as_secs_f64());
    }
    runs.sort_by(f64::total_cmp);
    Ok((runs[runs.len() / 2], runs[0]))
}

/// The identification's timings on the 600 s record, s.
struct IdentifyTimings {
    /// Median identification without the jackknife.
    plain_s: f64,
    /// Fastest identification without the jackknife.
    fastest_s: f64,
    /// Median of the correlations alone.
    correlations_s: f64,
    /// Median identification with the default jackknife.
    with_jackknife_s: f64,
}

impl IdentifyTimings {
    /// Times the plain identification, the correlations alone and the identification with the
    /// default jackknife, in that order, each `repeat` times.
    fn measure(
        record: &bumpstop_models::channels::ChannelRecord,
        projection: &bumpstop_modal::labels::Projection,
        exact: &[bumpstop_models::Mode],
        repeat: usize,
    ) -> Result<Self> {
        use bumpstop_modal::identify::{IdentifyConfig, identify};
        let time = |jackknife_groups: usize| {
            let cfg = IdentifyConfig {
                jackknife_groups,
                ..IdentifyConfig::default()
            };
            median_and_fastest_s(repeat, &|| {
                identify(record, projection, exact, &cfg)?;
                Ok(())
            })
        };
        let (plain_s, fastest_s) = time(0)?;
        let (correlations_s, _) = median_and_fastest_s(repeat, &|| {
            bumpstop_modal::identify::correlations_of(record, &IdentifyConfig::default())?;
            Ok(())
        })?;
        let (with_jackknife_s, _) = time(IdentifyConfig::default().jackknife_groups)?;
        Ok(Self {
            plain_s,
            fastest_s,
            correlations_s,
            with_jackknife_s,
        })
    }
}

/// The road-model fit on the record, timed once; its input and result are kept for the
/// figures (and stay held while the memory is measured after it).
struct RoadModelRun {
    /// The record's correlations and spectra under the road's kinematics.
    input: bumpstop_modal::identify::CorrelationInput,
    /// The fit with its jackknife.
    fit: bumpstop_modal::road_model::RoadModelFit,
    /// How long the fit took, s.
    fit_s: f64,
}

impl RoadModelRun {
    /// Computes the record's spectra under the scenario's road and times the fit on them.
    fn measure(
        s: &bumpstop_models::Scenario,
        record: &bumpstop_models::channels::ChannelRecord,
        projection: &bumpstop_modal::labels::Projection,
    ) -> Result<Self> {
        use bumpstop_modal::identify::IdentifyConfig;
        let model_cfg = IdentifyConfig {
            road: Some(bumpstop_modal::road::RoadKinematics {
                speed_mps: s.speed_mps,
                wheelbase_m: s.vehicle.wheelbase_m,
            }),
            ..IdentifyConfig::default()
        };
        let input = bumpstop_modal::identify::correlations_of(record, &model_cfg)?;
        let spectra = input.spectra.as_ref().expect("the road is known");
        let t = std::time::Instant::now();
        let fit = bumpstop_modal::road_model::fit(
            spectra,
            &input.roles(),
            &projection.car,
            projection.camera_x_m,
            model_cfg.road.expect("set above"),
            model_cfg.fit_options(),
        )?;
        let fit_s = t.elapsed().as_secs_f64();
        Ok(Self { input, fit, fit_s })
    }
}

/// An hour of the record (the 600 s six times) on disk and what identifying it raises the peak
/// resident set by, streamed from CSV and from MCAP, with the MCAP read whole as the control.
struct HourMemory {
    /// Size of the hour's CSV file, MB.
    csv_mb: f64,
    /// Peak growth identifying the hour streamed from CSV, MiB.
    csv_growth_mb: f64,
    /// Size of the hour's MCAP recording, MB.
    mcap_mb: f64,
    /// Peak growth identifying the hour streamed from MCAP, MiB.
    mcap_growth_mb: f64,
    /// Peak growth reading the MCAP whole into memory, MiB.
    in_memory_growth_mb: f64,
}

impl HourMemory {
    /// Writes the hour to a temporary folder, measures the CSV, then the MCAP, and removes it.
    fn measure(
        full: &bumpstop_models::channels::ChannelRecord,
        record: &bumpstop_models::channels::ChannelRecord,
        projection: &bumpstop_modal::labels::Projection,
        exact: &[bumpstop_models::Mode],
    ) -> Result<Self> {
        let dir = std::env::temp_dir().join(format!("bumpstop-bench-ssi-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let (csv_mb, csv_growth_mb) = Self::csv(&dir, record, projection, exact)?;
        let (mcap_mb, mcap_growth_mb, in_memory_growth_mb) =
            Self::mcap(&dir, full, projection, exact)?;
        std::fs::remove_dir_all(&dir)?;
        Ok(Self {
            csv_mb,
            csv_growth_mb,
            mcap_mb,
            mcap_growth_mb,
            in_memory_growth_mb,
        })
    }

    /// The hour's corner accelerations streamed from CSV through the correlation
    /// accumulation: the file's size (MB) and the peak growth (MiB), which is what one segment
    /// and the groups' sums hold. The file is removed afterwards.
    fn csv(
        dir: &std::path::Path,
        record: &bumpstop_models::channels::ChannelRecord,
        projection: &bumpstop_modal::labels::Projection,
        exact: &[bumpstop_models::Mode],
    ) -> Result<(f64, f64)> {
        use bumpstop_modal::identify::IdentifyConfig;
        let hour_csv = dir.join("hour.csv");
        let mut hour = record.clone();
        for c in &mut hour.data {
            let once = c.clone();
            (0..5).for_each(|_| c.extend_from_slice(&once));
        }
        bumpstop_diagnosis::records::write_csv(&hour_csv, &hour)?;
        drop(hour);
        let growth_mb = streamed_identification_growth_mb(projection, exact, || {
            Ok(bumpstop_diagnosis::records::csv_correlations(
                &hour_csv,
                &[],
                &IdentifyConfig::default(),
            )?)
        })?;
        let hour_mb = (std::fs::metadata(&hour_csv)?.len() as f64) / 1e6;
        std::fs::remove_file(&hour_csv)?;
        Ok((hour_mb, growth_mb))
    }

    /// The same hour as an MCAP recording (the monitor's displacement and the IMU's attitude
    /// at 100 Hz) streamed by `identify` from the file, and read whole into memory first as the
    /// control: the file's size (MB) and the two peak growths (MiB).
    fn mcap(
        dir: &std::path::Path,
        full: &bumpstop_models::channels::ChannelRecord,
        projection: &bumpstop_modal::labels::Projection,
        exact: &[bumpstop_models::Mode],
    ) -> Result<(f64, f64, f64)> {
        use bumpstop_modal::identify::IdentifyConfig;
        let hour_mcap = dir.join("hour.mcap");
        let rigid = full
            .select(&bumpstop_models::channels::CAMERA_RIGID_BODY)
            .map_err(|m| anyhow::anyhow!("missing channel {m}"))?;
        // Written with the attitude only (no gyro), so read as z, pitch, roll.
        let attitude = bumpstop_models::channels::CAMERA_RIGID_BODY;
        write_rigid_body_mcap(&hour_mcap, &rigid, 6)?;
        let mcap_growth_mb = streamed_identification_growth_mb(projection, exact, || {
            Ok(bumpstop_diagnosis::records::mcap_correlations(
                &hour_mcap,
                "bumpstop",
                bumpstop_diagnosis::records::ZSource::Exact,
                100.0,
                &attitude.map(String::from),
                &IdentifyConfig::default(),
            )?)
        })?;
        let (_, in_memory_mb) = peak_growth_mb(|| {
            bumpstop_diagnosis::records::read_mcap(
                &hour_mcap,
                "bumpstop",
                bumpstop_diagnosis::records::ZSource::Exact,
                100.0,
                &attitude,
            )
            .map_err(Into::into)
        })?;
        let mcap_mb = (std::fs::metadata(&hour_mcap)?.len() as f64) / 1e6;
        Ok((mcap_mb, mcap_growth_mb, in_memory_mb))
    }
}

/// How far identifying the correlations that `accumulate` streams from a file raises the peak
/// resident set, MiB: the accumulation and the identification both count.
fn streamed_identification_growth_mb(
    projection: &bumpstop_modal::labels::Projection,
    exact: &[bumpstop_models::Mode],
    accumulate: impl FnOnce() -> Result<bumpstop_modal::identify::CorrelationInput>,
) -> Result<f64> {
    use bumpstop_modal::identify::IdentifyConfig;
    let (_, growth_mb) = peak_growth_mb(|| {
        bumpstop_modal::identify::identify_correlations(
            &accumulate()?,
            projection,
            exact,
            &IdentifyConfig::default(),
        )
        .map_err(Into::into)
    })?;
    Ok(growth_mb)
}

/// Writes `rigid` (z, pitch, roll) `repeats` times over as an MCAP recording: z as the monitor's
/// exact displacement, pitch and roll as the IMU's attitude (pitch about y, then roll about x).
fn write_rigid_body_mcap(
    path: &std::path::Path,
    rigid: &bumpstop_models::channels::ChannelRecord,
    repeats: usize,
) -> Result<()> {
    use bumpstop_transport::messages::{Header, Imu, Point, PointStamped, Quaternion, Time};
    use nalgebra::{UnitQuaternion, Vector3};
    let topics = bumpstop_transport::topics::Topics::new("bumpstop");
    let mut rec = bumpstop_transport::recording::Recorder::create(path)?;
    let n = rigid.len();
    for k in 0..n * repeats {
        let t = Time::from_nanoseconds((k as f64 * 1e9 / rigid.rate_hz).round() as u64);
        let header = |frame: &str| Header {
            stamp: t,
            frame_id: frame.into(),
        };
        let [z, pitch, roll] = [0, 1, 2].map(|c| rigid.data[c][k % n]);
        let point = PointStamped {
            header: header("camera"),
            point: Point { x: 0.0, y: 0.0, z },
        };
        rec.write(&topics.displacement("exact"), t, &point)?;
        let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
        let mut imu = Imu::level(header("imu"));
        imu.orientation = Quaternion {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        };
        rec.write(&topics.imu(), t, &imu)?;
    }
    rec.finish()?;
    Ok(())
}

/// What `f` returns and how far it raised the peak resident set above the resident set before
/// it, MB (Linux: the peak is reset to the current set first).
fn peak_growth_mb<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let before_kb = resident_kb("VmRSS");
    let value = f()?;
    Ok((value, (resident_kb("VmHWM") - before_kb).max(0.0) / 1024.0))
}

/// A field of /proc/self/status in kB (0 where it cannot be read).
fn resident_kb(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0.0)
}
