//! One module per subcommand: check the flags, call the library, print text or JSON.

pub mod bench;
pub mod demo;
pub mod export;
pub mod identify;
pub mod modes;
pub mod sim;
pub mod simulate_linear;

use std::io::Write;

use crate::cli::Command;

/// Runs a parsed command, writing its results to `out`.
pub fn run(command: &Command, out: &mut dyn Write) -> anyhow::Result<()> {
    match command {
        Command::Demo(a) => demo::run(a, out),
        Command::Sim(a) => sim::run(a, out),
        Command::Modes(a) => modes::run(a, out),
        Command::SimulateLinear(a) => simulate_linear::run(a, out),
        Command::Identify(a) => identify::run(a, out),
        Command::Export(e) => export::run(e, out),
        Command::Bench(b) => bench::run(b, out),
    }
}

/// Writes `contents` to `path` through a temporary file in the same folder, so a failure
/// leaves no half-written output.
pub fn write_atomically(path: &std::path::Path, contents: &[u8]) -> anyhow::Result<()> {
    use anyhow::Context;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    if !dir.is_dir() {
        anyhow::bail!(
            "{}: output folder {} does not exist",
            path.display(),
            dir.display()
        );
    }
    let name = path
        .file_name()
        .with_context(|| format!("{}: expected a file name", path.display()))?;
    let tmp = dir.join(format!(".{}.partial", name.to_string_lossy()));
    std::fs::write(&tmp, contents).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}
