//! What the page API (`window.gigavox.converged()`, `snapshot()`, `stats()`; see web/index.html)
//! reads: the app publishes here after each turn of its loop. One thread, so a thread-local cell.

use std::cell::RefCell;

use base64::Engine;
use gigavox::render::Image;
use web_time::Instant;

#[derive(Debug, Default)]
struct Published {
    converged: bool,
    /// The volume view as last shown, at the view's full size once converged (read back from the GPU
    /// with the frame).
    image: Option<Image>,
    /// Why the viewer stopped, if it did.
    error: Option<String>,
    timing: Timing,
    /// The store's reads: started, bytes brought, failed.
    fetched: (u64, u64, u64),
}

/// When things happened, in seconds since [`start`].
#[derive(Debug, Default)]
struct Timing {
    start: Option<Instant>,
    first_image: Option<f64>,
    converged: Option<f64>,
    frames: u64,
    frame_seconds: f64,
    slowest_frame: f64,
}

impl Timing {
    fn now(&self) -> Option<f64> {
        self.start.map(|s| s.elapsed().as_secs_f64())
    }
}

/// The page started the viewer: the clock of [`stats_json`] starts.
pub fn start() {
    PAGE.with(|p| p.borrow_mut().timing.start = Some(Instant::now()));
}

/// A frame or still pass came back after its rays took `seconds`.
pub fn frame(seconds: f64) {
    PAGE.with(|p| {
        let t = &mut p.borrow_mut().timing;
        t.frames += 1;
        t.frame_seconds += seconds;
        t.slowest_frame = t.slowest_frame.max(seconds);
    });
}

/// What the store's reads have brought (requests, bytes, failures).
pub fn fetched(requests: u64, bytes: u64, failures: u64) {
    PAGE.with(|p| p.borrow_mut().fetched = (requests, bytes, failures));
}

/// The page API's `stats()`: seconds from start to the first image and to the first convergence,
/// frames and their mean and slowest ray time, and the store's reads.
pub fn stats_json() -> String {
    PAGE.with(|p| {
        let p = p.borrow();
        let t = &p.timing;
        serde_json::json!({
            "first_image_s": t.first_image,
            "converged_s": t.converged,
            "frames": t.frames,
            "mean_frame_ms": if t.frames > 0 { 1e3 * t.frame_seconds / t.frames as f64 } else { 0.0 },
            "slowest_frame_ms": 1e3 * t.slowest_frame,
            "requests": p.fetched.0,
            "bytes": p.fetched.1,
            "failures": p.fetched.2,
        })
        .to_string()
    })
}

thread_local! {
    static PAGE: RefCell<Published> = RefCell::new(Published::default());
}

/// The view's state after a turn of the UI loop.
pub fn publish(converged: bool, image: Option<&Image>) {
    PAGE.with(|p| {
        let mut p = p.borrow_mut();
        p.converged = converged;
        let now = p.timing.now();
        if converged && p.timing.converged.is_none() {
            p.timing.converged = now;
        }
        if let Some(image) = image {
            p.image = Some(image.clone());
            if p.timing.first_image.is_none() {
                p.timing.first_image = now;
            }
        }
    });
}

pub fn fail(message: String) {
    PAGE.with(|p| {
        p.borrow_mut().error.get_or_insert(message);
    });
}

pub fn converged() -> bool {
    PAGE.with(|p| p.borrow().converged)
}

pub fn has_image() -> bool {
    PAGE.with(|p| p.borrow().image.is_some())
}

pub fn error() -> Option<String> {
    PAGE.with(|p| p.borrow().error.clone())
}

/// The latest image as a PNG data URL (RGBA8, straight alpha: the bytes `gigavox render -o` writes).
pub fn snapshot_data_url() -> Result<String, String> {
    let rgba_png = PAGE.with(|p| {
        let p = p.borrow();
        let image = p.image.as_ref().ok_or("no image rendered yet")?;
        png(image)
    })?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(rgba_png)
    ))
}

fn png(image: &Image) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        &image.to_rgba8(),
        image.width,
        image.height,
        image::ExtendedColorType::Rgba8,
    )
    .map_err(|e| format!("cannot encode the PNG: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_snapshot_is_the_published_image_as_a_png() {
        assert!(snapshot_data_url().is_err(), "nothing published yet");
        let image = Image {
            width: 3,
            height: 2,
            rgba: (0..6).map(|i| [0.1 * i as f32, 0.0, 0.5, 1.0]).collect(),
            depth: vec![0.0; 6],
        };
        publish(true, Some(&image));
        assert!(converged());
        let url = snapshot_data_url().unwrap();
        let b64 = url.strip_prefix("data:image/png;base64,").unwrap();
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();
        let decoded = image::load_from_memory(&bytes).unwrap().to_rgba8();
        assert_eq!(decoded.dimensions(), (3, 2));
        assert_eq!(decoded.as_raw(), &image.to_rgba8());
    }
}
