//! Writes the seeds of every fuzz target (`bumpstop_harness::fuzzing::seeds`) into `DIR/<target>/`, as
//! `fuzz/run.sh` starts its corpora from: `cargo run --release --example fuzz_seeds -- DIR`.

fn main() -> anyhow::Result<()> {
    let Some(dir) = std::env::args_os().nth(1) else {
        anyhow::bail!("usage: fuzz_seeds DIR");
    };
    for t in bumpstop_harness::fuzzing::TARGETS {
        let at = std::path::Path::new(&dir).join(t.name);
        std::fs::create_dir_all(&at)?;
        for (k, seed) in bumpstop_harness::fuzzing::seeds(t.name).iter().enumerate() {
            std::fs::write(at.join(format!("seed-{k}")), seed)?;
        }
    }
    Ok(())
}
