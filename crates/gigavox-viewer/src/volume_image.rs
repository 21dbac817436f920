//! The volume view on screen: the latest image the refiner shows, as an egui texture painted over black
//! into the rectangle it fits ([`crate::pointer::fit_image`]). The native and the web viewer show it
//! alike.

use gigavox::render::Image;

#[derive(Default)]
pub struct VolumeImage {
    texture: Option<egui::TextureHandle>,
}

impl std::fmt::Debug for VolumeImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VolumeImage")
            .field("shown", &self.texture.is_some())
            .finish()
    }
}

impl VolumeImage {
    /// Makes `image` the one painted (its straight-alpha RGBA8, filtered linearly when scaled).
    pub fn set(&mut self, ctx: &egui::Context, image: &Image) {
        let colour = egui::ColorImage::from_rgba_unmultiplied(
            [image.width as usize, image.height as usize],
            &image.to_rgba8(),
        );
        match self.texture.as_mut() {
            Some(t) => t.set(colour, egui::TextureOptions::LINEAR),
            None => {
                self.texture =
                    Some(ctx.load_texture("volume", colour, egui::TextureOptions::LINEAR))
            }
        }
    }

    /// Paints the image into `rect` over black; nothing before the first image.
    pub fn paint(&self, ui: &egui::Ui, rect: egui::Rect) {
        if let Some(texture) = &self.texture {
            ui.painter().rect_filled(rect, 0.0, egui::Color32::BLACK);
            ui.painter().image(
                texture.id(),
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                egui::Color32::WHITE,
            );
        }
    }
}
