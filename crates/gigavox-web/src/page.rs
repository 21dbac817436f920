//! What the page API (`window.gigavox.converged()`, `window.gigavox.snapshot()`; see web/index.html)
//! reads: the app publishes here after each turn of its loop. One thread, so a thread-local cell.

use std::cell::RefCell;

use base64::Engine;
use gigavox::render::Image;

#[derive(Debug, Default)]
struct Published {
    converged: bool,
    /// The volume view as last shown, at the view's full size once converged (read back from the GPU
    /// with the frame).
    image: Option<Image>,
    /// Why the viewer stopped, if it did.
    error: Option<String>,
}

thread_local! {
    static PAGE: RefCell<Published> = RefCell::new(Published::default());
}

/// The view's state after a turn of the UI loop.
pub fn publish(converged: bool, image: Option<&Image>) {
    PAGE.with(|p| {
        let mut p = p.borrow_mut();
        p.converged = converged;
        if let Some(image) = image {
            p.image = Some(image.clone());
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
