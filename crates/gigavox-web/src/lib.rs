//! # gigavox-web
//!
//! gigavox's viewer in a browser tab: the same egui panels and rules as `gigavox view`
//! ([`gigavox_viewer`]), eframe's web runner, wgpu's WebGPU backend and gigavox's GPU backend — the same
//! WGSL ray caster and cache manager — driven from the UI loop without ever waiting ([`driver`]): a
//! frame is submitted, the loop goes on, and its image and feedback are collected once the GPU's
//! mappings are done. No threads (the CPU backend stays native). Stores stream over HTTP with range
//! requests ([`gigavox_store::remote::RemoteStore`]), as the rays ask for their bricks.
//!
//! Build with `web/build.sh` (a static folder: index.html, the .wasm and its JS glue); `gigavox serve`
//! serves it. The page's URL holds the view ([`gigavox_viewer::url_state`]); `window.gigavox.converged()`
//! and `window.gigavox.snapshot()` are the page API ([`page`]).
//!
//! The app compiles natively too (so the workspace's clippy and tests cover it); only the browser
//! entry is wasm32-only.

pub mod app;
pub mod driver;
#[cfg(target_arch = "wasm32")]
mod fetch;
pub mod page;
#[cfg(target_arch = "wasm32")]
mod web;
