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

/// A child process killed when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `gigavox serve --web DIR` on a free port, and its viewer's URL.
fn serve(web: &Path) -> (Killed, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .args(["serve", "--port", "0", "--web"])
        .arg(web)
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
    let Some(chromium) = chromium() else {
        return unavailable("chromium is not installed");
    };
    let Some(web) = web_dir() else {
        return unavailable("the web viewer is not built (web/build.sh)");
    };
    let dir = tempfile::tempdir().unwrap();
    let (_server, base) = serve(&web);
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
        let (_browser, mut page) = DevTools::open(&chromium, &profile, &url);
        let start = Instant::now();
        // Wait for the page itself (not the about:blank it starts from).
        let loaded = format!(
            "new Promise(r => {{ const t = () => location.href.startsWith({:?}) && \
             document.readyState === 'complete' ? r(true) : setTimeout(t, 50); t(); }})",
            base
        );
        assert_eq!(page.evaluate(&loaded), Ok(json!(true)));
        // The module script defines window.gigavox once it runs; converged() then resolves.
        let converged = page.evaluate(
            "new Promise((resolve, reject) => { const t = () => window.gigavox ? \
             window.gigavox.converged().then(resolve, reject) : setTimeout(t, 50); t(); })",
        );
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
        let web_png = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();

        let size = query
            .split('&')
            .find_map(|p| p.strip_prefix("size="))
            .unwrap();
        let cpu_path = dir.path().join(format!("cpu-{i}.png"));
        let out = Command::new(env!("CARGO_BIN_EXE_gigavox"))
            .arg("render")
            .args(render_args)
            .args(["--size", size, "--spp", "1", "--backend", "cpu", "-o"])
            .arg(&cpu_path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let cpu_png = std::fs::read(&cpu_path).unwrap();
        let (_, _, cpu_pixels) = premultiplied(&cpu_png);
        let visible = cpu_pixels.iter().filter(|p| p[3] > 0.05).count();
        assert!(
            visible * 10 > cpu_pixels.len(),
            "{url}: the view shows the volume"
        );
        match agree(&cpu_png, &web_png) {
            Ok(worst) => eprintln!(
                "{url}: converged in the page after {seconds:.1} s; worst channel difference {worst:.1}/255"
            ),
            Err(e) => {
                std::fs::write(dir.path().join("web.png"), &web_png).unwrap();
                let keep = dir.keep();
                panic!("{url}: {e} (images in {})", keep.display());
            }
        }
    }
}
