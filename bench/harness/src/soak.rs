//! The soak (`bumpstop bench soak`): a long realtime-paced drive through the real processes —
//! `sim` (projected camera) → Zenoh on loopback → `monitor` and `record` — with each process's
//! resident memory sampled from `/proc` as it runs. At the end: what was lost (the monitor's and
//! the recorder's account against the source's end of stream), the memory at the start and the
//! end, the latencies the monitor measured and its error against truth.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde::Serialize;

/// What a soak runs.
#[derive(Debug, Clone)]
pub struct SoakSetup {
    /// Scenario file or built-in name (driven with the projected camera).
    pub scenario: String,
    /// Length of the drive, s (paced in real time).
    pub duration_s: f64,
    /// Where the recording, the processes' logs and the memory samples go.
    pub dir: PathBuf,
    /// Memory sampled every so many seconds.
    pub every_s: f64,
}

/// One process's resident memory over the soak, MiB.
#[derive(Debug, Clone, Serialize)]
pub struct Memory {
    /// The process: `sim`, `monitor` or `record`.
    pub process: &'static str,
    /// At the first sample after [`WARM_UP_S`] (the run's first seconds set up the scene, the
    /// bus and the queues).
    pub start_mib: f64,
    /// At the last sample, MiB.
    pub end_mib: f64,
    /// The largest sampled, MiB.
    pub max_mib: f64,
    /// (end − start) per hour of soak, MiB/h.
    pub growth_mib_per_h: f64,
}

/// The memory of the first seconds is not the start.
pub const WARM_UP_S: f64 = 30.0;

/// The soak's figures.
#[derive(Debug, Clone, Serialize)]
pub struct Soak {
    /// The scenario driven (file or built-in name).
    pub scenario: String,
    /// Length of the drive, s.
    pub duration_s: f64,
    /// Wall-clock time from the processes' start to the last one's exit, s.
    pub wall_s: f64,
    /// Each process's resident memory, for those sampled.
    pub memory: Vec<Memory>,
    /// What the source said it published, and what the sim's pacing missed.
    pub published: u64,
    /// The sim's line on the pacing deadlines it missed, where it printed one.
    pub pacing: Option<String>,
    /// The monitor's report (`monitor --json`: counts, bus tally and latencies, errors
    /// against truth) and the recorder's summary (`record --json`).
    pub monitor: serde_json::Value,
    /// The recorder's summary (`record --json`).
    pub record: serde_json::Value,
    /// Messages lost on the way, as the monitor and the recorder count them.
    pub monitor_lost: u64,
    /// Messages lost as the recorder counts them (`u64::MAX` where its summary does not say).
    pub record_lost: u64,
    /// The recording the soak made (MCAP).
    pub recording: PathBuf,
    /// Memory samples: seconds since start, then MiB per process (sim, monitor, record).
    pub memory_csv: PathBuf,
}

const PROCESSES: [&str; 3] = ["sim", "monitor", "record"];

/// Resident memory of a process, MiB (`VmRSS` of `/proc/PID/status`).
pub fn resident_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// A child whose stdout is read on its own thread (so a full pipe never stalls it) and whose
/// stderr goes to a log file.
struct Process {
    name: &'static str,
    child: Child,
    stdout: std::thread::JoinHandle<String>,
}

impl Process {
    fn spawn(name: &'static str, args: &[String], log: &Path) -> Result<Self> {
        let exe = std::env::current_exe().context("the bumpstop executable")?;
        let log_file = std::fs::File::create(log)
            .with_context(|| format!("creating the log {}", log.display()))?;
        let mut child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log_file)
            .spawn()
            .with_context(|| format!("starting `bumpstop {}`", args.join(" ")))?;
        let mut out = child.stdout.take().expect("piped");
        let stdout = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = out.read_to_string(&mut s);
            s
        });
        Ok(Self {
            name,
            child,
            stdout,
        })
    }

    /// Waits for the exit; its stdout, or an error naming the process and its log.
    fn wait(mut self, log: &Path) -> Result<String> {
        let status = self.child.wait()?;
        let out = self.stdout.join().unwrap_or_default();
        if !status.success() {
            anyhow::bail!(
                "`bumpstop {}` failed ({status}); its log: {}",
                self.name,
                log.display()
            );
        }
        Ok(out)
    }
}

/// Runs the soak.
pub fn run(setup: &SoakSetup, progress: &mut dyn FnMut(f64, &[Option<f64>])) -> Result<Soak> {
    check_setup(setup)?;
    std::fs::create_dir_all(&setup.dir)
        .with_context(|| format!("creating {}", setup.dir.display()))?;
    let endpoint = bumpstop_transport::bus::free_loopback_endpoint()?;
    let recording = setup.dir.join("soak.mcap");
    let memory_csv = setup.dir.join("memory.csv");
    let Drive {
        record,
        monitor,
        sim,
    } = Drive::spawn(setup, &endpoint, &recording)?;
    let pids = [sim.child.id(), monitor.child.id(), record.child.id()];
    let start = Instant::now();
    let (sim_out, samples) =
        sample_until_sim_exits(setup, sim, pids, start, &memory_csv, progress)?;
    // The sinks finish soon after the source's end (the recorder also waits for the monitor's).
    let monitor_out = monitor.wait(&log_of(setup, "monitor"))?;
    let record_out = record.wait(&log_of(setup, "record"))?;
    let wall_s = start.elapsed().as_secs_f64();
    let monitor_json = json_report("monitor", &monitor_out)?;
    let record_json = json_report("record", &record_out)?;
    let published = sim_out
        .lines()
        .find_map(|l| l.strip_prefix("published "))
        .and_then(|l| l.split_whitespace().next()?.parse().ok())
        .context("`bumpstop sim` did not say what it published")?;
    let pacing = sim_out
        .lines()
        .find(|l| l.starts_with("missed "))
        .map(str::to_string);
    let memory = memory_over(&samples);
    Ok(Soak {
        scenario: setup.scenario.clone(),
        duration_s: setup.duration_s,
        wall_s,
        memory,
        published,
        pacing,
        monitor_lost: lost(&monitor_json, &["bus", "lost"]),
        record_lost: lost(&record_json, &["lost"]),
        monitor: monitor_json,
        record: record_json,
        recording,
        memory_csv,
    })
}

/// Rejects a setup the soak cannot run before any process starts: the durations, and the
/// scenario (so it fails here, not in a child).
fn check_setup(setup: &SoakSetup) -> Result<()> {
    if !(setup.duration_s.is_finite() && setup.duration_s > 0.0) {
        anyhow::bail!("duration_s: expected seconds > 0, got {}", setup.duration_s);
    }
    if !(setup.every_s.is_finite() && setup.every_s > 0.0) {
        anyhow::bail!("every_s: expected seconds > 0, got {}", setup.every_s);
    }
    bumpstop_models::Scenario::load(Path::new(&setup.scenario))?;
    Ok(())
}

/// Where a process of the soak logs its stderr.
fn log_of(setup: &SoakSetup, name: &str) -> PathBuf {
    setup.dir.join(format!("{name}.log"))
}

/// The soak's three processes on one loopback endpoint.
struct Drive {
    /// The recorder, writing the MCAP.
    record: Process,
    /// The monitor, reporting as JSON.
    monitor: Process,
    /// The source, paced to the wall clock.
    sim: Process,
}

impl Drive {
    /// Starts the sinks first; the source waits until both are alive, then paces to the wall
    /// clock.
    fn spawn(setup: &SoakSetup, endpoint: &str, recording: &Path) -> Result<Self> {
        let s = |v: &[&str]| v.iter().map(|a| a.to_string()).collect::<Vec<_>>();
        let record = Process::spawn(
            "record",
            &s(&[
                "record",
                "-o",
                recording.to_str().context("a recording path in UTF-8")?,
                "--connect",
                endpoint,
                "--sources",
                "2",
                "--json",
            ]),
            &log_of(setup, "record"),
        )?;
        let monitor = Process::spawn(
            "monitor",
            &s(&["monitor", "--json", "--connect", endpoint]),
            &log_of(setup, "monitor"),
        )?;
        let duration = format!("{}", setup.duration_s);
        let sim = Process::spawn(
            "sim",
            &s(&[
                "sim",
                "--scenario",
                &setup.scenario,
                "--camera",
                "projected",
                "--pacing",
                "realtime",
                "--duration-s",
                &duration,
                "--listen",
                endpoint,
                "--wait-for-sinks",
                "2",
            ]),
            &log_of(setup, "sim"),
        )?;
        Ok(Self {
            record,
            monitor,
            sim,
        })
    }
}

/// One memory sample: seconds since start, then MiB per process (sim, monitor, record).
type Sample = (f64, [Option<f64>; 3]);

/// Samples the processes' resident memory every `setup.every_s` until the source exits,
/// writing each sample to `memory_csv` as it goes (a soak stopped early leaves its samples):
/// the source's stdout and the samples.
fn sample_until_sim_exits(
    setup: &SoakSetup,
    sim: Process,
    pids: [u32; 3],
    start: Instant,
    memory_csv: &Path,
    progress: &mut dyn FnMut(f64, &[Option<f64>]),
) -> Result<(String, Vec<Sample>)> {
    use std::io::Write;
    let mut csv = std::fs::File::create(memory_csv)
        .with_context(|| format!("creating {}", memory_csv.display()))?;
    writeln!(csv, "elapsed_s,sim_mib,monitor_mib,record_mib")?;
    let mut samples: Vec<Sample> = Vec::new();
    let mut sim = Some(sim);
    let mut next = 0.0;
    let sim_out = loop {
        let elapsed = start.elapsed().as_secs_f64();
        if elapsed >= next {
            let rss = pids.map(resident_mib);
            writeln!(
                csv,
                "{elapsed:.1},{}",
                rss.map(|r| r.map_or(String::new(), |m| format!("{m:.2}")))
                    .join(",")
            )
            .with_context(|| format!("writing {}", memory_csv.display()))?;
            samples.push((elapsed, rss));
            progress(elapsed, &rss);
            next += setup.every_s;
        }
        let p = sim.as_mut().expect("running");
        if p.child.try_wait()?.is_some() {
            break sim.take().expect("running").wait(&log_of(setup, "sim"))?;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    Ok((sim_out, samples))
}

/// A process's `--json` report parsed, or an error quoting what it printed instead.
fn json_report(name: &str, text: &str) -> Result<serde_json::Value> {
    serde_json::from_str(text)
        .with_context(|| format!("`bumpstop {name} --json` printed no JSON report: {text}"))
}

/// Each sampled process's memory over the soak: start after [`WARM_UP_S`] (or the first
/// sample), end, largest and growth per hour; processes never sampled are left out.
fn memory_over(samples: &[Sample]) -> Vec<Memory> {
    PROCESSES
        .iter()
        .enumerate()
        .filter_map(|(k, &process)| {
            let series: Vec<(f64, f64)> = samples
                .iter()
                .filter_map(|(t, rss)| Some((*t, rss[k]?)))
                .collect();
            let (t0, start_mib) = *series
                .iter()
                .find(|(t, _)| *t >= WARM_UP_S)
                .or(series.first())?;
            let (t1, end_mib) = *series.last()?;
            let max_mib = series.iter().map(|s| s.1).fold(0.0, f64::max);
            Some(Memory {
                process,
                start_mib,
                end_mib,
                max_mib,
                growth_mib_per_h: if t1 > t0 {
                    (end_mib - start_mib) / (t1 - t0) * 3600.0
                } else {
                    0.0
                },
            })
        })
        .collect()
}

/// The lost count at `path` in a report (`u64::MAX` where the report does not say).
fn lost(v: &serde_json::Value, path: &[&str]) -> u64 {
    path.iter()
        .try_fold(v, |v, k| v.get(k))
        .and_then(|v| v.as_u64())
        .unwrap_or(u64::MAX)
}
