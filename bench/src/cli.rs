//! Raw command-line flags, as clap parses them. Checking and meaning live in [`crate::commands`].

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use bumpstop_models::scenario::Gl;

mod analysis;
mod bench;
mod monitor;
mod sources;
pub use analysis::*;
pub use bench::*;
pub use monitor::*;
pub use sources::*;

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
    /// Classify a road profile (CSV: distance, left, right) per ISO 8608: each track's
    /// displacement PSD, Gd(n0) and its class, the waviness (and a second slope where the data
    /// ask for it)
    Road(RoadArgs),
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
    /// The running verdict's campaign: false alarms per hour on healthy drives, and time to
    /// detect parts failing mid-drive (steps and ramps), closed-loop
    Detection(DetectionArgs),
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
    #[command(flatten)]
    pub view: LiveViewArgs,
}

#[derive(Debug, Args)]
pub struct RoadArgs {
    /// The profile: CSV with a header `distance_m,left_m,right_m` (or `_mm`), evenly spaced,
    /// or an OpenCRG surface (`.crg`, any of its four data formats)
    pub file: PathBuf,
    /// For an OpenCRG surface: the distance between the wheel paths, centred on its reference
    /// line, m (default: the default car's track)
    #[arg(long)]
    pub track_m: Option<f64>,
    /// Draw each track's PSD against the class limits into this PNG
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Print the classification as JSON
    #[arg(long)]
    pub json: bool,
}

/// The live view in Foxglove's app, for the commands that run or watch a drive.
#[derive(Debug, Clone, Args)]
pub struct LiveViewArgs {
    /// Serve a live view of the run to Foxglove's app (WebSocket) on HOST:PORT; without a
    /// value 127.0.0.1:8765, this machine only. Layout: docs/live-view-layout.json
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1,
          default_missing_value = bumpstop_harness::live_view::DEFAULT_ADDRESS)]
    pub foxglove: Option<String>,
    /// Stereo pairs per second of sensor time the live view shows
    #[arg(long, default_value_t = bumpstop_harness::live_view::DEFAULT_PAIRS_PER_S,
          value_name = "PAIRS", requires = "foxglove")]
    pub foxglove_pairs_per_s: f64,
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

impl From<GlArg> for Gl {
    fn from(g: GlArg) -> Self {
        match g {
            GlArg::Egl => Gl::Egl,
            GlArg::Osmesa => Gl::Osmesa,
        }
    }
}
