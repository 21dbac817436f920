//! Files the CLI writes: PNG images, depth images, statistics JSON and per-frame CSV. Every file is
//! written under a temporary name in the same folder and renamed when complete, so an interrupted run
//! never leaves a half-written file that looks valid.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use gigavox::render::{Image, View};
use gigavox::session::FrameReport;
use gigavox::volume::VolumeInfo;

pub use gigavox_viewer::files::{write_atomically, write_json, write_png};

/// Writes the depth image scaled between the nearest and farthest points of the volume's bounding box
/// seen from the eye; returns that range (world units) so the values can be mapped back.
pub fn write_depth(
    path: &Path,
    image: &Image,
    view: &View,
    info: &VolumeInfo,
) -> anyhow::Result<[f32; 2]> {
    let [near, far] = gigavox::stats::depth_range(view, info);
    let pixels: Vec<u16> = image
        .depth
        .iter()
        .map(|&t| {
            if t.is_finite() {
                (((t - near) / (far - near)).clamp(0.0, 1.0) * 65534.0) as u16
            } else {
                u16::MAX
            }
        })
        .collect();
    let buffer: image::ImageBuffer<image::Luma<u16>, Vec<u16>> =
        image::ImageBuffer::from_raw(image.width, image.height, pixels)
            .context("depth buffer has the image's size")?;
    write_atomically(path, |tmp| {
        buffer
            .save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("cannot write {}", path.display()))
    })?;
    Ok([near, far])
}

/// `--stats` of a still render (defined in the library, so the Python package has the same keys).
pub use gigavox::stats::{StillStats as StatsFile, bytes_read_so_far};

/// One row of a camera path's frames.csv.
#[derive(Debug, Clone)]
pub struct FrameRow {
    pub frame: u32,
    pub seconds: f64,
    pub render_seconds: f64,
    pub requests: u64,
    pub bricks_produced: u64,
    pub tiles_produced: u64,
    pub evictions: u64,
    pub bytes_uploaded: u64,
    pub slots_in_use: u32,
    pub tiles_in_use: u32,
    pub working_set_slots: usize,
    pub hit_rate: f64,
    pub failed_allocations: u64,
    /// The frame's resolution (the viewer lowers it while the camera moves).
    pub width: u32,
    pub height: u32,
    /// Seconds from the start of the run to the end of this frame.
    pub elapsed: f64,
    /// A pass of a still (the viewer's refinement once the camera stops), not an interactive frame.
    pub still: bool,
}

impl FrameRow {
    pub fn from_report(frame: u32, r: &FrameReport, elapsed: f64) -> Self {
        Self {
            frame,
            seconds: r.wall_seconds,
            render_seconds: r.render.seconds,
            requests: r.cache.requests,
            bricks_produced: r.cache.bricks_produced,
            tiles_produced: r.cache.tiles_produced,
            evictions: r.cache.bricks_evicted + r.cache.tiles_evicted,
            bytes_uploaded: r.bytes_uploaded,
            slots_in_use: r.slots_in_use,
            tiles_in_use: r.tiles_in_use,
            working_set_slots: r.working_set_slots,
            hit_rate: r.cache.hit_rate(),
            failed_allocations: r.cache.failed_allocations,
            width: r.image.width,
            height: r.image.height,
            elapsed,
            still: false,
        }
    }
}

pub const FRAMES_CSV_HEADER: &str = "frame,seconds,render_seconds,requests,bricks_produced,tiles_produced,evictions,bytes_uploaded,slots_in_use,tiles_in_use,working_set_slots,hit_rate,failed_allocations,width,height,elapsed,still";

pub fn write_frames_csv(path: &Path, rows: &[FrameRow]) -> anyhow::Result<()> {
    write_atomically(path, |tmp| {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(tmp)
                .with_context(|| format!("cannot write {}", path.display()))?,
        );
        writeln!(f, "{FRAMES_CSV_HEADER}")?;
        for r in rows {
            writeln!(
                f,
                "{},{:.6},{:.6},{},{},{},{},{},{},{},{},{:.4},{},{},{},{:.6},{}",
                r.frame,
                r.seconds,
                r.render_seconds,
                r.requests,
                r.bricks_produced,
                r.tiles_produced,
                r.evictions,
                r.bytes_uploaded,
                r.slots_in_use,
                r.tiles_in_use,
                r.working_set_slots,
                r.hit_rate,
                r.failed_allocations,
                r.width,
                r.height,
                r.elapsed,
                u8::from(r.still)
            )?;
        }
        f.flush()?;
        Ok(())
    })
}

pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Checks, before any work, that a file can be written at `path` (what `flag` names): its folder exists,
/// is a folder and takes new files, and `path` is not itself a folder. Writes nothing that outlives the
/// call (a probe file is created and removed at once). The message is one line for the user.
pub fn check_file_writable(flag: &str, path: &Path) -> Result<(), String> {
    let shown = path.display();
    if path.is_dir() {
        return Err(format!("{flag} {shown}: is a folder, not a file"));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match std::fs::metadata(parent) {
        Ok(m) if m.is_dir() => probe(parent).map_err(|e| format!("{flag} {shown}: {e}")),
        Ok(_) => Err(format!(
            "{flag} {shown}: {} is not a folder",
            parent.display()
        )),
        Err(_) => Err(format!(
            "{flag} {shown}: folder {} does not exist",
            parent.display()
        )),
    }
}

/// Checks, before any work, that `path` is a folder files can be written into, or can be created as one
/// (its nearest existing ancestor is a writable folder). Creates nothing that outlives the call.
pub fn check_dir_writable(flag: &str, path: &Path) -> Result<(), String> {
    let shown = path.display();
    let mut existing = path;
    loop {
        match std::fs::metadata(existing) {
            Ok(m) if m.is_dir() => break,
            Ok(_) if existing == path => {
                return Err(format!("{flag} {shown}: is a file, not a folder"));
            }
            Ok(_) => {
                return Err(format!(
                    "{flag} {shown}: {} is a file, not a folder",
                    existing.display()
                ));
            }
            Err(_) => {
                existing = match existing.parent() {
                    Some(p) if !p.as_os_str().is_empty() => p,
                    _ => Path::new("."),
                };
            }
        }
    }
    probe(existing).map_err(|e| format!("{flag} {shown}: {e}"))
}

/// Creates and removes a uniquely named empty file in `dir`: the one portable test that new files can
/// be created there (permissions, read-only file systems, ACLs).
fn probe(dir: &Path) -> Result<(), String> {
    let name = format!(".gigavox-write-probe-{}", std::process::id());
    let path = dir.join(name);
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&path)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&path);
            Ok(())
        }
        Err(e) => Err(format!("cannot write in {}: {e}", dir.display())),
    }
}
