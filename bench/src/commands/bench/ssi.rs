//! The SSI's speed and memory on a long record (`bench ssi`).

use super::*;

/// The SSI benchmark of the modal-identification issue, printed: see
/// [`bumpstop_harness::ssi_bench`].
pub(super) fn run(args: &crate::cli::BenchSsiArgs, out: &mut dyn Write) -> Result<()> {
    let f = bumpstop_harness::ssi_bench::measure(args.repeat)?;
    if args.json {
        writeln!(out, "{}", serde_json::to_value(&f)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "ACS-SSI, 600 s x 4 channels at 100 Hz, 40 block rows, orders 2..80, stabilisation + clustering, one core"
    )?;
    writeln!(
        out,
        "  identification:                 {:8.1} ms (median of {}, fastest {:.1} ms; target 30 ms: ratio {:.2})",
        f.identify_ms,
        f.repeat,
        f.identify_fastest_ms,
        f.identify_ms / f.target_ms
    )?;
    writeln!(
        out,
        "    of which the correlations:       {:8.1} ms",
        f.correlations_ms
    )?;
    writeln!(
        out,
        "  with jackknife over {} groups:  {:8.1} ms",
        f.jackknife_groups, f.identify_with_jackknife_ms
    )?;
    writeln!(
        out,
        "  road-model fit ({} Welch windows, {} iterations, jackknife over {} groups): {:8.1} ms",
        f.road_model_windows, f.road_model_iterations, f.road_model_replicates, f.road_model_fit_ms
    )?;
    writeln!(
        out,
        "  an hour streamed from CSV ({:.0} MB), identified: peak resident memory grew {:.1} MB",
        f.hour_csv_mb, f.hour_peak_rss_growth_mb
    )?;
    writeln!(
        out,
        "  an hour streamed from MCAP ({:.0} MB, z + IMU at 100 Hz): peak resident memory grew {:.1} MB (read whole into memory instead: {:.1} MB)",
        f.hour_mcap_mb, f.hour_mcap_peak_rss_growth_mb, f.hour_mcap_in_memory_growth_mb
    )?;
    Ok(())
}
