//! Flags of the offline commands: modes, simulate-linear, identify, diagnose, baseline, validate, detection, merge, sweep, export.

use super::*;

#[derive(Debug, Args)]
pub struct ModesArgs {
    /// Vehicle preset: default or paper-verbatim
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Fault as COMPONENT:CORNER:RATIO (spring|damper|tire, FL|FR|RL|RR, ratio in (0, 1.5]) or
    /// tire:CORNER:PRESSUREkPa; repeatable
    #[arg(long = "fault", value_name = "FAULT")]
    pub faults: Vec<String>,
    /// Take the car (preset, overrides, faults) from a scenario file instead
    #[arg(long, conflicts_with = "preset")]
    pub scenario: Option<PathBuf>,
    /// Print the modes as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SimulateLinearArgs {
    /// Scenario (file or built-in name) with a `[road]` to drive over
    #[arg(long, default_value = "road-b-20kmh")]
    pub scenario: PathBuf,
    /// Output sample rate; must divide the physics rate
    #[arg(long, default_value_t = 100.0)]
    pub rate_hz: f64,
    /// White measurement noise, as a fraction of each channel's standard deviation
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Seed of the noise
    #[arg(long, default_value_t = 1)]
    pub noise_seed: u64,
    /// Also write the body's exact pitch and roll rates (`pitch_rate`, `roll_rate`, rad/s: what
    /// a perfect gyro records), after the other columns
    #[arg(long)]
    pub rates: bool,
    /// Output CSV file (`time` + acc_FL, acc_FR, acc_RL, acc_RR, z, pitch, roll)
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Where a channel record's channels come from and what car and speed it was driven with.
#[derive(Debug, Clone, Args)]
pub struct RecordReadArgs {
    /// MCAP input: where `z` comes from (a monitor method is computed if not recorded)
    #[arg(long, value_enum, default_value = "exact")]
    pub z_from: ZSourceArg,
    /// MCAP input: rate of the common grid the channels are resampled onto, Hz
    #[arg(long, default_value_t = 100.0)]
    pub rate_hz: f64,
    /// MCAP input: namespace of the topics in the recording
    #[arg(long, default_value = "bumpstop")]
    pub namespace: String,
    /// Channels to use, comma-separated (default: a CSV's every column; an MCAP's z,
    /// pitch_rate, roll_rate — also pitch, roll)
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
    /// Vehicle preset of the reference model that labels the modes
    #[arg(long, default_value = "default")]
    pub preset: String,
}

impl RecordReadArgs {
    pub fn record_read(&self) -> bumpstop_diagnosis::records::RecordRead {
        bumpstop_diagnosis::records::RecordRead {
            z_source: self.z_from.into(),
            rate_hz: self.rate_hz,
            namespace: self.namespace.clone(),
            channels: self.channels.clone(),
        }
    }
}

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Channel record: CSV with a `time` column (s) and channels named acc_FL…acc_RR, z, pitch,
    /// roll, pitch_rate, roll_rate (rad/s), and optionally the car's speed `speed_mps`; or an
    /// MCAP recording, read as z (see --z-from), pitch_rate, roll_rate (the IMU's gyro) — or
    /// pitch, roll (the IMU's orientation) with --channels. A regular file, not a pipe: it is read twice
    #[arg(long)]
    pub input: PathBuf,
    #[command(flatten)]
    pub read: RecordReadArgs,
    /// Speed during the record, km/h: enables the road-corrected pass and the road-model fit (with
    /// --preset's car and wheelbase). Default: the speed the record holds — an MCAP recording's
    /// `<ns>/vehicle/twist`, a CSV record's `speed_mps` column — refused where it changes more
    /// than 3 %
    #[arg(long)]
    pub speed_kmh: Option<f64>,
    /// Road-model fit: hold the rear wheels' delay at wheelbase/speed. By default it is fitted
    /// within ±10 % of that, and the delay and the speed it implies are printed; hold it only for
    /// a speed known to better than 0.05 % (0.1 % off moves pitch by 1 % on corner accelerations)
    #[arg(long)]
    pub fixed_delay: bool,
    /// Road-model fit: hold the road spectrum at ISO 8608's n⁻². By default its slope and
    /// curvature (in log-log) are fitted too, since measured roads have waviness 1.5–3.5, often
    /// two slopes
    #[arg(long)]
    pub iso_road: bool,
    /// ACS segment length, seconds
    #[arg(long, default_value_t = 10.0)]
    pub segment_s: f64,
    /// Block rows of the Toeplitz matrix
    #[arg(long, default_value_t = 40)]
    pub block_rows: usize,
    /// Highest model order of the stabilisation diagram
    #[arg(long, default_value_t = 80)]
    pub max_order: usize,
    /// Folder for the stabilisation diagrams and mode-shape plots (PNG); default: INPUT.plots/
    #[arg(long, conflicts_with = "no_plots")]
    pub plots: Option<PathBuf>,
    /// Write no plots
    #[arg(long)]
    pub no_plots: bool,
    /// Print the result as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct DiagnoseArgs {
    /// Channel record (MCAP recording or CSV, as for `identify`)
    #[arg(long)]
    pub input: PathBuf,
    #[command(flatten)]
    pub read: RecordReadArgs,
    /// Speed during the record, km/h (the road-model fit needs it); default: the speed the
    /// record holds (an MCAP recording's `<ns>/vehicle/twist`, a CSV record's `speed_mps`
    /// column), refused where it changes more than 3 %
    #[arg(long)]
    pub speed_kmh: Option<f64>,
    /// Baseline of the healthy car (from `bumpstop baseline`); default: the preset's nominal car
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Chance that a healthy car is called faulted (shared over the twelve parts tested)
    #[arg(long, default_value_t = bumpstop_diagnosis::DEFAULT_FALSE_ALARM)]
    pub false_alarm: f64,
    /// Residual dispersion above which the record counts as not explained by the model
    #[arg(long, default_value_t = bumpstop_diagnosis::DEFAULT_MAX_DISPERSION)]
    pub max_dispersion: f64,
    /// Print the result as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BaselineArgs {
    /// A healthy drive's channel record (repeatable; MCAP or CSV, as for `identify`)
    #[arg(long, required = true)]
    pub input: Vec<PathBuf>,
    #[command(flatten)]
    pub read: RecordReadArgs,
    /// Speed during the drives, km/h; default: each record's own (`<ns>/vehicle/twist`, or a
    /// CSV record's `speed_mps` column)
    #[arg(long)]
    pub speed_kmh: Option<f64>,
    /// Where to write the baseline (JSON)
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Suite: a TOML file, or a built-in suite's name (paper, rendered)
    #[arg(default_value = "paper")]
    pub suite: String,
    /// Folder for report.json, junit.xml, report.md and degree.png [default: validate-SUITE]
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub shard: ShardArgs,
    /// Chance that a healthy car is called faulted (the verdict's threshold)
    #[arg(long, default_value_t = bumpstop_diagnosis::DEFAULT_FALSE_ALARM)]
    pub false_alarm: f64,
    /// Print the report as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct DetectionArgs {
    /// Hours of healthy driving the detector watches (drives of --watch-s each)
    #[arg(long, default_value_t = 2.0)]
    pub hours: f64,
    /// What each healthy drive gives the detector to watch, s (after its first window)
    #[arg(long, default_value_t = 600.0)]
    pub watch_s: f64,
    /// Losses of the failing part, fractions of its healthy value, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "0.2,0.1")]
    pub losses: Vec<f64>,
    /// How the faults develop, comma-separated
    #[arg(long, value_enum, value_delimiter = ',', default_value = "step,ramp")]
    pub shapes: Vec<ShapeArg>,
    /// A ramp's length, s
    #[arg(long, default_value_t = 300.0)]
    pub ramp_s: f64,
    /// Parts that fail, comma-separated (spring, damper, tire)
    #[arg(long, value_delimiter = ',', default_value = "spring,damper,tire")]
    pub parts: Vec<String>,
    /// Corners they fail at, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "FL,FR,RL,RR")]
    pub corners: Vec<String>,
    /// Seeds per fault (road, speed, IMU; seed k: class A/B/C by k mod 3, 10–30 km/h by k mod 5)
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Drives on which a passenger gets in at --onset-s and no part fails (none may alarm)
    #[arg(long, default_value_t = 10)]
    pub load_drives: u64,
    /// The first seed
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Onset of the fault, s from the drive's start
    #[arg(long, default_value_t = 150.0)]
    pub onset_s: f64,
    /// The running verdict's window, s (as `monitor --diagnose --window-s`)
    #[arg(long, default_value_t = 120.0)]
    pub window_s: f64,
    /// Folder for report.json, junit.xml, report.md, roc.png and delay.png
    #[arg(short, long, default_value = "detection")]
    pub output: PathBuf,
    /// Keep the drives already in the folder's report.json (same plan and shard) and run the
    /// rest, those that failed included
    #[arg(long)]
    pub resume: bool,
    #[command(flatten)]
    pub shard: ShardArgs,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShapeArg {
    /// The part fails at once
    Step,
    /// It fails linearly over --ramp-s
    Ramp,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The shards' report.json files (from `validate` or `detection`) or sweep.json files (from `sweep`)
    #[arg(required = true)]
    pub reports: Vec<PathBuf>,
    /// Folder for the merged report.json, junit.xml and report.md (or sweep.json and its plots)
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Which share of the runs this process takes, for schedulers that start many.
#[derive(Debug, Args)]
pub struct ShardArgs {
    /// Run shard I of N (run k runs on shard k mod N); default: SLURM_ARRAY_TASK_ID and
    /// SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with --shard-count, where set
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Number of shards where the index comes from JOB_COMPLETION_INDEX (Kubernetes)
    #[arg(long)]
    pub shard_count: Option<usize>,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The part swept, COMPONENT:CORNER, e.g. spring:RR
    #[arg(long, required_unless_present = "findings")]
    pub fault: Option<String>,
    /// Ratios of the part to sweep, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "1.0,0.9,0.8,0.7,0.6,0.5")]
    pub ratios: Vec<f64>,
    /// Vehicle preset
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Road seeds per ratio for the fitted ratio (class-B road, 120 s, 20 km/h; 0: exact modes only)
    #[arg(long, default_value_t = 0)]
    pub seeds: u64,
    /// Channels the fitted ratio comes from
    #[arg(long, value_enum, default_value = "corners")]
    pub channels: SweepChannels,
    /// Folder for sweep.png and sweep.json [default: sweep-COMPONENT-CORNER]
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Check the paper's qualitative findings (§3.2, §4.3.4) on the reference model instead
    #[arg(long)]
    pub findings: bool,
    /// With --seeds: the (ratio, seed) runs in order, run k on shard k mod N; `merge` joins
    /// the shards' sweep.json
    #[command(flatten)]
    pub shard: ShardArgs,
    /// Print the result as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepChannels {
    /// The reference model's four body-corner accelerations, 5 % noise
    Corners,
    /// MuJoCo, projected camera, consumer IMU, the monitor's z and the gyro rates
    Monitor,
}

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Write the MuJoCo scene (MJCF) of a scenario
    Mjcf(ExportMjcfArgs),
    /// Convert an MCAP recording to the EuRoC dataset layout (cam0, cam1, imu0, ground truth)
    Euroc(ExportEurocArgs),
    /// Write a scenario's road profile as CSV (distance_m, left_m, right_m), as `road` reads it
    Road(ExportRoadArgs),
    /// Write a stereo chessboard set made through a known lens pair (left/, right/ PNGs and
    /// truth.json), as `calibrate --images` reads it: the calibration's test set
    CalibrationViews(ExportCalibrationViewsArgs),
}

#[derive(Debug, Args)]
pub struct ExportCalibrationViewsArgs {
    /// The lens family: wide (plumb-bob, k1 about -0.28), rational or fisheye
    #[arg(long, value_enum, default_value = "wide")]
    pub lens: LensFamilyArg,
    /// Seed of the rig, the poses, the blur and the noise
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Views with the board whole in both eyes (9x6 inner corners of 60 mm squares, 16–40 px)
    #[arg(long, default_value_t = 40)]
    pub views: usize,
    /// Views with the board cut by an image edge
    #[arg(long, default_value_t = 4)]
    pub partial: usize,
    /// Output folder (created; must not exist yet)
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LensFamilyArg {
    /// Strong barrel distortion, 752x480 eyes 110 mm apart (plumb-bob with k3 fits it)
    Wide,
    /// A distortion the rational model fits and plumb-bob does not
    Rational,
    /// An equidistant fisheye of about 150 degrees
    Fisheye,
}

impl LensFamilyArg {
    /// The harness's family.
    pub fn family(self) -> bumpstop_harness::calibration_views::LensFamily {
        use bumpstop_harness::calibration_views::LensFamily;
        match self {
            Self::Wide => LensFamily::Wide,
            Self::Rational => LensFamily::Rational,
            Self::Fisheye => LensFamily::Fisheye,
        }
    }
}

#[derive(Debug, Args)]
pub struct ExportRoadArgs {
    /// Scenario file (TOML), or the name of a built-in scenario, with a random road
    #[arg(long)]
    pub scenario: PathBuf,
    /// The CSV file to write
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Debug, Args)]
pub struct ExportEurocArgs {
    /// MCAP recording (from `bumpstop sim --record`)
    pub input: PathBuf,
    /// Output folder (created; must not exist yet)
    #[arg(short, long)]
    pub output: PathBuf,
    /// Namespace of the topics in the recording
    #[arg(long, default_value = "bumpstop")]
    pub namespace: String,
}

#[derive(Debug, Args)]
pub struct ExportMjcfArgs {
    /// Scenario file (TOML), or the name of a built-in scenario
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output file
    #[arg(short, long)]
    pub output: PathBuf,
}
