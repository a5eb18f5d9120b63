//! `bumpstop recover`: a finished recording from an unfinished or damaged one — every message in
//! a complete, CRC-checked chunk, up to the first record that is cut or damaged
//! (`bumpstop_transport::recording::salvage`).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use bumpstop_transport::recording::salvage;

use crate::cli::RecoverArgs;

/// Where the salvaged recording goes when not told: the name the writer meant (`r.mcap` for
/// `r.mcap.partial`), else `r.recovered.mcap` beside `r.mcap`.
fn default_output(input: &Path) -> PathBuf {
    let name = input.to_string_lossy();
    if let Some(meant) = name.strip_suffix(".partial") {
        return PathBuf::from(meant);
    }
    let stem = name.strip_suffix(".mcap").unwrap_or(&name);
    PathBuf::from(format!("{stem}.recovered.mcap"))
}

pub fn run(args: &RecoverArgs, out: &mut dyn Write) -> Result<()> {
    if !args.input.is_file() {
        bail!("{}: no such recording", args.input.display());
    }
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| default_output(&args.input));
    let kept = salvage(&args.input, &output, super::compression(args.compression))?;
    if args.json {
        let mut v = serde_json::to_value(&kept)?;
        v["output"] = output.display().to_string().into();
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "wrote {}: {} messages on {} channels (read {} of {} bytes of {}){}",
        output.display(),
        kept.messages,
        kept.channels,
        kept.read_bytes,
        kept.input_bytes,
        args.input.display(),
        kept.stopped
            .as_deref()
            .map(|s| format!("; stopped at: {s}"))
            .unwrap_or_default()
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_recording_recovers_under_the_name_it_was_meant_to_have() {
        assert_eq!(
            default_output(Path::new("d/r.mcap.partial")),
            PathBuf::from("d/r.mcap")
        );
        assert_eq!(
            default_output(Path::new("d/r.mcap")),
            PathBuf::from("d/r.recovered.mcap")
        );
        assert_eq!(
            default_output(Path::new("r.bag")),
            PathBuf::from("r.bag.recovered.mcap")
        );
    }
}
