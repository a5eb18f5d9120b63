//! One module per subcommand: check the flags, call the library, print text or JSON.

pub mod baseline;
pub mod bench;
pub mod calibrate;
pub mod camera;
pub mod demo;
pub mod detection;
pub mod diagnose;
pub mod export;
pub mod identify;
pub mod imu;
pub mod live_view;
pub mod merge;
pub mod modes;
pub mod monitor;
pub mod publishing;
pub mod record;
pub mod recover;
pub mod replay;
pub mod road;
pub mod sim;
pub mod simulate_linear;
pub mod sweep;
pub mod validate;

use std::io::Write;

use crate::cli::Command;

/// Runs a parsed command, writing its results to `out`.
pub fn run(command: &Command, out: &mut dyn Write) -> anyhow::Result<()> {
    match command {
        Command::Demo(a) => demo::run(a, out),
        Command::Sim(a) => sim::run(a, out),
        Command::Record(a) => record::run(a, out),
        Command::Replay(a) => replay::run(a, out),
        Command::Imu(a) => imu::run(a, out),
        Command::Camera(a) => camera::run(a, out),
        Command::Calibrate(a) => calibrate::run(a, out),
        Command::Recover(a) => recover::run(a, out),
        Command::Monitor(a) => monitor::run(a, out),
        Command::Modes(a) => modes::run(a, out),
        Command::Road(a) => road::run(a, out),
        Command::SimulateLinear(a) => simulate_linear::run(a, out),
        Command::Identify(a) => identify::run(a, out),
        Command::Diagnose(a) => diagnose::run(a, out),
        Command::Baseline(a) => baseline::run(a, out),
        Command::Validate(a) => validate::run(a, out),
        Command::Detection(a) => detection::run(a, out),
        Command::Merge(a) => merge::run(a, out),
        Command::Sweep(a) => sweep::run(a, out),
        Command::Export(e) => export::run(e, out),
        Command::Bench(b) => bench::run(b, out),
    }
}

/// The bus options as the sensors crate takes them.
pub fn bus_config(args: &crate::cli::BusArgs) -> bumpstop_transport::bus::BusConfig {
    bumpstop_transport::bus::BusConfig {
        connect: args.connect.clone(),
        listen: args.listen.clone(),
        config_file: args.zenoh_config.clone(),
        shared_memory: !args.no_shared_memory,
    }
}

/// Set once Ctrl-C (SIGINT) or SIGTERM arrives; long-running commands finish their files and
/// stop. The handler is installed on first use.
pub fn interrupted() -> bool {
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicBool, Ordering};
    static FLAG: OnceLock<&'static AtomicBool> = OnceLock::new();
    let flag = FLAG.get_or_init(|| {
        let flag: &'static AtomicBool = Box::leak(Box::new(AtomicBool::new(false)));
        // If another handler is installed already, Ctrl-C keeps its default meaning.
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
        flag
    });
    flag.load(Ordering::SeqCst)
}

/// Checks a `--rate`-like factor.
pub fn positive(flag: &str, value: f64) -> anyhow::Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        anyhow::bail!("{flag}: expected a number > 0, got {value}")
    }
}

/// The chunk compression the flag names.
pub fn compression(arg: crate::cli::CompressionArg) -> bumpstop_transport::recording::Compression {
    use crate::cli::CompressionArg;
    use bumpstop_transport::recording::Compression;
    match arg {
        CompressionArg::None => Compression::None,
        CompressionArg::Lz4 => Compression::Lz4,
        CompressionArg::Zstd => Compression::Zstd,
    }
}

/// The shard asked for: `--shard I/N`, else the scheduler's environment (Slurm array, or a
/// Kubernetes Indexed Job's index with `--shard-count`).
pub fn shard(args: &crate::cli::ShardArgs) -> anyhow::Result<Option<(usize, usize)>> {
    use anyhow::bail;
    let parse = |what: &str, i: &str, n: &str| -> anyhow::Result<(usize, usize)> {
        let (Ok(i), Ok(n)) = (i.trim().parse::<usize>(), n.trim().parse::<usize>()) else {
            bail!("{what}: expected I/N with whole numbers, got {i}/{n}");
        };
        if n == 0 || i >= n {
            bail!("{what}: expected 0 ≤ I < N, got {i}/{n}");
        }
        Ok((i, n))
    };
    if let Some(text) = &args.shard {
        let Some((i, n)) = text.split_once('/') else {
            bail!("--shard: expected I/N, e.g. 0/4, got {text}");
        };
        return parse("--shard", i, n).map(Some);
    }
    let env = |k: &str| std::env::var(k).ok();
    if let (Some(i), Some(n)) = (env("SLURM_ARRAY_TASK_ID"), env("SLURM_ARRAY_TASK_COUNT")) {
        return parse("SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT", &i, &n).map(Some);
    }
    if let Some(i) = env("JOB_COMPLETION_INDEX") {
        let Some(n) = args.shard_count else {
            bail!("JOB_COMPLETION_INDEX is set: give the number of shards with --shard-count");
        };
        return parse("JOB_COMPLETION_INDEX/--shard-count", &i, &n.to_string()).map(Some);
    }
    Ok(None)
}
