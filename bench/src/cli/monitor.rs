//! Flags of `monitor`: the monitor's options, the running verdict, and what to report.

use super::*;

#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// MCAP recording to read (default: subscribe to the bus until a source ends its stream).
    /// Repeatable: recordings of one drive made apart (e.g. a camera's and an IMU's) are read
    /// together in log-time order
    #[arg(long)]
    pub input: Vec<PathBuf>,
    /// Calibration folder (left.yaml and right.yaml, ROS camera_calibration format, as
    /// `bumpstop calibrate` writes it) used for every frame instead of the camera info on the bus
    #[arg(long, value_name = "DIR")]
    pub calibration: Option<PathBuf>,
    /// Write the displacement per frame and method to this CSV file (with truth where known)
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Print the report as JSON
    #[arg(long)]
    pub json: bool,
    /// What the `vision` method may assume about the markers' heights
    #[arg(long, value_enum, default_value_t)]
    pub marker_heights: MarkerHeightsArg,
    /// Ignore the IMU: `vision` on the cameras alone (needs level markers); `exact` and
    /// `paper`, which need the IMU's attitude, give nothing. Without any IMU messages this is
    /// what happens anyway
    #[arg(long)]
    pub no_imu: bool,
    /// Where the attitude comes from: the gyro integrated and pulled slowly (0.05 /s) towards
    /// the IMU's orientation, or that orientation as reported (its onboard filter corrects tilt
    /// from the accelerometer, which on a pitching body feels the lever-arm accelerations)
    #[arg(long, value_enum, default_value_t)]
    pub attitude: AttitudeArg,
    #[command(flatten)]
    pub diagnosis: OnlineDiagnosisArgs,
    #[command(flatten)]
    pub bus: BusArgs,
    #[command(flatten)]
    pub ros: RosArgs,
    #[command(flatten)]
    pub view: LiveViewArgs,
}

/// The running diagnosis of `monitor` on the live bus.
#[derive(Debug, Args)]
#[command(next_help_heading = "Running diagnosis")]
pub struct OnlineDiagnosisArgs {
    /// A running fault verdict (JSON, as `diagnose --json` prints it, with the window it rests
    /// on): the last --window-s of the displacement and the gyro's rates, every --every-s of
    /// sensor time, and once more at the end of the stream. Live, each is published on
    /// `<ns>/monitor/diagnosis`; over a recording (--input) the drive is replayed through it as
    /// fast as it goes, every window diagnosed
    #[arg(long)]
    pub diagnose: bool,
    /// Speed of the drive, km/h (the road-model fit needs it); default: each window's speed
    /// from `<ns>/vehicle/twist`, refused where it changes more than 3 % in the window
    #[arg(long, requires = "diagnose")]
    pub speed_kmh: Option<f64>,
    /// Baseline of the healthy car (from `bumpstop baseline`); default: the preset's nominal car
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Vehicle preset of the reference model
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// The window each verdict rests on, seconds of sensor time
    #[arg(long, default_value_t = 120.0)]
    pub window_s: f64,
    /// A verdict every so many seconds of sensor time
    #[arg(long, default_value_t = 10.0)]
    pub every_s: f64,
    /// Which method's displacement the diagnosis reads
    #[arg(long, value_enum, default_value = "exact")]
    pub diagnose_from: ZSourceArg,
    /// Chance that a healthy car is called faulted (shared over the twelve parts tested)
    #[arg(long, default_value_t = bumpstop_diagnosis::DEFAULT_FALSE_ALARM)]
    pub false_alarm: f64,
    /// Residual dispersion above which a window counts as not explained by the model
    #[arg(long, default_value_t = bumpstop_diagnosis::DEFAULT_MAX_DISPERSION)]
    pub max_dispersion: f64,
}

impl MonitorArgs {
    pub fn options(&self) -> bumpstop_monitor::MonitorOptions {
        bumpstop_monitor::MonitorOptions {
            marker_heights: self.marker_heights.into(),
            ignore_imu: self.no_imu,
            attitude: self.attitude.into(),
        }
    }
}

/// `--z-from` / `--diagnose-from`: where the `z` channel of a record read from an MCAP
/// recording comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ZSourceArg {
    /// The monitor's `exact` displacement (recorded, or computed by running the monitor)
    Exact,
    /// The monitor's `vision` displacement
    Vision,
    /// The monitor's `paper` displacement
    Paper,
    /// The simulator's true camera pose (`truth/camera_pose`)
    Truth,
}

impl From<ZSourceArg> for bumpstop_diagnosis::records::ZSource {
    fn from(arg: ZSourceArg) -> Self {
        match arg {
            ZSourceArg::Exact => Self::Exact,
            ZSourceArg::Vision => Self::Vision,
            ZSourceArg::Paper => Self::Paper,
            ZSourceArg::Truth => Self::Truth,
        }
    }
}

/// `--marker-heights`: what `vision` may assume about the markers' heights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum MarkerHeightsArg {
    /// Identical markers on one flat ground, tips level within 5 mm (the scene's cones): a
    /// lasting tilt error of the IMU shows as markers at different ranges disagreeing.
    #[default]
    Level,
    /// Each marker's height learnt from its own track: only changes of the tilt error show.
    Unknown,
}

impl From<MarkerHeightsArg> for bumpstop_monitor::MarkerHeights {
    fn from(arg: MarkerHeightsArg) -> Self {
        match arg {
            MarkerHeightsArg::Level => Self::Level,
            MarkerHeightsArg::Unknown => Self::Unknown,
        }
    }
}

/// `--attitude`: where the monitor's attitude comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum AttitudeArg {
    /// The gyro integrated, pulled slowly towards the IMU's orientation
    /// ([`bumpstop_monitor::sync::GYRO_TILT_GAIN_PER_S`]): the motion from the gyro, without the onboard
    /// filter's tilt corrections at the body modes (samples without a gyro: the orientation).
    #[default]
    Gyro,
    /// The IMU's reported orientation as it is (its onboard filter's).
    Orientation,
}

impl From<AttitudeArg> for bumpstop_monitor::AttitudeSource {
    fn from(arg: AttitudeArg) -> Self {
        match arg {
            AttitudeArg::Gyro => Self::Gyro,
            AttitudeArg::Orientation => Self::Orientation,
        }
    }
}
