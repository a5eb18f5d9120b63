//! What the live view costs the run it shows (`bench live-view`).

use std::time::{Duration, Instant};

use bumpstop_harness::closed_loop::{run_over_bus, run_over_bus_viewed};
use bumpstop_harness::live_view::viewer::Client;
use bumpstop_harness::live_view::{LiveView, LiveViewSettings};
use bumpstop_monitor::MonitorOptions;
use bumpstop_transport::topics::Topics;

use super::*;

/// The cases, in the order each round runs them.
const CASES: [&str; 4] = ["without", "no viewer", "viewer", "stalled viewer"];

/// One run of one case.
struct Measured {
    pairs_per_s: f64,
    frames_sent: u64,
    frames_dropped: u64,
    viewer_messages: u64,
    viewer_bytes: u64,
}

/// The rendered 10 km/h bump closed-loop through the bus into the monitor, once per case per
/// round: stereo pairs per second of each, against the run without the view in the same round.
pub(super) fn run(args: &crate::cli::BenchLiveViewArgs, out: &mut dyn Write) -> Result<()> {
    if args.rounds == 0 {
        anyhow::bail!("--rounds 0: nothing would run; give at least 1");
    }
    let mut scenario = bumpstop_models::Scenario::builtin("bump-10kmh")?;
    scenario.duration_s = crate::commands::positive("--duration-s", args.duration_s)?;
    let mut rows: Vec<Vec<Measured>> = (0..CASES.len()).map(|_| Vec::new()).collect();
    for _ in 0..args.rounds {
        for (k, case) in CASES.iter().enumerate() {
            rows[k].push(measure(&scenario, case)?);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    // Each round's ratio against its own run without the view.
    let cases: Vec<serde_json::Value> = CASES
        .iter()
        .enumerate()
        .map(|(k, case)| {
            let mut rates: Vec<f64> = rows[k].iter().map(|m| m.pairs_per_s).collect();
            let mut ratios: Vec<f64> = rows[k]
                .iter()
                .zip(&rows[0])
                .map(|(m, base)| m.pairs_per_s / base.pairs_per_s)
                .collect();
            let last = rows[k].last().expect("at least one round");
            serde_json::json!({
                "case": case,
                "pairs_per_s": median(&mut rates),
                "ratio": median(&mut ratios),
                "ratios": rows[k].iter().zip(&rows[0]).map(|(m, b)| m.pairs_per_s / b.pairs_per_s).collect::<Vec<_>>(),
                "frames_sent": last.frames_sent,
                "frames_dropped": last.frames_dropped,
                "viewer_messages": last.viewer_messages,
                "viewer_mb": last.viewer_bytes as f64 / 1e6,
            })
        })
        .collect();
    let json = serde_json::json!({
        "scenario": "bump-10kmh",
        "duration_s": scenario.duration_s,
        "rounds": args.rounds,
        "cases": cases,
    });
    if args.json {
        writeln!(out, "{json}")?;
        return Ok(());
    }
    writeln!(
        out,
        "bench live-view: rendered bump-10kmh, {} s closed-loop through Zenoh into the monitor, {} rounds (median; ratio against the run without the view in the same round)",
        scenario.duration_s, args.rounds
    )?;
    writeln!(
        out,
        "{:<16} {:>9} {:>7} {:>12} {:>9} {:>16}",
        "case", "pairs/s", "ratio", "frames sent", "dropped", "viewer received"
    )?;
    for c in &cases {
        writeln!(
            out,
            "{:<16} {:>9.1} {:>7.3} {:>12} {:>9} {:>9} ({:.1} MB)",
            c["case"].as_str().unwrap_or_default(),
            c["pairs_per_s"].as_f64().unwrap_or(f64::NAN),
            c["ratio"].as_f64().unwrap_or(f64::NAN),
            c["frames_sent"],
            c["frames_dropped"],
            c["viewer_messages"],
            c["viewer_mb"].as_f64().unwrap_or(0.0)
        )?;
    }
    Ok(())
}

/// One run of `case`.
fn measure(scenario: &bumpstop_models::Scenario, case: &str) -> Result<Measured> {
    let topics = Topics::new("bench");
    let options = MonitorOptions::default();
    if case == "without" {
        let start = Instant::now();
        let (_, _, monitor) = run_over_bus(scenario, "bench", options, &mut |_| {})?;
        return Ok(Measured {
            pairs_per_s: monitor.counts.pairs as f64 / start.elapsed().as_secs_f64(),
            frames_sent: 0,
            frames_dropped: 0,
            viewer_messages: 0,
            viewer_bytes: 0,
        });
    }
    let settings = LiveViewSettings::parse(Some("127.0.0.1:0"))?;
    let mut view = LiveView::start(&settings, topics, scenario, true)?;
    let port = view.port();
    let channels = bumpstop_harness::live_view::channels::ALL.len();
    // A viewer connects and subscribes to everything before the run starts.
    let viewer = match case {
        "no viewer" => None,
        _ => {
            let mut c =
                Client::connect(port, Duration::from_secs(10)).map_err(anyhow::Error::msg)?;
            c.await_channels(Duration::from_secs(10), |c| c.channels.len() >= channels);
            c.subscribe_all().map_err(anyhow::Error::msg)?;
            Some(c)
        }
    };
    // The reading viewer reads on a thread of its own until the server closes; the stalled one
    // is held open here, never read.
    let (reader, stalled) = match (case, viewer) {
        ("viewer", Some(mut c)) => (
            Some(std::thread::spawn(move || {
                c.count_all(Duration::from_secs(600))
            })),
            None,
        ),
        (_, c) => (None, c),
    };
    let start = Instant::now();
    let (_, _, monitor) = run_over_bus_viewed(scenario, "bench", options, &mut view)?;
    let wall = start.elapsed().as_secs_f64();
    let counts = view.stop();
    drop(stalled);
    let (viewer_messages, viewer_bytes) = match reader {
        Some(r) => r
            .join()
            .map_err(|_| anyhow::anyhow!("the viewer thread panicked"))?,
        None => (0, 0),
    };
    Ok(Measured {
        pairs_per_s: monitor.counts.pairs as f64 / wall,
        frames_sent: counts.frames_sent,
        frames_dropped: counts.frames_dropped,
        viewer_messages,
        viewer_bytes,
    })
}
