//! Files the viewer, the CLI and the benchmark write: under a temporary name in the same folder, renamed when complete,
//! so an interrupted run never leaves a half-written file that looks valid. (Native only in use: the web
//! viewer has no file system and shows no file buttons.)

use std::path::{Path, PathBuf};

use anyhow::Context;
use gigavox::render::Image;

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

/// Writes `image` as an RGBA8 PNG (straight alpha), atomically.
pub fn write_png(path: &Path, image: &Image) -> anyhow::Result<()> {
    let rgba = image.to_rgba8();
    write_atomically(path, |tmp| {
        image::save_buffer_with_format(
            tmp,
            &rgba,
            image.width,
            image.height,
            image::ColorType::Rgba8,
            image::ImageFormat::Png,
        )
        .with_context(|| format!("cannot write {}", path.display()))
    })
}

/// Writes `value` as pretty JSON with a final newline, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).context("statistics serialise")?;
    write_atomically(path, |tmp| {
        std::fs::write(tmp, text + "\n").with_context(|| format!("cannot write {}", path.display()))
    })
}
