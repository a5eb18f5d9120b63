//! Loss, ordering and latency on the bus (`bench bus`).

use super::*;

/// Bus benchmark: loss, ordering and latency of paced sensor traffic, then burst throughput.
pub(super) fn run(args: &crate::cli::BenchBusArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bus_traffic::{Traffic, measure};
    crate::commands::positive("--seconds", args.seconds)?;
    if args.width == 0 || args.height == 0 {
        anyhow::bail!(
            "--width/--height: expected a size > 0, got {}x{}",
            args.width,
            args.height
        );
    }
    let mut figures = Vec::new();
    for shared_memory in [true, false]
        .into_iter()
        .take(if args.compare_tcp { 2 } else { 1 })
    {
        figures.push(measure(Traffic {
            seconds: args.seconds,
            width: args.width,
            height: args.height,
            burst_pairs: args.burst_pairs,
            shared_memory,
        })?);
    }
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "width": args.width, "height": args.height, "figures": figures })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "bus: {} s of 90 Hz stereo {}x{} + camera info + 400 Hz IMU, real-time paced, lossless, two Zenoh sessions on loopback",
        args.seconds, args.width, args.height
    )?;
    let ms = |l: Option<bumpstop_harness::latency::LatencyMs>| {
        l.map_or("-".to_string(), |l| {
            format!("{:.2} / {:.2} ms", l.median, l.p99)
        })
    };
    for f in &figures {
        writeln!(
            out,
            "{}: published {}, received {}, lost {}, gaps {}, reordered {}; generator late > 2 ms: {} (worst {:.1} ms)",
            if f.shared_memory {
                "shared memory"
            } else {
                "TCP only"
            },
            f.published,
            f.received,
            f.lost,
            f.gaps,
            f.reordered,
            f.missed_deadlines,
            f.worst_late_ms
        )?;
        writeln!(
            out,
            "  latency median / p99: images {}, IMU {}",
            ms(f.image_latency_ms),
            ms(f.imu_latency_ms)
        )?;
        if let (Some(p), Some(mb)) = (f.burst_pairs_per_s, f.burst_mb_per_s) {
            writeln!(out, "  burst: {p:.0} stereo pairs/s ({mb:.0} MB/s)")?;
        }
    }
    Ok(())
}
