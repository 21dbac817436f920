//! # gigavox-viewer
//!
//! What `gigavox view` (native, eframe on winit) and the web viewer (eframe's web runner on WebGPU)
//! share: the transfer-function editor over the data's histogram, the HUD, camera navigation, the
//! refinement rule (moving frames at a scale that holds the frame rate, then the converged still) and
//! the page's URL state. The view options, with `gigavox render`'s names and defaults, and the parsers
//! of their values are `gigavox::options`.
//!
//! Nothing here owns a session or a thread: the native viewer renders on a worker thread, the web viewer
//! on its UI loop, and both feed these parts the frames they get back.

pub mod cache_state;
pub mod controller;
pub mod files;
pub mod histogram;
pub mod hud;
pub mod lens;
pub mod lighting;
pub mod navigation;
pub mod pointer;
pub mod refine;
pub mod tf_editor;
pub mod url_state;
pub mod volume_image;
