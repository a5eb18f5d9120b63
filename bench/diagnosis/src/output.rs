//! Files the bench writes for a user: each one whole or not at all.

/// Writes `contents` to `path` through a temporary file in the same folder, so a failure
/// leaves no half-written output.
pub fn write_atomically(path: &std::path::Path, contents: &[u8]) -> crate::Result<()> {
    use crate::errors::{Context, bail};
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    if !dir.is_dir() {
        bail!(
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
