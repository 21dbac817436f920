//! The browser entry: `start(canvas_id)` reads the view from the page's URL ([`UrlState`]), opens the
//! source (a built-in scene, or a store over HTTP: its metadata, statistics and root brick), opens a
//! WebGPU device with the limits and features the GPU backend asks for ([`GpuDevice::open_async`]:
//! nothing here blocks), and runs [`WebApp`] with them in eframe's web runner.
//! The page API's functions are exported for web/index.html's `window.gigavox`.

use gigavox_gpu::GpuDevice;
use gigavox_viewer::url_state::UrlState;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use std::sync::Arc;

use gigavox_store::remote::{RemoteOptions, RemoteStore};

use crate::app::{self, Source, WebApp};
use crate::fetch::HttpFetch;
use crate::page;

thread_local! {
    static RUNNER: std::cell::RefCell<Option<eframe::WebRunner>> = const { std::cell::RefCell::new(None) };
}

/// Starts the viewer on the canvas with id `canvas_id`. Rejects with a one-line message (a bad URL
/// parameter, no WebGPU adapter, an adapter below the ray caster's limits).
#[wasm_bindgen]
pub async fn start(canvas_id: String) -> Result<(), JsValue> {
    let fail = |message: String| {
        page::fail(message.clone());
        JsValue::from_str(&message)
    };
    // A panic stops eframe's runner (and with it the app and its device): the page API says why.
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        page::fail(format!("panic: {info}"));
        previous(info);
    }));
    let _ = eframe::WebLogger::init(log::LevelFilter::Warn);
    page::start();
    let window = web_sys::window().ok_or_else(|| fail("no window".into()))?;
    let query = window
        .location()
        .search()
        .map_err(|_| fail("cannot read the page's URL".into()))?;
    let mut state = UrlState::parse(&query).map_err(fail)?;
    if state.source.starts_with('/') {
        // A store on the page's server: its absolute URL, so that a copied link or `gigavox render`
        // command names it from anywhere.
        let origin = window
            .location()
            .origin()
            .map_err(|_| fail("cannot read the page's origin".into()))?;
        state.source = format!("{origin}{}", state.source);
    }
    let source = if app::is_store(&state.source) {
        let fetch = Arc::new(HttpFetch::new(&state.source));
        let store = RemoteStore::open(&state.source, fetch, RemoteOptions::default())
            .await
            .map_err(|e| fail(e.to_string()))?;
        Source::store(store)
    } else {
        Source::scene(&state.source).map_err(fail)?
    };
    let canvas = window
        .document()
        .and_then(|d| d.get_element_by_id(&canvas_id))
        .and_then(|e| e.dyn_into::<web_sys::HtmlCanvasElement>().ok())
        .ok_or_else(|| fail(format!("no canvas #{canvas_id} in the page")))?;
    // The ray caster's device, opened before the UI (asynchronously: nothing here blocks), with the
    // limits and features the GPU backend asks for. The page itself is drawn with WebGL2: a headless
    // browser cannot present a WebGPU canvas, and the page's WebGPU devices are lost when it tries.
    let gpu = GpuDevice::open_async(wgpu::Backends::BROWSER_WEBGPU)
        .await
        .map_err(|e| fail(format!("WebGPU: {e}")))?;
    let options = eframe::WebOptions {
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    let runner = eframe::WebRunner::new();
    // The runner lives as long as the page (eframe's own web template keeps it in a JS-held handle).
    RUNNER.with(|r| *r.borrow_mut() = Some(runner.clone()));
    runner
        .start(
            canvas,
            options,
            Box::new(move |_cc| {
                let app =
                    WebApp::new(&gpu, state, source).inspect_err(|e| page::fail(e.clone()))?;
                Ok(Box::new(app))
            }),
        )
        .await
}

/// Whether the view has converged (the page's `gigavox.converged()` polls it).
#[wasm_bindgen]
pub fn converged() -> bool {
    page::converged()
}

/// Why the viewer stopped, if it did.
#[wasm_bindgen]
pub fn error() -> Option<String> {
    page::error()
}

/// Whether an image has been rendered (before, `snapshot` has nothing to give).
#[wasm_bindgen]
pub fn has_image() -> bool {
    page::has_image()
}

/// Timings and the store's reads as JSON (the page's `gigavox.stats()`).
#[wasm_bindgen]
pub fn stats() -> String {
    page::stats_json()
}

/// The volume view as a PNG data URL (the page's `gigavox.snapshot()`).
#[wasm_bindgen]
pub fn snapshot() -> Result<String, JsValue> {
    page::snapshot_data_url().map_err(|e| JsValue::from_str(&e))
}
