//! Raw command-line flags, as clap parses them. Checking and meaning live in [`crate::commands`].

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use bumpstop_models::scenario::Gl;

/// bumpstop: hardware-in-the-loop bench for suspension fault identification from a roof-mounted
/// stereo camera and an IMU.
#[derive(Debug, Parser)]
#[command(name = "bumpstop", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

impl Command {
    /// The OpenGL a command's flags ask for, if any: OSMesa must be chosen (`MUJOCO_GL`)
    /// before any thread starts.
    pub fn gl(&self) -> Option<GlArg> {
        match self {
            Command::Sim(a) => a.gl,
            Command::Bench(BenchCommand::Render(a)) => a.gl,
            _ => None,
        }
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Drive the 70 mm bump at 5, 10 and 20 km/h: render, publish on the bus, run the monitor, compare with truth
    Demo(DemoArgs),
    /// Simulate a scenario and publish its sensors (stereo images, camera info, IMU, truth) on the bus
    Sim(SimArgs),
    /// Record everything on the bus to MCAP
    Record(RecordArgs),
    /// Publish an MCAP recording on the bus as if it were live sensors
    Replay(ReplayArgs),
    /// Calibrate a stereo camera from chessboard views (images, a video or a device) and write
    /// the calibration in ROS camera_calibration YAML (left.yaml, right.yaml)
    Calibrate(CalibrateArgs),
    /// Publish a real stereo camera (V4L2 device or video file, through OpenCV) as
    /// `sensor_msgs/Image` (bgr8) and `sensor_msgs/CameraInfo` from a calibration
    Camera(CameraArgs),
    /// Publish a real IMU on a serial port (WIT-motion frames or CSV lines) as `sensor_msgs/Imu`
    /// on `<ns>/imu/data`, stamped with the host clock
    Imu(ImuArgs),
    /// Salvage an unfinished or damaged recording (e.g. FILE.mcap.partial of a killed `record`)
    /// into a finished MCAP: every message up to the last complete chunk
    Recover(RecoverArgs),
    /// Run the monitor (stereo markers + IMU -> camera vertical displacement) on a recording or the bus
    Monitor(MonitorArgs),
    /// Print the exact modes of the reference 7-DOF model (frequency, damping, shape)
    Modes(ModesArgs),
    /// The reference model's response to a scenario's road, as a channel record (CSV)
    SimulateLinear(SimulateLinearArgs),
    /// Identify modes (ACS-SSI) in a channel record
    Identify(IdentifyArgs),
    /// Fault verdict on a channel record: healthy, fault (part, corner, degree) or unknown
    Diagnose(DiagnoseArgs),
    /// Learn the healthy car from one or more healthy drives, as a baseline for `diagnose`
    Baseline(BaselineArgs),
    /// Run a validation suite closed-loop (sim -> monitor -> identification -> verdict) against truth
    Validate(ValidateArgs),
    /// Join the JSON reports of a suite's shards into one report (JSON, JUnit XML, Markdown)
    Merge(MergeArgs),
    /// Sweep one part's fault size: the body modes (exact) and the fitted ratio (over seeds), plotted
    Sweep(SweepArgs),
    /// Write a scenario in another format
    #[command(subcommand)]
    Export(ExportCommand),
    /// Measure performance figures
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Print the results as JSON
    #[arg(long)]
    pub json: bool,
    /// Write measured-vs-truth displacement plots (PNG, one per speed) into this folder
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// IMU noise profile of the runs
    #[arg(long, value_enum, default_value = "ideal")]
    pub imu: ImuArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ImuArg {
    Ideal,
    /// MEMS class: white noise, bias instability, random walk; onboard attitude filter
    Consumer,
    Tactical,
}

impl ImuArg {
    /// The profile's name in a scenario's `[imu] profile`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ideal => "ideal",
            Self::Consumer => "consumer",
            Self::Tactical => "tactical",
        }
    }
}

/// Where the bus is: Zenoh endpoints and the namespace of the keys.
#[derive(Debug, Clone, Args)]
pub struct BusArgs {
    /// Zenoh endpoint to connect to, e.g. tcp/192.168.1.20:7447 (repeatable). Default: sources
    /// listen on tcp/127.0.0.1:7447 and sinks connect there; nothing leaves the machine
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable)
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh configuration file (JSON5); --connect and --listen override its endpoints
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Send every byte over the link instead of through Zenoh shared memory between processes
    /// on this machine
    #[arg(long)]
    pub no_shared_memory: bool,
    /// Namespace of the keys (`<ns>/camera/left/image_raw`, `<ns>/imu/data`, …)
    #[arg(long, default_value = "bumpstop")]
    pub namespace: String,
}

/// Reading a ROS 2 graph directly.
#[derive(Debug, Clone, Args)]
pub struct RosArgs {
    /// Subscribe to a ROS 2 graph on rmw_zenoh in this domain: keys
    /// `<domain>/<ns>/<topic>/<type>/<hash>` and their attachments, read as the bench's own
    /// keys (a bridge such as zenoh-bridge-ros2dds needs no flag: it uses the bench's keys)
    #[arg(long, value_name = "DOMAIN")]
    pub ros_domain: Option<u32>,
}

impl RosArgs {
    pub fn rmw_zenoh(&self) -> Option<bumpstop_transport::ros2::RmwZenoh> {
        self.ros_domain
            .map(|domain| bumpstop_transport::ros2::RmwZenoh { domain })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PacingArg {
    /// As fast as the slowest consumer takes it; nothing is lost
    Lockstep,
    /// Sensor time follows the wall clock (× --rate); consumers never slow it; missed deadlines
    /// are reported
    Realtime,
    /// As fast as possible, no back-pressure (for recording)
    Fast,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GlArg {
    /// EGL (Mesa llvmpipe without a GPU, the NVIDIA driver with one)
    Egl,
    /// OSMesa, Mesa's off-screen software renderer
    Osmesa,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CameraArg {
    /// Both eyes render rgb8 images
    Rendered,
    /// Each eye publishes its cone tips' pixel positions (geometry_msgs/PolygonStamped on
    /// <ns>/camera/<eye>/markers), projected from the true pose with calibrated noise
    Projected,
}

impl From<CameraArg> for bumpstop_models::CameraMode {
    fn from(c: CameraArg) -> Self {
        match c {
            CameraArg::Rendered => Self::Rendered,
            CameraArg::Projected => Self::Projected,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompressionArg {
    None,
    Lz4,
    /// Zstandard, level 1
    Zstd,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("outputs").args(["record", "video"]).multiple(true)))]
pub struct SimArgs {
    /// Scenario file (TOML), or the name of a built-in scenario
    #[arg(long)]
    pub scenario: PathBuf,
    /// Also write the run to this MCAP file (ROS 2 schemas, CDR)
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Chunk compression of the --record file (rendered frames shrink about 25x with zstd)
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: CompressionArg,
    /// Simulated seconds (default: the scenario's duration)
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Stereo frame rate; must divide the physics rate
    #[arg(long, default_value_t = 90.0)]
    pub camera_rate_hz: f64,
    /// Skip rendering: IMU and truth only
    #[arg(long)]
    pub no_images: bool,
    /// OpenGL of the renderer (default: the scenario's `[render] gl`, egl)
    #[arg(long, value_enum)]
    pub gl: Option<GlArg>,
    /// Rendered images, or projected cone tips without rendering (default: the scenario's
    /// `[camera] mode`, rendered)
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
    /// How sensor time relates to the wall clock
    #[arg(long, value_enum, default_value = "lockstep")]
    pub pacing: PacingArg,
    /// Speed of sensor time against the wall clock with --pacing realtime
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// A message later than this past its deadline (--pacing realtime) counts as missed
    #[arg(long, default_value_t = 2.0)]
    pub late_ms: f64,
    /// Before the first message, wait up to this many seconds for a subscriber on every key,
    /// then start anyway (default: 1 s with lockstep, 0 otherwise)
    #[arg(long, value_name = "SECONDS")]
    pub wait_for_subscribers: Option<f64>,
    /// Before the first message, also wait until this many bench sinks (record, monitor) are
    /// alive, so each gets the run from its first message; fails if they are not within
    /// --wait-for-subscribers (default then: 30 s)
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub wait_for_sinks: usize,
    /// Also write both rendered eyes side by side to this video file, one frame per stereo
    /// pair at --camera-rate-hz (`.mkv`: lossless FFV1; `.avi`: MJPG; `.mp4`: MPEG-4), so the
    /// drive can be played through `bumpstop camera --file`
    #[arg(long, value_name = "FILE")]
    pub video: Option<PathBuf>,
    /// Publish nothing (no Zenoh session); needs --record or --video
    #[arg(long, requires = "outputs")]
    pub no_bus: bool,
    #[command(flatten)]
    pub bus: BusArgs,
}

#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The recording to salvage
    pub input: PathBuf,
    /// Where to write the salvaged recording (must not exist). Default: INPUT without its
    /// `.partial`, or INPUT with `.recovered.mcap` in place of `.mcap`
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Chunk compression of the output
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: CompressionArg,
    /// Print what was salvaged as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// MCAP file to write (ROS 2 schemas, CDR); written as FILE.partial and renamed when done
    #[arg(short, long)]
    pub output: PathBuf,
    /// Chunk compression (rendered frames shrink about 25x with zstd)
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: CompressionArg,
    /// Stop after this many sources have said their end of stream (0: only on Ctrl-C or
    /// --stop-after-s)
    #[arg(long, default_value_t = 1)]
    pub sources: usize,
    /// Stop after this many wall-clock seconds
    #[arg(long, value_name = "SECONDS")]
    pub stop_after_s: Option<f64>,
    /// Messages that may wait in the receive queue; a full queue pushes back on lock-step sources
    #[arg(long, default_value_t = 256)]
    pub queue: usize,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bus: BusArgs,
    #[command(flatten)]
    pub ros: RosArgs,
}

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
}

/// The running diagnosis of `monitor` on the live bus.
#[derive(Debug, Args)]
#[command(next_help_heading = "Running diagnosis (live bus)")]
pub struct OnlineDiagnosisArgs {
    /// Publish a running fault verdict on `<ns>/monitor/diagnosis` (JSON, as `diagnose --json`
    /// prints it, with the window it rests on): the last --window-s of the displacement and the
    /// gyro's rates, every --every-s of sensor time, and once more at the end of the stream
    #[arg(long, requires = "speed_kmh")]
    pub diagnose: bool,
    /// Speed of the drive, km/h (the road-model fit needs it)
    #[arg(long)]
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

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// MCAP recording to publish
    pub input: PathBuf,
    /// Speed against the wall clock (1.0: as recorded); consumers never slow it down
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    pub rate: f64,
    /// As fast as the slowest consumer takes it, nothing lost
    #[arg(long)]
    pub fast: bool,
    /// A message later than this past its deadline (with --rate) counts as missed
    #[arg(long, default_value_t = 2.0)]
    pub late_ms: f64,
    /// Before the first message, wait up to this many seconds for a subscriber, then start
    /// anyway (default: 1 s with --fast, 0 otherwise)
    #[arg(long, value_name = "SECONDS")]
    pub wait_for_subscribers: Option<f64>,
    /// Before the first message, also wait until this many bench sinks (record, monitor) are
    /// alive, so each gets the run from its first message; fails if they are not within
    /// --wait-for-subscribers (default then: 30 s)
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub wait_for_sinks: usize,
    #[command(flatten)]
    pub bus: BusArgs,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["images", "file", "device"])))]
pub struct CalibrateArgs {
    /// Folder of stereo pairs: left/ and right/ with matching file names, or a EuRoC folder
    /// (mav0/cam0/data, mav0/cam1/data, as `export euroc` writes it)
    #[arg(long, value_name = "DIR")]
    pub images: Option<PathBuf>,
    /// A stereo video (side by side), every frame a candidate view
    #[arg(long, value_name = "FILE")]
    pub file: Option<PathBuf>,
    /// V4L2 device(s), as for `bumpstop camera`; views are taken until --views are found
    #[arg(long, value_name = "DEVICE")]
    pub device: Vec<String>,
    #[arg(long, value_enum, default_value = "side-by-side")]
    pub layout: LayoutArg,
    /// Each eye's size for --file and --device, e.g. 640x480
    #[arg(long, value_name = "WxH")]
    pub eye_size: Option<String>,
    /// Views with the board in both eyes to collect from a device
    #[arg(long, default_value_t = 20)]
    pub views: usize,
    /// The board's inner corners, COLUMNSxROWS (a 10 x 7 squares board is 9x6)
    #[arg(long, default_value = "9x6")]
    pub board: String,
    /// Side of one square, mm
    #[arg(long)]
    pub square_mm: f64,
    /// Radial distortion terms to fit, 0–3 (k1, k2, k3)
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(0..=3))]
    pub k_coefficients: u8,
    /// Hold the tangential distortion terms at 0 (with a narrow lens they trade with the
    /// principal point)
    #[arg(long)]
    pub zero_tangent_dist: bool,
    /// Folder to write left.yaml and right.yaml into
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Print the result as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LayoutArg {
    /// One frame, the left eye in its left half (UVC stereo cameras, e.g. 1280x480)
    SideBySide,
    /// One device per eye (--device twice, left first), paired by capture time
    TwoDevices,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["device", "file"])))]
pub struct CameraArgs {
    /// V4L2 device, e.g. /dev/video0 (twice with --layout two-devices: left, then right),
    /// stamped with the driver's frame time moved onto the wall clock (else the grab's)
    #[arg(long, value_name = "DEVICE")]
    pub device: Vec<String>,
    /// Video file to play (e.g. written by `sim --video`), stamped in its own time from
    /// --start-s
    #[arg(long, value_name = "FILE")]
    pub file: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "side-by-side")]
    pub layout: LayoutArg,
    /// Calibration folder (left.yaml and right.yaml, ROS camera_calibration format, as
    /// `bumpstop calibrate` writes it); sets each eye's size and the CameraInfo published
    #[arg(long, value_name = "DIR")]
    pub calibration: PathBuf,
    /// Frame rate asked of a device
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Stamp of a file's first frame, seconds (0: a `sim --video` file on sim time)
    #[arg(long, default_value_t = 0.0)]
    pub start_s: f64,
    /// A file as fast as the slowest consumer takes it, nothing lost (default: at its frame
    /// rate × --rate)
    #[arg(long)]
    pub fast: bool,
    /// Speed of a file against the wall clock
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    pub rate: f64,
    /// Stop after this many seconds (default: at the end of a file, or on Ctrl-C)
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Before the first frame, wait up to this many seconds for a subscriber, then start
    /// anyway (default: 1 s with --fast, 0 otherwise)
    #[arg(long, value_name = "SECONDS")]
    pub wait_for_subscribers: Option<f64>,
    /// Before the first frame, also wait until this many bench sinks (record, monitor) are
    /// alive; fails if they are not within --wait-for-subscribers (default then: 30 s)
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub wait_for_sinks: usize,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bus: BusArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SerialProtocolArg {
    /// WIT-motion's 11-byte frames (0x55, type, 4 × i16 LE, checksum): acceleration 0x51,
    /// angular rate 0x52, angle 0x53, quaternion 0x59
    Wit,
    /// One line per reading: ax,ay,az,gx,gy,gz (m/s², rad/s) [,qw,qx,qy,qz]
    Csv,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ImuProfileArg {
    Ideal,
    Consumer,
    Tactical,
}

#[derive(Debug, Args)]
pub struct ImuArgs {
    /// Serial device of the unit, e.g. /dev/ttyUSB0. Its axes must be the rig's: x forward,
    /// y left, z up
    #[arg(long, value_name = "DEVICE")]
    pub serial: String,
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    #[arg(long, value_enum, default_value = "wit")]
    pub protocol: SerialProtocolArg,
    /// The unit's output rate; sets the covariances in the messages (the measured rate is
    /// reported)
    #[arg(long, default_value_t = 200.0)]
    pub rate_hz: f64,
    /// The noise class whose covariances the messages state
    #[arg(long, value_enum, default_value = "consumer")]
    pub profile: ImuProfileArg,
    /// The unit's delay from sampling to sending, taken off every stamp (stamps are the host
    /// clock at a reading's first byte, timed back from the read by the baud rate)
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    /// Stop after this many seconds (default: on Ctrl-C, or when the device hangs up)
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Before opening the port, wait up to this many seconds for a subscriber, then start
    /// anyway (default: no wait)
    #[arg(long, value_name = "SECONDS")]
    pub wait_for_subscribers: Option<f64>,
    /// Before opening the port, also wait until this many bench sinks (record, monitor) are
    /// alive; fails if they are not within --wait-for-subscribers (default then: 30 s)
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub wait_for_sinks: usize,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bus: BusArgs,
}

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
    /// roll, pitch_rate, roll_rate (rad/s); or an MCAP recording, read as z (see --z-from),
    /// pitch_rate, roll_rate (the IMU's gyro) — or pitch, roll (the IMU's orientation) with
    /// --channels. A regular file, not a pipe: it is read twice
    #[arg(long)]
    pub input: PathBuf,
    #[command(flatten)]
    pub read: RecordReadArgs,
    /// Speed during the record, km/h: enables the road-corrected pass and the road-model fit (with
    /// --preset's car and wheelbase)
    #[arg(long)]
    pub speed_kmh: Option<f64>,
    /// Road-model fit: hold the rear wheels' delay at wheelbase/speed. By default it is fitted
    /// within ±10 % of that, and the delay and the speed it implies are printed; hold it only for
    /// a speed known to better than 0.05 % (0.1 % off moves pitch by 1 % on corner accelerations)
    #[arg(long, requires = "speed_kmh")]
    pub fixed_delay: bool,
    /// Road-model fit: hold the road spectrum at ISO 8608's n⁻². By default its slope and
    /// curvature (in log-log) are fitted too, since measured roads have waviness 1.5–3.5, often
    /// two slopes
    #[arg(long, requires = "speed_kmh")]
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
    /// Speed during the record, km/h (the road-model fit needs it)
    #[arg(long)]
    pub speed_kmh: f64,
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
    /// Speed during the drives, km/h
    #[arg(long)]
    pub speed_kmh: f64,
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
pub struct MergeArgs {
    /// The shards' report.json files (from `validate`) or sweep.json files (from `sweep`)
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

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Real-time factor of the physics (no rendering) for each MuJoCo integrator
    Physics(BenchPhysicsArgs),
    /// Time of one identification: 600 s x 4 channels at 100 Hz, 40 block rows, orders to 80
    Ssi(BenchSsiArgs),
    /// Accuracy of modal identification over seeded roads (reference model, MuJoCo truth or the
    /// whole chain through the monitor): modes, corner ratios and their coverage
    Modal(BenchModalArgs),
    /// Rendered stereo pairs per second and the real-time factor of physics with rendering
    Render(BenchRenderArgs),
    /// Loss, ordering, latency and throughput of 90 Hz stereo + 400 Hz IMU through Zenoh
    Bus(BenchBusArgs),
    /// Faults injected on the bus (lost frames, a lost eye, IMU gaps, camera clock offset and
    /// drift, duplicates, reordering): what the monitor flags, and its error against the clean run
    Faults(BenchFaultsArgs),
    /// Monitor throughput (stereo pairs/s on one core) on rendered frames, and full-frame SGBM on the same
    Monitor(BenchMonitorArgs),
    /// Pixel noise of the `projected` camera mode: rendered cone tips against their projection
    Projection(BenchProjectionArgs),
    /// The monitor on a seeded family of bumps (heights, lengths, speeds, cone layouts, both
    /// presets) per IMU grade: median and worst peak/RMS error of `exact` and `vision`
    Bumps(BenchBumpsArgs),
    /// A long realtime-paced run through the real processes (sim -> Zenoh -> monitor and record,
    /// projected camera): messages lost, each process's memory at start and end, latencies
    Soak(BenchSoakArgs),
}

#[derive(Debug, Args)]
pub struct BenchSoakArgs {
    /// Simulated seconds, paced to the wall clock
    #[arg(long, default_value_t = 3600.0)]
    pub duration_s: f64,
    /// Scenario file (TOML), or the name of a built-in scenario
    #[arg(long, default_value = "road-b-20kmh")]
    pub scenario: String,
    /// Folder for the recording, the processes' logs and the memory samples (default: a new
    /// folder under the system's temporary directory)
    #[arg(long)]
    pub dir: Option<std::path::PathBuf>,
    /// Memory sampled every so many seconds
    #[arg(long, default_value_t = 10.0)]
    pub every_s: f64,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchFaultsArgs {
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchBumpsArgs {
    /// Bumps in the family (seeds FIRST … FIRST + N − 1)
    #[arg(long, default_value_t = 20)]
    pub cases: u64,
    /// The first bump's seed (seeds beyond 20 were never looked at while tuning)
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// IMU grades to drive each bump with (comma-separated)
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "ideal,tactical,consumer"
    )]
    pub imu: Vec<ImuArg>,
    /// Camera mode: projected cone tips (fast) or rendered frames
    #[arg(long, value_enum, default_value = "projected")]
    pub camera: CameraArg,
    /// Turn each bump's camera against the IMU by a pitch and a roll drawn within ± this many
    /// degrees (from its seed), and report the mount `vision` finds against it
    #[arg(long, default_value_t = 0.0)]
    pub camera_tilt_deg: f64,
    /// Print every run and the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchProjectionArgs {
    /// Scenario file or built-in name
    #[arg(long, default_value = "bump-10kmh")]
    pub scenario: PathBuf,
    /// Frames rendered (at 90 Hz from the start)
    #[arg(long, default_value_t = 360)]
    pub frames: usize,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchMonitorArgs {
    /// Stereo pairs rendered from the 10 km/h bump scenario and fed to the monitor
    #[arg(long, default_value_t = 180)]
    pub pairs: usize,
    /// Pairs for the full-frame SGBM comparison
    #[arg(long, default_value_t = 10)]
    pub sgbm_pairs: usize,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchBusArgs {
    /// Seconds of 90 Hz stereo + 400 Hz IMU, paced in real time
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Image size
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Stereo pairs for the throughput phase (as fast as the bus takes them; 0 skips it)
    #[arg(long, default_value_t = 500)]
    pub burst_pairs: usize,
    /// Also measure without Zenoh shared memory (TCP only)
    #[arg(long)]
    pub compare_tcp: bool,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchRenderArgs {
    /// Scenario (file or built-in name)
    #[arg(long, default_value = "bump-10kmh")]
    pub scenario: PathBuf,
    /// Simulated seconds
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Stereo frame rate; each frame is rendered at the first physics step at or after its stamp
    #[arg(long, default_value_t = 90.0)]
    pub rate_hz: f64,
    /// OpenGL of the renderer (default: the scenario's `[render] gl`, egl)
    #[arg(long, value_enum)]
    pub gl: Option<GlArg>,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ChannelSetArg {
    /// Body-corner vertical accelerations acc_FL … acc_RR
    Corners,
    /// Camera vertical displacement, pitch and roll
    Camera,
    /// Camera vertical displacement and the gyro's pitch and roll rates
    CameraRates,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceArg {
    Reference,
    Mujoco,
    /// Control case: rear wheels on an independent road (white inputs, as SSI assumes)
    IndependentRear,
    /// The whole chain: MuJoCo with the scenario's camera and IMU, recorded to MCAP, z from
    /// the monitor (--z-from), rates from the gyro; no noise added (--noise is ignored)
    Monitor,
}

#[derive(Debug, Args)]
pub struct BenchModalArgs {
    /// Number of seeded roads
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// The first road's seed (FIRST … FIRST + SEEDS − 1; seeds beyond 20 were never looked at
    /// while tuning the monitor)
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub first_seed: u64,
    /// Record length per road, seconds
    #[arg(long, default_value_t = 120.0)]
    pub duration_s: f64,
    /// Speed, km/h
    #[arg(long, default_value_t = 20.0)]
    pub speed_kmh: f64,
    /// White measurement noise as a fraction of each channel's standard deviation
    #[arg(long, default_value_t = 0.05)]
    pub noise: f64,
    /// Channel set
    #[arg(long, value_enum, default_value = "corners")]
    pub channels: ChannelSetArg,
    /// Records from the reference model, from MuJoCo truth, or through the whole chain
    #[arg(long, value_enum, default_value = "reference")]
    pub source: SourceArg,
    /// The roads (and, with --source monitor, the camera and IMU): a scenario with a [road],
    /// whose class, spectrum and step every seed keeps (default: class B, ISO 8608's n⁻²);
    /// --speed-kmh and --duration-s override its own
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// --source monitor: which of the monitor's displacements is z
    #[arg(long, value_enum, default_value = "exact")]
    pub z_from: ZSourceArg,
    /// Hold the road spectrum at ISO 8608's n⁻² instead of fitting its shape (as `identify
    /// --iso-road`)
    #[arg(long)]
    pub iso_road: bool,
    /// Compare healthy and faulted records seed by seed instead (COMPONENT:CORNER:RATIO, e.g.
    /// spring:RR:0.6): identified frequency and damping changes against the exact ones
    #[arg(long)]
    pub fault: Option<String>,
    /// Hold the rear delay at wheelbase/speed instead of fitting it (as `identify
    /// --fixed-delay`)
    #[arg(long)]
    pub fixed_delay: bool,
    /// Tell the identification the speed × (1 + this), as a speedometer's error would (e.g.
    /// 0.05); the records are driven at --speed-kmh
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub speed_error: f64,
    /// Print the figures as JSON, each mode with its worst seed and every seed's result
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchSsiArgs {
    /// Repetitions (the median is reported, and the fastest)
    #[arg(long, default_value_t = 11)]
    pub repeat: usize,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum IntegratorArg {
    Rk4,
    Implicitfast,
    Euler,
}

#[derive(Debug, Args)]
pub struct BenchPhysicsArgs {
    /// Scenario to step (file or built-in name)
    #[arg(long, default_value = "road-b-20kmh")]
    pub scenario: PathBuf,
    /// Simulated seconds per integrator (default: the scenario's duration)
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Integrators to measure (default: all)
    #[arg(long = "integrator", value_enum)]
    pub integrators: Vec<IntegratorArg>,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

impl From<GlArg> for Gl {
    fn from(g: GlArg) -> Self {
        match g {
            GlArg::Egl => Gl::Egl,
            GlArg::Osmesa => Gl::Osmesa,
        }
    }
}
