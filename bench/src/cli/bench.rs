//! Flags of the `bench` subcommands.

use super::*;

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
    /// What a running verdict costs: a drive closed-loop, each window's diagnosis timed against
    /// the sensor time between verdicts, per window length
    Verdict(BenchVerdictArgs),
    /// What the live view costs: the rendered bump closed-loop without --foxglove, with it and
    /// no viewer, with a viewer reading everything, and with one that stopped reading
    LiveView(BenchLiveViewArgs),
    /// `road`'s ISO 8608 classification on seeded families of generated profiles: classes A–E,
    /// waviness 1.5–3.5 (one slope, and two meeting at n0): class right, waviness error
    Road(BenchRoadArgs),
    /// `calibrate` on seeded stereo chessboard sets made through known lenses (wide, rational,
    /// fisheye; blur, small and large boards, partial and unsynchronised views): fx and
    /// baseline against the truth, views rejected, coverage
    Calibration(BenchCalibrationArgs),
}

#[derive(Debug, Args)]
pub struct BenchCalibrationArgs {
    /// Lens families, comma-separated
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "wide,rational,fisheye"
    )]
    pub lens: Vec<LensFamilyArg>,
    /// Sets per family
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// The first seed
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Also fit each set as `calibrate` did before (the classic detector, an 11-px refinement
    /// window, every view used), beside
    #[arg(long)]
    pub before: bool,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchRoadArgs {
    /// Seeds per class and shape
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// The first seed
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Length of each profile, m
    #[arg(long, default_value_t = 2000.0)]
    pub length_m: f64,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchLiveViewArgs {
    /// Rounds, each running every case once, in turn
    #[arg(long, default_value_t = 2)]
    pub rounds: usize,
    /// Simulated seconds of each run (the 10 km/h bump scenario)
    #[arg(long, default_value_t = 4.0)]
    pub duration_s: f64,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchVerdictArgs {
    /// Window lengths, s, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "60,120")]
    pub window_s: Vec<f64>,
    /// Sensor time between verdicts, s
    #[arg(long, default_value_t = 10.0)]
    pub every_s: f64,
    /// Drive after the first window, s
    #[arg(long, default_value_t = 100.0)]
    pub watch_s: f64,
    /// Road class
    #[arg(long, default_value = "B")]
    pub class: String,
    /// Speed, km/h
    #[arg(long, default_value_t = 20.0)]
    pub speed_kmh: f64,
    /// Road seed (the IMU's is 10 000 more)
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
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
    /// Drive this measured profile (CSV or OpenCRG, as `[road] file`) instead of seeded roads;
    /// repeat for a family: one record each, numbered from --first-seed, whose noise and IMU
    /// are seeded as a seeded road's
    #[arg(long, value_name = "FILE", conflicts_with = "seeds")]
    pub road_file: Vec<PathBuf>,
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
