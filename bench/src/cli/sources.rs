//! Flags of the commands that run or record sources: sim, recover, record, replay, calibrate, camera, imu.

use super::*;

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
    #[command(flatten)]
    pub view: LiveViewArgs,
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
    #[command(flatten)]
    pub view: LiveViewArgs,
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
    /// The lens model: a pinhole with polynomial distortion, or an equidistant fisheye
    #[arg(long, value_enum, default_value = "pinhole")]
    pub camera_model: CameraModelArg,
    /// Radial distortion terms to fit: pinhole 0–3 (k1–k3, `plumb_bob`) or 4–6 (the rational
    /// model's k4–k6 too, `rational_polynomial`); fisheye 0–4 (`equidistant`)
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(0..=6))]
    pub k_coefficients: u8,
    /// Hold the tangential distortion terms at 0 (pinhole; with a narrow lens they trade with
    /// the principal point)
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
pub enum CameraModelArg {
    /// Pinhole with plumb-bob or rational distortion
    Pinhole,
    /// Equidistant fisheye (OpenCV's fisheye model)
    Fisheye,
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
    #[command(flatten)]
    pub view: LiveViewArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SerialProtocolArg {
    /// WIT-motion's 11-byte frames (0x55, type, 4 × i16 LE, checksum): acceleration 0x51,
    /// angular rate 0x52, angle 0x53, quaternion 0x59
    Wit,
    /// One line per reading: ax,ay,az,gx,gy,gz (m/s², rad/s) [,qw,qx,qy,qz]; and `speed,v`
    /// lines (the vehicle's speed, m/s, from its CAN or GNSS), published on
    /// `<ns>/vehicle/twist`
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
