//! The soak: the real processes for hours of realtime-paced road (`bench soak`).

use super::*;

/// The soak: the real processes for an hour (by default) of realtime-paced road, and what they
/// lost, how their memory went and how long the monitor took. Fails if anything was lost.
pub(super) fn run(args: &crate::cli::BenchSoakArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::soak::{SoakSetup, run};
    let dir = args.dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("bumpstop-soak-{}", std::process::id()))
    });
    let setup = SoakSetup {
        scenario: args.scenario.clone(),
        duration_s: args.duration_s,
        dir,
        every_s: args.every_s,
    };
    let bar = indicatif::ProgressBar::new(args.duration_s.ceil() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("soak {bar:30} {pos}/{len} s {msg}")
            .expect("valid template"),
    );
    let soak = run(&setup, &mut |elapsed, rss| {
        bar.set_position(elapsed as u64);
        let mib = |r: Option<f64>| r.map_or("-".into(), |m| format!("{m:.0}"));
        bar.set_message(format!(
            "RSS MiB: sim {}, monitor {}, record {}",
            mib(rss[0]),
            mib(rss[1]),
            mib(rss[2])
        ));
    })?;
    bar.finish_and_clear();
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&soak)?)?;
    } else {
        writeln!(
            out,
            "bench soak: {} for {:.0} s, projected camera, realtime pacing ({:.0} s of wall time)",
            soak.scenario, soak.duration_s, soak.wall_s
        )?;
        writeln!(
            out,
            "published {} messages; lost: monitor {}, record {}; {}",
            soak.published,
            soak.monitor_lost,
            soak.record_lost,
            soak.pacing
                .as_deref()
                .unwrap_or("no pacing deadline missed")
        )?;
        writeln!(
            out,
            "{:<8} {:>10} {:>10} {:>10} {:>12}",
            "process", "start MiB", "end MiB", "max MiB", "MiB/h"
        )?;
        for m in &soak.memory {
            writeln!(
                out,
                "{:<8} {:>10.1} {:>10.1} {:>10.1} {:>12.2}",
                m.process, m.start_mib, m.end_mib, m.max_mib, m.growth_mib_per_h
            )?;
        }
        for name in ["delivery", "output"] {
            if let Some(l) = soak.monitor["bus"]["latency_ms"].get(name)
                && l.is_object()
            {
                writeln!(
                    out,
                    "latency {name:<9}: p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.2} ms ({} messages)",
                    l["p50"].as_f64().unwrap_or(f64::NAN),
                    l["p99"].as_f64().unwrap_or(f64::NAN),
                    l["p999"].as_f64().unwrap_or(f64::NAN),
                    l["max"].as_f64().unwrap_or(f64::NAN),
                    l["count"]
                )?;
            }
        }
        for method in ["exact", "vision"] {
            if let Some(e) = soak.monitor.get(method).filter(|e| e.is_object()) {
                writeln!(
                    out,
                    "{method:>6}: RMS error {:.2} mm against truth ({} samples)",
                    e["rms_error_mm"].as_f64().unwrap_or(f64::NAN),
                    e["samples"]
                )?;
            }
        }
        writeln!(
            out,
            "recording {}, memory samples {}",
            soak.recording.display(),
            soak.memory_csv.display()
        )?;
    }
    if soak.monitor_lost > 0 || soak.record_lost > 0 {
        anyhow::bail!(
            "soak: messages lost (monitor {}, record {})",
            soak.monitor_lost,
            soak.record_lost
        );
    }
    Ok(())
}
