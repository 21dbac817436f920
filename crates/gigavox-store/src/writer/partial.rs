//! The output folder under construction: `OUTPUT.partial-XXXX` beside the output, renamed onto the output
//! only once everything is written and removed on any error (or panic), so an interrupted conversion never
//! leaves anything that looks like a valid store at the output path.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

#[derive(Debug)]
pub struct PartialDir {
    path: PathBuf,
    committed: bool,
}

impl PartialDir {
    /// Creates a fresh partial folder for `output` in the same parent folder (so the final rename stays on
    /// one file system).
    pub fn create(output: &Path) -> Result<Self> {
        let name = output
            .file_name()
            .ok_or_else(|| {
                Error::BadOptions(format!("output {} has no file name", output.display()))
            })?
            .to_string_lossy()
            .into_owned();
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let suffix = format!("{:x}{:05x}", std::process::id(), stamp & 0xFFFFF);
        let path = output.with_file_name(format!("{name}.partial-{suffix}"));
        std::fs::create_dir_all(&path).map_err(|e| Error::io(&path, e))?;
        Ok(Self {
            path,
            committed: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Moves the finished folder onto `output`, replacing what is there (the caller checked `--force`).
    pub fn commit(mut self, output: &Path) -> Result<()> {
        if let Ok(meta) = std::fs::symlink_metadata(output) {
            let removed = if meta.is_dir() {
                std::fs::remove_dir_all(output)
            } else {
                std::fs::remove_file(output)
            };
            removed.map_err(|e| Error::io(output, e))?;
        }
        std::fs::rename(&self.path, output).map_err(|e| Error::io(output, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for PartialDir {
    fn drop(&mut self) {
        if !self.committed {
            // Best effort: the error that got us here is the one worth reporting.
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}
