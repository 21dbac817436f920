//! What the web viewer's test and benchmark share: headless Chromium driven in real time through the
//! DevTools protocol (a WebGPU canvas shows in no screenshot, and virtual time never resolves
//! `mapAsync`), `gigavox serve` and `gigavox render` as child processes, and a proxy that counts (and,
//! for the test, fails or delays) what the server sends.
//!
//! Needs `chromium` and the built viewer (`web/build.sh`; found in `GIGAVOX_WEB_DIR`, else `target/web`
//! beside the binary). Without either the test skips with a note, unless `GIGAVOX_REQUIRE_CHROMIUM=1`
//! (CI).

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Instant;

use base64::Engine;
use serde_json::{Value, json};
use tungstenite::{Message, WebSocket};

/// `gigavox ARGS`, which must succeed.
pub fn gigavox(args: &[&str]) -> Output {
    let run = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "gigavox {args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    run
}

/// The port of a `http://127.0.0.1:PORT/...` URL.
pub fn port_of(url: &str) -> u16 {
    url.trim_start_matches("http://127.0.0.1:")
        .split('/')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("a local URL, got {url:?}"))
}

pub fn required() -> bool {
    std::env::var("GIGAVOX_REQUIRE_CHROMIUM").is_ok_and(|v| v == "1")
}

/// Skips (or, when required, fails) with `why`.
pub fn unavailable(why: &str) {
    assert!(!required(), "GIGAVOX_REQUIRE_CHROMIUM=1 but {why}");
    eprintln!(
        "skipping the web viewer test: {why} (GIGAVOX_REQUIRE_CHROMIUM=1 makes this a failure)"
    );
}

pub fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|name| {
            std::env::split_paths(&std::env::var_os("PATH")?)
                .map(|dir| dir.join(name))
                .find(|p| p.is_file())
        })
}

pub fn web_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("GIGAVOX_WEB_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => Path::new(env!("CARGO_BIN_EXE_gigavox"))
            .parent()?
            .join("../web"),
    };
    dir.join("gigavox_web_bg.wasm").is_file().then_some(dir)
}

/// Chromium and the built viewer; without either, skips (or fails when required) and gives `None`.
pub fn prerequisites() -> Option<(PathBuf, PathBuf)> {
    let Some(chromium) = chromium() else {
        unavailable("chromium is not installed");
        return None;
    };
    let Some(web) = web_dir() else {
        unavailable("the web viewer is not built (web/build.sh)");
        return None;
    };
    Some((chromium, web))
}

/// A child process killed when dropped.
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `gigavox serve --web DIR [STORE…]` on a free port, and the first URL it prints (the first store's,
/// else the viewer's).
pub fn serve(web: &Path, stores: &[&Path]) -> (Killed, String) {
    let mut args = vec![std::ffi::OsStr::new("--web"), web.as_os_str()];
    args.extend(stores.iter().map(|s| s.as_os_str()));
    serve_in(None, &args, Stdio::null())
}

/// `gigavox serve ARGS --port 0` (in `dir`, if given), and the first line it prints, trimmed: a URL.
pub fn serve_in(dir: Option<&Path>, args: &[&std::ffi::OsStr], stderr: Stdio) -> (Killed, String) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_gigavox"));
    command.arg("serve").args(args).args(["--port", "0"]);
    if let Some(dir) = dir {
        command.current_dir(dir);
    }
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("http://"), "a URL on stdout, got {line:?}");
    (Killed(child), line.trim().to_string())
}

/// A DevTools session on one page (the flattened protocol: commands carry the page's session id).
pub struct DevTools {
    socket: WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
    session: String,
    next_id: u64,
    /// The page's console and log messages so far (WebGPU's validation errors among them), for
    /// failure messages.
    console: Vec<String>,
}

impl DevTools {
    /// Headless Chromium with WebGPU, and a session on a new page at `url`.
    pub fn open(chromium: &Path, profile: &Path, url: &str) -> (Killed, Self) {
        let mut child = Command::new(chromium)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--enable-unsafe-webgpu",
                "--enable-features=Vulkan",
                "--remote-debugging-port=0",
                "--no-first-run",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stderr = BufReader::new(child.stderr.take().unwrap());
        let mut endpoint = None;
        let mut line = String::new();
        while endpoint.is_none() && stderr.read_line(&mut line).unwrap_or(0) > 0 {
            endpoint = line
                .split_once("DevTools listening on ")
                .map(|(_, ws)| ws.trim().to_string());
            line.clear();
        }
        // Keep reading Chromium's stderr so that it never blocks on a full pipe.
        std::thread::spawn(move || {
            let _ = std::io::copy(&mut stderr.into_inner(), &mut std::io::sink());
        });
        let child = Killed(child);
        let endpoint = endpoint.expect("Chromium prints its DevTools endpoint");
        let (socket, _) = tungstenite::connect(endpoint.as_str()).unwrap();
        let mut tools = Self {
            socket,
            session: String::new(),
            next_id: 0,
            console: Vec::new(),
        };
        let target = tools.call(None, "Target.createTarget", json!({ "url": url }));
        let target_id = target["targetId"].as_str().unwrap().to_string();
        let attached = tools.call(
            None,
            "Target.attachToTarget",
            json!({ "targetId": target_id, "flatten": true }),
        );
        tools.session = attached["sessionId"].as_str().unwrap().to_string();
        let session = tools.session.clone();
        tools.call(Some(&session), "Runtime.enable", json!({}));
        tools.call(Some(&session), "Log.enable", json!({}));
        (child, tools)
    }

    /// Sends `method` and waits for its answer (events in between are skipped).
    pub fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.try_call(session, method, params)
            .unwrap_or_else(|e| panic!("{method}: {e}"))
    }

    fn try_call(
        &mut self,
        session: Option<&str>,
        method: &str,
        params: Value,
    ) -> Result<Value, String> {
        self.next_id += 1;
        let id = self.next_id;
        let mut message = json!({ "id": id, "method": method, "params": params });
        if let Some(session) = session {
            message["sessionId"] = json!(session);
        }
        self.socket
            .send(Message::text(message.to_string()))
            .unwrap();
        loop {
            let Message::Text(text) = self.socket.read().unwrap() else {
                continue;
            };
            let reply: Value = serde_json::from_str(&text).unwrap();
            match reply["method"].as_str() {
                Some("Runtime.consoleAPICalled") => self.console.push(
                    reply["params"]["args"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|a| a["value"].to_string())
                        .collect::<Vec<_>>()
                        .join(" "),
                ),
                Some("Log.entryAdded") => {
                    self.console
                        .push(reply["params"]["entry"]["text"].to_string());
                }
                Some("Runtime.exceptionThrown") => self
                    .console
                    .push(reply["params"]["exceptionDetails"].to_string()),
                _ => {}
            }
            if reply["id"] == json!(id) {
                return match reply.get("error") {
                    Some(e) => Err(e.to_string()),
                    None => Ok(reply["result"].clone()),
                };
            }
        }
    }

    /// Waits for the page at `url` to load (not the about:blank it starts from), then for its
    /// `gigavox.converged()`.
    pub fn converged(&mut self, url: &str) -> Result<Value, String> {
        let origin = url.split('?').next().unwrap();
        let loaded = format!(
            "new Promise(r => {{ const t = () => location.href.startsWith({origin:?}) && \
             document.readyState === 'complete' ? r(true) : setTimeout(t, 50); t(); }})"
        );
        assert_eq!(self.evaluate(&loaded), Ok(json!(true)));
        // The module script defines window.gigavox.converged once it runs (before, window.gigavox is
        // the canvas of that id).
        self.evaluate(
            "new Promise((resolve, reject) => { const t = () => window.gigavox?.converged ? \
             window.gigavox.converged().then(resolve, reject) : setTimeout(t, 50); t(); })",
        )
    }

    /// Evaluates `expression` in the page, awaiting its promise; the value or the exception's text.
    /// While the page is still navigating from about:blank its context goes away: evaluate again.
    pub fn evaluate(&mut self, expression: &str) -> Result<Value, String> {
        let session = self.session.clone();
        let params =
            json!({ "expression": expression, "awaitPromise": true, "returnByValue": true });
        let mut tries = 0;
        let result = loop {
            match self.try_call(Some(&session), "Runtime.evaluate", params.clone()) {
                Ok(result) => break result,
                Err(e) if e.contains("context") && tries < 100 => {
                    tries += 1;
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                Err(e) => panic!("Runtime.evaluate: {e}"),
            }
        };
        match result.get("exceptionDetails") {
            Some(e) => Err(e.to_string()),
            None => Ok(result["result"]["value"].clone()),
        }
    }
}

/// Premultiplied RGBA8 (the agreement bound is on premultiplied colour).
pub fn premultiplied(png: &[u8]) -> (u32, u32, Vec<[f32; 4]>) {
    let image = image::load_from_memory(png).unwrap().to_rgba8();
    let (w, h) = image.dimensions();
    let pixels = image
        .pixels()
        .map(|p| {
            let a = p[3] as f32 / 255.0;
            [
                p[0] as f32 / 255.0 * a,
                p[1] as f32 / 255.0 * a,
                p[2] as f32 / 255.0 * a,
                a,
            ]
        })
        .collect();
    (w, h, pixels)
}

/// Opens `url` in headless Chromium (profile folder `profile`), waits for the page's `converged()`,
/// and returns the browser, the page's `snapshot()` PNG and the seconds it took.
pub fn converged_snapshot(
    chromium: &Path,
    profile: &Path,
    url: &str,
) -> ((Killed, DevTools), Vec<u8>, f64) {
    let (browser, mut page) = DevTools::open(chromium, profile, url);
    let start = Instant::now();
    let converged = page.converged(url);
    assert_eq!(
        converged,
        Ok(json!(true)),
        "{url}; the page's console:\n{}",
        page.console.join("\n")
    );
    let seconds = start.elapsed().as_secs_f64();
    let data_url = page.evaluate("window.gigavox.snapshot()").unwrap();
    let b64 = data_url
        .as_str()
        .and_then(|u| u.strip_prefix("data:image/png;base64,"))
        .unwrap_or_else(|| panic!("a PNG data URL, got {data_url}"));
    let png = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .unwrap();
    ((browser, page), png, seconds)
}

/// `gigavox render ARGS --size SIZE --spp 1 --backend cpu -o OUT`'s PNG; it must show the volume.
pub fn cpu_render(args: &[&str], size: &str, out: &Path) -> Vec<u8> {
    let png = render_cpu(args, size, out);
    let (_, _, pixels) = premultiplied(&png);
    let visible = pixels.iter().filter(|p| p[3] > 0.05).count();
    assert!(
        visible * 10 > pixels.len(),
        "{args:?}: the view shows the volume"
    );
    png
}

/// `gigavox render ARGS --size SIZE --spp 1 --backend cpu -o OUT`'s PNG.
pub fn render_cpu(args: &[&str], size: &str, out: &Path) -> Vec<u8> {
    let out_arg = out.to_str().expect("a UTF-8 path");
    let mut all = vec!["render"];
    all.extend_from_slice(args);
    all.extend_from_slice(&[
        "--size",
        size,
        "--spp",
        "1",
        "--backend",
        "cpu",
        "-o",
        out_arg,
    ]);
    gigavox(&all);
    std::fs::read(out).unwrap()
}

/// One request through the [`Proxy`]: path, `Range` header, status answered, body bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Logged {
    pub path: String,
    pub range: Option<String>,
    pub status: u16,
    pub bytes: usize,
}

/// A proxy in front of `gigavox serve` that logs every request (the server-side count of what the page
/// read) and, like a flaky network, fails every `fail_every`-th store read with 503 if it is that
/// read's first try, and delays the others by up to `delay_ms`. One connection per request (it answers
/// `Connection: close`).
///
/// Only first tries fail, so every read succeeds when tried again: the reader gives a brick up after a
/// few failed tries of one chunk (the store tests check that), and failing every n-th request whatever
/// it is would, now and then, fail one chunk's every retry and make the converged image wrong by chance.
pub struct Proxy {
    pub port: u16,
    log: std::sync::Arc<std::sync::Mutex<Vec<Logged>>>,
}

impl Proxy {
    pub fn start(
        upstream: u16,
        store_prefix: &'static str,
        fail_every: usize,
        delay_ms: u64,
    ) -> Self {
        use std::io::{Read, Write};
        use std::sync::atomic::{AtomicUsize, Ordering};
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let count = std::sync::Arc::new(AtomicUsize::new(0));
        let tried = std::sync::Arc::new(std::sync::Mutex::new(std::collections::HashSet::new()));
        let shared = log.clone();
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                let (log, count, tried) = (shared.clone(), count.clone(), tried.clone());
                std::thread::spawn(move || {
                    let mut reader = BufReader::new(client.try_clone().unwrap());
                    let mut head = Vec::new();
                    let mut line = String::new();
                    while reader.read_line(&mut line).unwrap_or(0) > 0 && line != "\r\n" {
                        head.push(line.trim_end().to_string());
                        line.clear();
                    }
                    let Some(request) = head.first() else { return };
                    let path = request.split(' ').nth(1).unwrap_or("").to_string();
                    let range = head.iter().find_map(|h| {
                        let (k, v) = h.split_once(':')?;
                        k.eq_ignore_ascii_case("range")
                            .then(|| v.trim().to_string())
                    });
                    let mut client = client;
                    let store_read = path.starts_with(store_prefix);
                    if store_read {
                        let first_try = tried.lock().unwrap().insert((path.clone(), range.clone()));
                        let n = count.fetch_add(1, Ordering::SeqCst);
                        if first_try && n % fail_every == fail_every - 1 {
                            let _ = client.write_all(
                                b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\n\
                                  Connection: close\r\n\r\n",
                            );
                            log.lock().unwrap().push(Logged {
                                path,
                                range,
                                status: 503,
                                bytes: 0,
                            });
                            return;
                        }
                        // 0..delay_ms, varied by request.
                        let delay = (n as u64 * 7919) % (delay_ms + 1);
                        std::thread::sleep(std::time::Duration::from_millis(delay));
                    }
                    let mut upstream = TcpStream::connect(("127.0.0.1", upstream)).unwrap();
                    let mut forwarded = String::new();
                    for h in &head {
                        if !h.to_ascii_lowercase().starts_with("connection:") {
                            forwarded.push_str(h);
                            forwarded.push_str("\r\n");
                        }
                    }
                    forwarded.push_str("Connection: close\r\n\r\n");
                    upstream.write_all(forwarded.as_bytes()).unwrap();
                    let mut response = Vec::new();
                    let _ = upstream.read_to_end(&mut response);
                    let _ = client.write_all(&response);
                    let end = response
                        .windows(4)
                        .position(|w| w == b"\r\n\r\n")
                        .map_or(0, |p| p + 4);
                    let status = String::from_utf8_lossy(&response[..end.min(response.len())])
                        .split(' ')
                        .nth(1)
                        .and_then(|s| s.parse().ok())
                        .unwrap_or(0);
                    log.lock().unwrap().push(Logged {
                        path,
                        range,
                        status,
                        bytes: response.len() - end,
                    });
                });
            }
        });
        Self { port, log }
    }

    pub fn log(&self) -> Vec<Logged> {
        self.log.lock().unwrap().clone()
    }
}
