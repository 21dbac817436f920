//! The store's reads in a browser: `fetch` with an HTTP `Range` header, resolved from the event loop
//! (nothing waits for it). A server that ignores the range and sends the whole file (status 200) still
//! gives the right bytes: the range is cut here.

use gigavox_store::remote::{ByteRange, Fetch, FetchDone, FetchResult};
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

/// Reads keys below `base`, a store's URL.
#[derive(Debug)]
pub struct HttpFetch {
    base: String,
}

impl HttpFetch {
    pub fn new(base: &str) -> Self {
        Self {
            base: base.trim_end_matches('/').to_owned(),
        }
    }
}

impl Fetch for HttpFetch {
    fn fetch(&self, key: &str, range: ByteRange, done: FetchDone) {
        let url = format!("{}/{key}", self.base);
        wasm_bindgen_futures::spawn_local(async move { done(get(&url, range).await) });
    }
}

fn js_error(what: &str, e: wasm_bindgen::JsValue) -> String {
    format!(
        "{what}: {}",
        e.as_string().unwrap_or_else(|| format!("{e:?}"))
    )
}

async fn get(url: &str, range: ByteRange) -> FetchResult {
    let window = web_sys::window().ok_or("no window")?;
    let init = web_sys::RequestInit::new();
    init.set_method("GET");
    let headers = web_sys::Headers::new().map_err(|e| js_error("headers", e))?;
    if let Some(value) = range.header() {
        headers
            .set("Range", &value)
            .map_err(|e| js_error("headers", e))?;
    }
    init.set_headers(&headers);
    let request =
        web_sys::Request::new_with_str_and_init(url, &init).map_err(|e| js_error(url, e))?;
    let response: web_sys::Response = JsFuture::from(window.fetch_with_request(&request))
        .await
        .map_err(|e| js_error(url, e))?
        .dyn_into()
        .map_err(|e| js_error(url, e))?;
    let status = response.status();
    if status == 404 {
        return Ok(None);
    }
    if status != 200 && status != 206 {
        return Err(format!("{url}: HTTP {status}"));
    }
    let buffer = JsFuture::from(response.array_buffer().map_err(|e| js_error(url, e))?)
        .await
        .map_err(|e| js_error(url, e))?;
    let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
    if status == 206 || range == ByteRange::All {
        return Ok(Some(bytes));
    }
    let len = bytes.len() as u64;
    let (a, b) = match range {
        ByteRange::All => (0, len),
        ByteRange::Span { offset, len: n } => (offset.min(len), (offset + n).min(len)),
        ByteRange::Suffix(n) => (len - n.min(len), len),
    };
    Ok(Some(bytes[a as usize..b as usize].to_vec()))
}
