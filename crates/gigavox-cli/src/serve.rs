//! `gigavox serve`: the web viewer, and stores made by `gigavox convert` over HTTP for `gigavox render`
//! and `gigavox view` on other machines (`gigavox view http://HOST:PORT/NAME`): bricks stream as the rays
//! ask for them.
//!
//! Each store is served read-only at `/NAME/…`, NAME being its folder's name, with what a Zarr reader
//! over HTTP needs: byte ranges (`Range`, `206 Partial Content`, `416` for a range past the end), content
//! types by extension, `HEAD`, and CORS so that a viewer on another origin may read it. `/stores` lists
//! the stores.
//!
//! The web viewer (the folder `web/build.sh` writes: [`WEB_FILES`]) is served at `/`: the folder given
//! with `--web`, else the first of `web/` next to the binary and `../web/` from it (where `web/build.sh`
//! puts it by default: `target/web` beside `target/release/gigavox`). Without one, `/` lists the stores
//! and a one-line note says how to build it. Only the files of [`WEB_FILES`] are served from it.
//!
//! What can be read is exactly the files inside the served folders: a request's path is decoded, any
//! `.`, `..` or empty segment and any backslash or NUL is refused, and the file it names is resolved
//! through every symlink and must still lie inside its store's folder (so no link leads out). Refusals
//! answer `404`, as a file that is not there does, so nothing is learnt about what lies outside.
//! Listening is local (127.0.0.1) unless `--bind` says otherwise.

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use axum::body::{Body, HttpBody};
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use clap::Args;
use tower::ServiceExt;
use tower_http::cors::{Any, CorsLayer};
use tower_http::services::ServeFile;

use crate::error::user;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// OME-Zarr stores made by `gigavox convert` (folders). Each is served at /NAME/, NAME being the
    /// folder's name, and opens with `gigavox render|view http://ADDR:PORT/NAME`. None: only the web
    /// viewer (its built-in scenes).
    #[arg(value_name = "STORE")]
    pub stores: Vec<PathBuf>,
    /// The web viewer's folder (what `web/build.sh` writes), served at /. Default: web/ next to the
    /// binary, else ../web/ from it (web/build.sh's default output, target/web).
    #[arg(long, value_name = "DIR")]
    pub web: Option<PathBuf>,
    /// Port to listen on; 0 picks a free one (the URLs printed say which).
    #[arg(long, default_value_t = 8000)]
    pub port: u16,
    /// Address to listen on. The default, 127.0.0.1, serves this machine only; any other address (for
    /// example 0.0.0.0, every interface) lets whoever reaches it read the stores.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// Print a line per request on stderr (method, path, status, bytes sent): to watch which bricks the
    /// rays of a remote viewer fetch.
    #[arg(long)]
    pub log: bool,
}

/// A served store: its name in URLs and its folder, symlinks resolved.
#[derive(Debug, Clone)]
struct Served {
    name: String,
    root: PathBuf,
}

#[derive(Debug)]
struct Stores {
    served: Vec<Served>,
    /// The web viewer's folder, if there is one.
    web: Option<PathBuf>,
    /// Why there is none, said once the server listens (bad input before that gets one line only).
    no_web_note: Option<String>,
    log: bool,
}

/// The files of the web viewer's folder (`web/build.sh`'s output), each served at `/FILE`; `/` is the
/// first.
pub const WEB_FILES: &[&str] = &["index.html", "gigavox_web.js", "gigavox_web_bg.wasm"];

pub fn run(a: ServeArgs) -> anyhow::Result<()> {
    let served = check_stores(&a.stores)?;
    let (web, no_web_note) = find_web(a.web.as_deref(), !a.stores.is_empty())?;
    let stores = Arc::new(Stores {
        served,
        web,
        no_web_note,
        log: a.log,
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the HTTP server's runtime")?;
    runtime.block_on(serve(stores, SocketAddr::new(a.bind, a.port)))
}

/// The web viewer's folder: `explicit` (an error if it lacks a file of [`WEB_FILES`]), else the first
/// folder beside the binary that has them all (`None` and a one-line note for stderr when none does).
/// Without stores to serve, no viewer is an error.
fn find_web(
    explicit: Option<&Path>,
    serving_stores: bool,
) -> anyhow::Result<(Option<PathBuf>, Option<String>)> {
    let complete = |dir: &Path| WEB_FILES.iter().all(|f| dir.join(f).is_file());
    if let Some(dir) = explicit {
        if let Some(missing) = WEB_FILES.iter().find(|f| !dir.join(f).is_file()) {
            return Err(user(format!(
                "--web {}: no {missing} in it; web/build.sh writes the viewer's folder",
                dir.display()
            )));
        }
        return Ok((Some(dir.to_path_buf()), None));
    }
    let exe = std::env::current_exe().context("cannot find the gigavox binary's folder")?;
    let beside = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    let candidates = [beside.join("web"), beside.join("../web")];
    match candidates.iter().find(|d| complete(d)) {
        Some(dir) => Ok((
            Some(dir.canonicalize().unwrap_or_else(|_| dir.clone())),
            None,
        )),
        None => {
            if !serving_stores {
                return Err(user(format!(
                    "nothing to serve: no stores given and no web viewer in {} or {} (build it \
                     with web/build.sh, or pass --web DIR)",
                    candidates[0].display(),
                    candidates[1].display()
                )));
            }
            let note = format!(
                "gigavox: no web viewer in {} or {}: serving the stores only (build it with \
                 web/build.sh, or pass --web DIR)",
                candidates[0].display(),
                candidates[1].display()
            );
            Ok((None, Some(note)))
        }
    }
}

/// Every source must be a gigavox store folder, with a name no other source has.
fn check_stores(paths: &[PathBuf]) -> anyhow::Result<Vec<Served>> {
    let mut served: Vec<Served> = Vec::new();
    for path in paths {
        if !path.join("zarr.json").is_file() {
            return Err(user(format!(
                "{}: not an OME-Zarr store (no zarr.json in it); `gigavox convert` makes one",
                path.display()
            )));
        }
        let root = path
            .canonicalize()
            .with_context(|| format!("cannot resolve {}", path.display()))?;
        let name = root
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| safe_segment(n))
            .ok_or_else(|| {
                user(format!(
                    "{}: the folder's name cannot be a URL",
                    path.display()
                ))
            })?
            .to_string();
        if served.iter().any(|s| s.name == name) {
            return Err(user(format!(
                "two stores are named {name:?}: each is served at /NAME/, so names must differ"
            )));
        }
        let location = path
            .to_str()
            .ok_or_else(|| user(format!("{}: the path is not UTF-8", path.display())))?;
        gigavox_store::StoreProducer::open(location)?;
        served.push(Served { name, root });
    }
    Ok(served)
}

async fn serve(stores: Arc<Stores>, address: SocketAddr) -> anyhow::Result<()> {
    let listener = tokio::net::TcpListener::bind(address)
        .await
        .map_err(|e| user(format!("cannot listen on {address}: {e}")))?;
    let local = listener.local_addr()?;
    if let Some(note) = &stores.no_web_note {
        eprintln!("{note}");
    }
    // Store URLs first (scripts read the first line), then the viewer's, in one write; a reader that
    // stops after the first line (closing the pipe) must not stop the server, so errors are ignored.
    let mut urls: String = stores
        .served
        .iter()
        .map(|s| format!("http://{local}/{}\n", s.name))
        .collect();
    if stores.web.is_some() {
        urls += &format!("http://{local}/\n");
    }
    {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        let _ = out.write_all(urls.as_bytes()).and_then(|()| out.flush());
    }
    eprintln!(
        "gigavox: serving {} store(s) on http://{local}/ (open one with `gigavox view URL`){}; Ctrl-C stops",
        stores.served.len(),
        match (&stores.web, stores.served.first()) {
            (Some(_), Some(first)) => format!(
                "; the web viewer: open http://{local}/?source=/{} in a browser with WebGPU \
                 (the stores are listed at http://{local}/stores)",
                first.name
            ),
            (Some(_), None) =>
                format!("; the web viewer: open http://{local}/ in a browser with WebGPU"),
            (None, _) => String::new(),
        }
    );
    if !address.ip().is_loopback() {
        eprintln!(
            "gigavox: note: listening on {address}: anyone who reaches it can read these stores"
        );
    }
    let cors = CorsLayer::new()
        .allow_origin(Any)
        .allow_methods([Method::GET, Method::HEAD])
        .allow_headers([header::RANGE])
        .expose_headers([
            header::CONTENT_RANGE,
            header::CONTENT_LENGTH,
            header::ACCEPT_RANGES,
        ]);
    let app = axum::Router::new()
        .fallback(answer)
        .with_state(stores)
        .layer(cors);
    axum::serve(listener, app)
        .with_graceful_shutdown(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await
        .context("the HTTP server failed")
}

async fn answer(State(stores): State<Arc<Stores>>, request: Request) -> Response {
    if request.method() != Method::GET && request.method() != Method::HEAD {
        return (StatusCode::METHOD_NOT_ALLOWED, "read-only: GET and HEAD\n").into_response();
    }
    let path = request.uri().path().to_string();
    let method = request.method().clone();
    let web_file = stores.web.as_ref().and_then(|dir| {
        let name = if path == "/" {
            WEB_FILES[0]
        } else {
            path.strip_prefix('/')?
        };
        WEB_FILES.contains(&name).then(|| dir.join(name))
    });
    let response = if let Some(file) = web_file {
        match ServeFile::new(file).oneshot(request).await {
            Ok(response) => response.map(Body::new),
            Err(never) => match never {},
        }
    } else if path == "/" || path == "/stores" {
        index(&stores)
    } else {
        match stores.resolve(&path) {
            Some(file) => match ServeFile::new(file).oneshot(request).await {
                Ok(response) => response.map(Body::new),
                Err(never) => match never {},
            },
            None => (StatusCode::NOT_FOUND, "not found\n").into_response(),
        }
    };
    if stores.log {
        // Bytes of body sent: none for HEAD, else the Content-Length (a file's) or the body's exact size.
        let length = response
            .headers()
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
        let bytes = if method == Method::HEAD {
            Some(0)
        } else {
            length.or(response.body().size_hint().exact())
        };
        let bytes = bytes.map_or("-".to_string(), |n| n.to_string());
        eprintln!("{method} {path} {} {bytes}", response.status().as_u16());
    }
    response
}

fn index(stores: &Stores) -> Response {
    let mut html = String::from(
        "<!doctype html><meta charset=utf-8><title>gigavox serve</title>\
         <h1>gigavox stores</h1><ul>",
    );
    for s in &stores.served {
        let name = html_escape(&s.name);
        let open = if stores.web.is_some() {
            format!(" (<a href=\"/?source=/{name}\">open in the web viewer</a>)")
        } else {
            String::new()
        };
        html += &format!(
            "<li><a href=\"{name}/zarr.json\">{name}</a>{open}: <code>gigavox view http://HOST/{name}</code></li>"
        );
    }
    html += "</ul>";
    let mut response = html.into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    response
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A path segment that names a file or folder below its parent and nothing else.
fn safe_segment(s: &str) -> bool {
    !s.is_empty() && s != "." && s != ".." && !s.contains(['/', '\\', '\0'])
}

impl Stores {
    /// The file `url_path` names inside a served store, or `None` (see the module docs).
    fn resolve(&self, url_path: &str) -> Option<PathBuf> {
        let mut segments = Vec::new();
        for raw in url_path.strip_prefix('/')?.split('/') {
            let segment = percent_encoding::percent_decode_str(raw)
                .decode_utf8()
                .ok()?;
            if !safe_segment(&segment) {
                return None;
            }
            segments.push(segment.into_owned());
        }
        let (name, rest) = segments.split_first()?;
        let store = self.served.iter().find(|s| &s.name == name)?;
        let mut path = store.root.clone();
        path.extend(rest);
        inside(&store.root, &path)
    }
}

/// `path`, symlinks resolved, if it is a file inside `root` (itself resolved).
fn inside(root: &Path, path: &Path) -> Option<PathBuf> {
    let real = path.canonicalize().ok()?;
    (real.starts_with(root) && real.is_file()).then_some(real)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_files_inside_a_store_resolve() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("s.zarr");
        std::fs::create_dir_all(root.join("c/0")).unwrap();
        std::fs::write(root.join("zarr.json"), "{}").unwrap();
        std::fs::write(root.join("c/0/1"), "chunk").unwrap();
        std::fs::write(dir.path().join("secret"), "secret").unwrap();
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(dir.path().join("secret"), root.join("link")).unwrap();
            std::os::unix::fs::symlink(dir.path(), root.join("up")).unwrap();
        }
        let stores = Stores {
            served: vec![Served {
                name: "s.zarr".into(),
                root: root.canonicalize().unwrap(),
            }],
            web: None,
            no_web_note: None,
            log: false,
        };
        assert!(stores.resolve("/s.zarr/zarr.json").is_some());
        assert!(stores.resolve("/s.zarr/c/0/1").is_some());
        assert!(
            stores.resolve("/s.zarr/c%2F0/1").is_none(),
            "an encoded slash"
        );
        for escape in [
            "/s.zarr/../secret",
            "/s.zarr/%2e%2e/secret",
            "/s.zarr/..%2Fsecret",
            "/s.zarr/c/../../secret",
            "/s.zarr/link",
            "/s.zarr/up/secret",
            "/s.zarr//secret",
            "/s.zarr/c\\..\\..\\secret",
            "/s.zarr/c",
            "/other/zarr.json",
            "/s.zarr",
            "secret",
        ] {
            assert_eq!(stores.resolve(escape), None, "{escape}");
        }
    }
}
