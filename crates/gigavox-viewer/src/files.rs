//! Files the viewer and the CLI write: under a temporary name in the same folder, renamed when complete,
//! so an interrupted run never leaves a half-written file that looks valid. (Native only in use: the web
//! viewer has no file system and shows no file buttons.)

use std::path::{Path, PathBuf};

use anyhow::Context;

/// Writes `path` through `write` into a sibling temporary file, then renames it into place.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    let tmp: PathBuf = path.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    let result = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot move {} into place", path.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
