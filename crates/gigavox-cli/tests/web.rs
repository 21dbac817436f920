//! The web viewer in headless Chromium: `gigavox serve --web DIR` serves the page; Chromium (WebGPU on
//! SwiftShader here) opens it with a view in the URL, driven in real time through the DevTools protocol
//! (a WebGPU canvas shows in no screenshot, and virtual time never resolves `mapAsync`): the page's
//! `gigavox.converged()` resolves, and `gigavox.snapshot()` — the view read back from the GPU — equals
//! `gigavox render --backend cpu` of the same view within the CPU–GPU agreement bound.
//!
//! Needs `chromium` and the built viewer (`web/build.sh`; found in `GIGAVOX_WEB_DIR`, else `target/web`
//! beside the binary). Without either it skips with a note, unless `GIGAVOX_REQUIRE_CHROMIUM=1` (CI).

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use base64::Engine;
use serde_json::{Value, json};
use tungstenite::{Message, WebSocket};

fn required() -> bool {
    std::env::var("GIGAVOX_REQUIRE_CHROMIUM").is_ok_and(|v| v == "1")
}

/// Skips (or, when required, fails) with `why`.
fn unavailable(why: &str) {
    assert!(!required(), "GIGAVOX_REQUIRE_CHROMIUM=1 but {why}");
    eprintln!(
        "skipping the web viewer test: {why} (GIGAVOX_REQUIRE_CHROMIUM=1 makes this a failure)"
    );
}

fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|name| {
            std::env::split_paths(&std::env::var_os("PATH")?)
                .map(|dir| dir.join(name))
                .find(|p| p.is_file())
        })
}

fn web_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("GIGAVOX_WEB_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => Path::new(env!("CARGO_BIN_EXE_gigavox"))
            .parent()?
            .join("../web"),
    };
    dir.join("gigavox_web_bg.wasm").is_file().then_some(dir)
}

/// Chromium and the built viewer; without either, skips (or fails when required) and gives `None`.
fn prerequisites() -> Option<(PathBuf, PathBuf)> {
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
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `gigavox serve --web DIR [STORE…]` on a free port, and the first URL it prints (the first store's,
/// else the viewer's).
fn serve(web: &Path, stores: &[&Path]) -> (Killed, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .args(["serve", "--port", "0", "--web"])
        .arg(web)
        .args(stores)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(
        line.starts_with("http://"),
        "the viewer's URL, got {line:?}"
    );
    (Killed(child), line.trim().to_string())
}

/// A DevTools session on one page (the flattened protocol: commands carry the page's session id).
struct DevTools {
    socket: WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
    session: String,
    next_id: u64,
    /// The page's console and log messages so far (WebGPU's validation errors among them), for
    /// failure messages.
    console: Vec<String>,
}

impl DevTools {
    /// Headless Chromium with WebGPU, and a session on a new page at `url`.
    fn open(chromium: &Path, profile: &Path, url: &str) -> (Killed, Self) {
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
    fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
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
    fn converged(&mut self, url: &str) -> Result<Value, String> {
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
    fn evaluate(&mut self, expression: &str) -> Result<Value, String> {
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
fn premultiplied(png: &[u8]) -> (u32, u32, Vec<[f32; 4]>) {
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

/// crates/gigavox-gpu/tests/agreement.rs's bound — 99% of pixels within 2/255 in every premultiplied
/// channel, none beyond 8/255 — each widened by 1/255 for the two 8-bit roundings of PNG files.
fn agree(cpu: &[u8], web: &[u8]) -> Result<f32, String> {
    let (cw, ch, c) = premultiplied(cpu);
    let (ww, wh, g) = premultiplied(web);
    if (cw, ch) != (ww, wh) {
        return Err(format!("sizes differ: cpu {cw}x{ch}, page {ww}x{wh}"));
    }
    let diffs: Vec<f32> = c
        .iter()
        .zip(&g)
        .map(|(a, b)| (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f32::max))
        .collect();
    let close = diffs.iter().filter(|&&d| d <= 3.0 / 255.0).count();
    let worst = diffs.iter().copied().fold(0.0, f32::max);
    if close * 100 >= diffs.len() * 99 && worst <= 9.0 / 255.0 {
        Ok(worst * 255.0)
    } else {
        Err(format!(
            "{close}/{} pixels within 3/255, worst {:.1}/255",
            diffs.len(),
            worst * 255.0
        ))
    }
}

#[test]
fn the_page_converges_to_the_cpu_render_of_the_view_in_its_url() {
    let Some((chromium, web)) = prerequisites() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (_server, base) = serve(&web, &[]);
    // The default sponge view at a quarter of the pixel's cone, so the still streams about 180 bricks
    // through a pool of 28 (at the default bias this size needs only the root brick): its rays resume
    // over some 27 passes, and the CPU's default pools give the same image, as stills are exact whatever
    // the pools. And a sphere with the camera, transfer function, window and shading in the URL.
    let views: [(&str, Vec<&str>); 2] = [
        (
            "source=sponge&size=96x64&spp=1&lod-bias=0.25&brick-pool=4MiB&node-pool=1MiB",
            vec!["sponge", "--lod-bias", "0.25"],
        ),
        (
            "source=sphere&size=80x60&spp=1&eye=1.8,1.1,1.6&target=0.5,0.45,0.5&tf=fire&window=0.1,0.9&shading=none",
            vec![
                "sphere",
                "--eye",
                "1.8,1.1,1.6",
                "--target",
                "0.5,0.45,0.5",
                "--tf",
                "fire",
                "--window",
                "0.1,0.9",
                "--shading",
                "none",
            ],
        ),
    ];
    for (i, (query, render_args)) in views.iter().enumerate() {
        let url = format!("{base}?{query}");
        let profile = dir.path().join(format!("profile-{i}"));
        let (_browser, web_png, seconds) = converged_snapshot(&chromium, &profile, &url);
        let size = query
            .split('&')
            .find_map(|p| p.strip_prefix("size="))
            .unwrap();
        let cpu_png = cpu_render(render_args, size, &dir.path().join(format!("cpu-{i}.png")));
        expect_agreement(&url, &cpu_png, &web_png, seconds);
    }
}

/// Opens `url` in headless Chromium (profile folder `profile`), waits for the page's `converged()`,
/// and returns the browser, the page's `snapshot()` PNG and the seconds it took.
fn converged_snapshot(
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
fn cpu_render(args: &[&str], size: &str, out: &Path) -> Vec<u8> {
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
fn render_cpu(args: &[&str], size: &str, out: &Path) -> Vec<u8> {
    let run = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .arg("render")
        .args(args)
        .args(["--size", size, "--spp", "1", "--backend", "cpu", "-o"])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    std::fs::read(out).unwrap()
}

/// The page's image agrees with the CPU's; else both images are kept in a folder the failure names.
fn expect_agreement(url: &str, cpu_png: &[u8], web_png: &[u8], seconds: f64) {
    match agree(cpu_png, web_png) {
        Ok(worst) => eprintln!(
            "{url}: converged in the page after {seconds:.1} s; worst channel difference {worst:.1}/255"
        ),
        Err(e) => {
            let keep = tempfile::Builder::new()
                .prefix("gigavox-web-")
                .tempdir()
                .unwrap()
                .keep();
            std::fs::write(keep.join("web.png"), web_png).unwrap();
            std::fs::write(keep.join("cpu.png"), cpu_png).unwrap();
            panic!("{url}: {e} (images in {})", keep.display());
        }
    }
}

/// One request through the [`Proxy`]: path, `Range` header, status answered, body bytes.
#[derive(Debug, Clone, PartialEq)]
struct Logged {
    path: String,
    range: Option<String>,
    status: u16,
    bytes: usize,
}

/// A proxy in front of `gigavox serve` that logs every request (the server-side count of what the page
/// read) and, like a flaky network, makes every `fail_every`-th store read fail with 503 and delays the
/// others by up to `delay_ms`. One connection per request (it answers `Connection: close`).
struct Proxy {
    port: u16,
    log: std::sync::Arc<std::sync::Mutex<Vec<Logged>>>,
}

impl Proxy {
    fn start(upstream: u16, store_prefix: &'static str, fail_every: usize, delay_ms: u64) -> Self {
        use std::io::{Read, Write};
        use std::sync::atomic::{AtomicUsize, Ordering};
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let count = std::sync::Arc::new(AtomicUsize::new(0));
        let shared = log.clone();
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                let (log, count) = (shared.clone(), count.clone());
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
                        let n = count.fetch_add(1, Ordering::SeqCst);
                        if n % fail_every == fail_every - 1 {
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

    fn log(&self) -> Vec<Logged> {
        self.log.lock().unwrap().clone()
    }
}

/// Chunk `[z, y, x]` of a store level.
type ChunkId = (u32, [u64; 3]);

/// The chunk that a logged read of the store at `store` (served under `prefix`, e.g. `/t.zarr/`)
/// brought, found in its shard's index on disk (shards of `per`³ chunks); `None` for reads of
/// metadata, statistics or a shard's index.
fn chunk_read(store: &Path, prefix: &str, per: u64, read: &Logged) -> Option<ChunkId> {
    let key = read.path.strip_prefix(prefix)?;
    let parts: Vec<&str> = key.split('/').collect();
    let [level, "c", z, y, x] = parts.as_slice() else {
        return None;
    };
    let level: u32 = level.parse().ok()?;
    let shard = [z, y, x].map(|v| v.parse::<u64>().unwrap());
    // An index read is a suffix ("bytes=-N") or starts where no chunk does.
    let start: u64 = read
        .range
        .as_deref()?
        .strip_prefix("bytes=")?
        .split('-')
        .next()?
        .parse()
        .ok()?;
    let bytes = std::fs::read(store.join(key)).unwrap();
    let entries = (per * per * per) as usize;
    let index = &bytes[bytes.len() - 16 * entries - 4..];
    let within = (0..entries)
        .find(|&i| u64::from_le_bytes(index[16 * i..16 * i + 8].try_into().unwrap()) == start)?
        as u64;
    let (wz, wy, wx) = (within / (per * per), within / per % per, within % per);
    Some((
        level,
        [
            shard[0] * per + wz,
            shard[1] * per + wy,
            shard[2] * per + wx,
        ],
    ))
}

#[test]
fn a_served_store_streams_into_the_page_as_its_rays_ask_and_survives_a_flaky_network() {
    let Some((chromium, web)) = prerequisites() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // A torus shell of 128³ voxels in bricks of 16³ (chunks of 8 KiB), shards of 2³ chunks: 585 chunks
    // over 4 levels.
    let store = dir.path().join("t.zarr");
    let per = 2;
    let convert = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .args(["convert", "torus"])
        .arg(&store)
        .args(["--dims", "128,128,128", "--brick", "16", "--shard", "2"])
        .output()
        .unwrap();
    assert!(
        convert.status.success(),
        "{}",
        String::from_utf8_lossy(&convert.stderr)
    );
    let (_server, store_url) = serve(&web, &[&store]);
    let upstream: u16 = store_url
        .trim_start_matches("http://127.0.0.1:")
        .split('/')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // A close view of part of the ring: the rays need fine bricks of that part only.
    let view = [
        "--eye",
        "0.75,-0.1,0.62",
        "--target",
        "0.6,0.5,0.5",
        "--fov",
        "30",
    ];
    let size = "96x64";

    // What `gigavox render` reads of the store over HTTP for its converged still: the oracle of what
    // rays ask for (a proxy without faults logs it).
    let oracle = Proxy::start(upstream, "/t.zarr/", usize::MAX, 0);
    let mut args = vec![format!("http://127.0.0.1:{}/t.zarr", oracle.port)];
    args.extend(view.iter().map(|s| s.to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let cpu_png = cpu_render(&args, size, &dir.path().join("cpu.png"));
    let cpu_reads: std::collections::HashSet<ChunkId> = oracle
        .log()
        .iter()
        .filter_map(|r| chunk_read(&store, "/t.zarr/", per, r))
        .collect();

    // The page, through a network where every 5th store read fails and the others take up to 40 ms.
    let flaky = Proxy::start(upstream, "/t.zarr/", 5, 40);
    let query: Vec<String> = view
        .chunks(2)
        .map(|kv| format!("{}={}", &kv[0][2..], kv[1]))
        .collect();
    let url = format!(
        "http://127.0.0.1:{}/?source=/t.zarr&size={size}&spp=1&{}",
        flaky.port,
        query.join("&")
    );
    let (mut browser, web_png, seconds) =
        converged_snapshot(&chromium, &dir.path().join("profile"), &url);
    expect_agreement(&url, &cpu_png, &web_png, seconds);

    let log = flaky.log();
    let failed = log.iter().filter(|r| r.status == 503).count();
    assert!(failed >= 3, "the network did fail ({failed} reads)");
    let ok: Vec<&Logged> = log
        .iter()
        .filter(|r| r.path.starts_with("/t.zarr/") && r.status != 503)
        .collect();
    assert!(
        ok.iter().all(|r| r.status == 200 || r.status == 206),
        "{ok:?}"
    );
    let mut read_count: std::collections::HashMap<ChunkId, usize> = Default::default();
    for r in &ok {
        if let Some(id) = chunk_read(&store, "/t.zarr/", per, r) {
            *read_count.entry(id).or_default() += 1;
        }
    }
    let twice: Vec<_> = read_count.iter().filter(|(_, n)| **n > 1).collect();
    assert!(twice.is_empty(), "chunks read twice: {twice:?}");
    let web_reads: std::collections::HashSet<ChunkId> = read_count.keys().copied().collect();

    // Every chunk the page read is one the CLI's rays read, or lies within one chunk of an ancestor of
    // one (the page's first frames are coarser: a moving view's pixels are larger); and the page read
    // (nearly) all that the CLI read, so the two converged on the same data.
    let depth = 4;
    let mut allowed = std::collections::HashSet::new();
    for &(level, idx) in &cpu_reads {
        for k in 0..depth - level {
            let up = idx.map(|c| (c >> k) as i64);
            for d in 0..27 {
                let near = [d / 9 - 1, d / 3 % 3 - 1, d % 3 - 1];
                if (0..3).all(|a| up[a] + near[a] >= 0) {
                    allowed.insert((level + k, [0, 1, 2].map(|a| (up[a] + near[a]) as u64)));
                }
            }
        }
    }
    let strays: Vec<_> = web_reads.difference(&allowed).collect();
    assert!(
        strays.is_empty(),
        "the page read chunks no ray asked for: {strays:?}"
    );
    let missed = cpu_reads.difference(&web_reads).count();
    assert!(
        missed * 10 <= cpu_reads.len(),
        "the page missed {missed} of the {} chunks the CLI read",
        cpu_reads.len()
    );
    let total = 512 + 64 + 8 + 1;
    assert!(
        web_reads.len() * 2 < total,
        "a part of the volume: {} of {total} chunks read",
        web_reads.len()
    );
    let stats = browser.1.evaluate("window.gigavox.stats()").unwrap();
    let bytes: usize = ok.iter().map(|r| r.bytes).sum();
    eprintln!(
        "{url}: {} chunks read by the page ({} by the CLI), {failed} reads failed and were tried again; \
         {} requests, {bytes} bytes served; page stats {stats}",
        web_reads.len(),
        cpu_reads.len(),
        ok.len(),
    );
    assert_eq!(
        stats["bytes"].as_u64(),
        Some(
            ok.iter()
                .filter(|r| r.path.starts_with("/t.zarr/"))
                .map(|r| r.bytes as u64)
                .sum()
        ),
        "the page counts the bytes the server sent"
    );
}

#[test]
fn a_missing_store_and_a_pool_the_adapter_cannot_hold_are_refused_in_one_line() {
    let Some((chromium, web)) = prerequisites() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (_server, base) = serve(&web, &[]);
    let cases = [
        // 8 GiB of bricks: within SwiftShader's 3D texture edge (2048), but textures of gigabytes.
        (
            "source=sphere&size=32x32&brick-pool=8GiB",
            ["do not fit this adapter", "max_buffer_size"],
        ),
        // A store the server does not have.
        (
            "source=/missing.zarr&size=32x32",
            ["missing.zarr", "has no zarr.json"],
        ),
    ];
    for (i, (query, expected)) in cases.iter().enumerate() {
        let url = format!("{base}?{query}");
        let profile = dir.path().join(format!("profile-{i}"));
        let (_browser, mut page) = DevTools::open(&chromium, &profile, &url);
        let message = page.converged(&url).expect_err("converged() rejects");
        assert!(
            expected.iter().all(|e| message.contains(e)),
            "{url}: {message}"
        );
    }
}

/// The page's benchmark (not a test: `cargo test --release -p gigavox-cli --test web -- --ignored
/// --nocapture bench_the_page`; BENCHMARKS.md has its results). For the sponge and the CT bunny's
/// store, each in a fresh browser (no HTTP cache) `GIGAVOX_WEB_BENCH_RUNS` times (default 3): seconds
/// to the first image and to convergence (the page's clock, from `start`), wall seconds from the
/// navigation to convergence, frames and their mean ray time, requests and bytes the server sent
/// (counted by a proxy). Prints medians as a Markdown table. The size is `GIGAVOX_WEB_BENCH_SIZE`
/// (default 320x240). The bunny's store is
/// `GIGAVOX_WEB_BENCH_STORE`, else converted from ../shared/data (bricks of 32).
#[test]
#[ignore = "a benchmark: minutes of SwiftShader"]
fn bench_the_page() {
    let chromium = chromium().expect("chromium");
    let web = web_dir().expect("the built viewer (web/build.sh)");
    let dir = tempfile::tempdir().unwrap();
    let store = match std::env::var_os("GIGAVOX_WEB_BENCH_STORE") {
        Some(s) => PathBuf::from(s),
        None => {
            let raw = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../../shared/data/bunny/bunny_512x512x361_int16le.raw.zst");
            let out = dir.path().join("bunny.zarr");
            let run = Command::new(env!("CARGO_BIN_EXE_gigavox"))
                .arg("convert")
                .arg(&raw)
                .arg(&out)
                .args(["--dims", "512,512,361", "--dtype", "i16"])
                .args(["--spacing", "0.337891,0.337891,0.5", "--brick", "32"])
                .output()
                .unwrap();
            assert!(
                run.status.success(),
                "{}",
                String::from_utf8_lossy(&run.stderr)
            );
            out
        }
    };
    let name = store.file_name().unwrap().to_string_lossy().to_string();
    let runs: usize = std::env::var("GIGAVOX_WEB_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let (_server, store_url) = serve(&web, &[&store]);
    let upstream: u16 = store_url
        .trim_start_matches("http://127.0.0.1:")
        .split('/')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let size = std::env::var("GIGAVOX_WEB_BENCH_SIZE").unwrap_or_else(|_| "320x240".into());
    let cases = [
        ("sponge", format!("source=sponge&size={size}")),
        (
            "bunny store",
            format!("source=/{name}&size={size}&tf=bone&window=0,4095&up=0,0,-1"),
        ),
    ];
    println!(
        "| view | first image (s) | converged (s) | wall to converged (s) | frames | mean frame (ms) | requests | bytes |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (label, query) in cases {
        let mut rows = Vec::new();
        for run in 0..runs {
            let proxy = Proxy::start(upstream, "/", usize::MAX, 0);
            let url = format!("http://127.0.0.1:{}/?{query}", proxy.port);
            let profile = dir.path().join(format!("{label}-{run}"));
            let ((_browser, mut page), _png, wall) = converged_snapshot(&chromium, &profile, &url);
            let stats = page.evaluate("window.gigavox.stats()").unwrap();
            let store_reads: Vec<Logged> = proxy
                .log()
                .into_iter()
                .filter(|r| r.path.starts_with(&format!("/{name}/")))
                .collect();
            let bytes: usize = store_reads.iter().map(|r| r.bytes).sum();
            eprintln!("{label} run {run}: wall {wall:.1} s, {stats}");
            rows.push([
                stats["first_image_s"].as_f64().unwrap_or(f64::NAN),
                stats["converged_s"].as_f64().unwrap_or(f64::NAN),
                wall,
                stats["frames"].as_f64().unwrap_or(f64::NAN),
                stats["mean_frame_ms"].as_f64().unwrap_or(f64::NAN),
                store_reads.len() as f64,
                bytes as f64,
            ]);
        }
        let median = |k: usize| {
            let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        if label == "bunny store" {
            // The baseline in the same run: `gigavox render` (CPU) of the same view over HTTP.
            let mut walls = Vec::new();
            let mut reads = (0, 0);
            for run in 0..runs {
                let proxy = Proxy::start(upstream, "/", usize::MAX, 0);
                let start = Instant::now();
                let source = format!("http://127.0.0.1:{}/{name}", proxy.port);
                let args = [
                    &source, "--tf", "bone", "--window", "0,4095", "--up", "0,0,-1",
                ];
                render_cpu(&args, &size, &dir.path().join(format!("cli-{run}.png")));
                walls.push(start.elapsed().as_secs_f64());
                let log = proxy.log();
                let gets: Vec<&Logged> = log
                    .iter()
                    .filter(|r| r.status != 0 && r.bytes > 0)
                    .collect();
                reads = (gets.len(), gets.iter().map(|r| r.bytes).sum::<usize>());
            }
            walls.sort_by(f64::total_cmp);
            println!(
                "| bunny store, `gigavox render --backend cpu` over HTTP | | | {:.1} | | | {} | {} |",
                walls[walls.len() / 2],
                reads.0,
                reads.1
            );
        }
        println!(
            "| {label} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} | {:.0} | {:.0} |",
            median(0),
            median(1),
            median(2),
            median(3),
            median(4),
            median(5),
            median(6)
        );
    }
}
