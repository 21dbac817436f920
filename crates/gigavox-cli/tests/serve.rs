//! `gigavox serve`: byte ranges, content types, HEAD and CORS as a Zarr reader over HTTP needs them; every
//! way out of a store refused; a render over HTTP equal to the local one; one-line errors with exit 2.
//!
//! Requests go over raw TCP, so that paths reach the server exactly as written (an HTTP client would
//! normalise `..` away before sending).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};

// `gigavox serve` as a child process, as the web viewer's test starts it.
#[allow(dead_code)] // the page's parts of the harness
mod web_page;

use web_page::{Killed, serve_in};

mod common;

use common::gigavox;

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A small store `s.zarr` in a fresh folder.
fn store() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    ok(gigavox(
        &[
            "convert", "noise", "s.zarr", "--dims", "40,32,24", "--dtype", "u16",
        ],
        dir.path(),
    ));
    dir
}

/// A running `gigavox serve` (killed on drop).
struct Server {
    child: Killed,
    /// `127.0.0.1:PORT`.
    address: String,
    /// The first store's URL as printed.
    url: String,
}

fn serve(dir: &Path, args: &[&str]) -> Server {
    serve_with(dir, args, Stdio::null())
}

fn serve_with(dir: &Path, args: &[&str], stderr: Stdio) -> Server {
    let args: Vec<&std::ffi::OsStr> = args.iter().map(std::ffi::OsStr::new).collect();
    let (child, url) = serve_in(Some(dir), &args, stderr);
    let address = url
        .strip_prefix("http://")
        .and_then(|rest| rest.split('/').next())
        .unwrap_or_else(|| panic!("a URL on stdout, got {url:?}"))
        .to_string();
    Server {
        child,
        address,
        url,
    }
}

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// Sends `method path` with `extra` header lines, exactly as written.
fn request(address: &str, method: &str, path: &str, extra: &[&str]) -> Reply {
    let mut stream = TcpStream::connect(address).unwrap();
    let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\n");
    for h in extra {
        head += h;
        head += "\r\n";
    }
    head += "\r\n";
    stream.write_all(head.as_bytes()).unwrap();
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).unwrap();
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("a complete response head");
    let head = String::from_utf8(raw[..split].to_vec()).unwrap();
    let mut lines = head.lines();
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_string(), v.trim().to_string()))
        .collect();
    Reply {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    }
}

fn get(address: &str, path: &str, extra: &[&str]) -> Reply {
    request(address, "GET", path, extra)
}

/// The largest file of the store other than its metadata: a shard of bricks.
fn largest_chunk(root: &Path) -> PathBuf {
    fn walk(dir: &Path, best: &mut Option<(u64, PathBuf)>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, best);
            } else if path.file_name().unwrap() != "zarr.json" {
                let len = path.metadata().unwrap().len();
                if best.as_ref().is_none_or(|(l, _)| len > *l) {
                    *best = Some((len, path));
                }
            }
        }
    }
    let mut best = None;
    walk(root, &mut best);
    best.expect("the store has chunks").1
}

#[test]
fn serves_ranges_content_types_head_and_cors() {
    let dir = store();
    let server = serve(dir.path(), &["s.zarr"]);
    let a = server.address.as_str();
    assert_eq!(server.url, format!("http://{a}/s.zarr"));
    let root = dir.path().join("s.zarr");

    let meta = get(a, "/s.zarr/zarr.json", &[]);
    assert_eq!(meta.status, 200);
    assert!(
        meta.header("content-type")
            .unwrap()
            .starts_with("application/json")
    );
    assert_eq!(meta.body, std::fs::read(root.join("zarr.json")).unwrap());
    assert_eq!(meta.header("accept-ranges"), Some("bytes"));

    let chunk = largest_chunk(&root);
    let bytes = std::fs::read(&chunk).unwrap();
    let len = bytes.len();
    assert!(len > 40, "a chunk worth slicing ({len} bytes)");
    let path = format!(
        "/s.zarr/{}",
        chunk.strip_prefix(&root).unwrap().to_str().unwrap()
    );
    let whole = get(a, &path, &[]);
    assert_eq!(
        (whole.status, whole.body.as_slice()),
        (200, bytes.as_slice())
    );

    let part = get(a, &path, &["Range: bytes=10-19"]);
    assert_eq!(part.status, 206);
    assert_eq!(
        part.header("content-range"),
        Some(format!("bytes 10-19/{len}").as_str())
    );
    assert_eq!(part.body, &bytes[10..20]);
    let tail = get(a, &path, &["Range: bytes=-7"]);
    assert_eq!(
        (tail.status, tail.body.as_slice()),
        (206, &bytes[len - 7..])
    );
    let open = get(a, &path, &[&format!("Range: bytes={}-", len - 3)]);
    assert_eq!(
        (open.status, open.body.as_slice()),
        (206, &bytes[len - 3..])
    );
    let past = get(a, &path, &[&format!("Range: bytes={len}-")]);
    assert_eq!(past.status, 416, "a range past the end");

    let head = request(a, "HEAD", &path, &[]);
    assert_eq!(head.status, 200);
    assert_eq!(
        head.header("content-length"),
        Some(len.to_string().as_str())
    );
    assert!(head.body.is_empty());

    // A viewer on another origin may read the store, ranges included.
    let cors = get(
        a,
        &path,
        &["Origin: http://viewer.example", "Range: bytes=0-3"],
    );
    assert_eq!(cors.header("access-control-allow-origin"), Some("*"));
    assert!(
        cors.header("access-control-expose-headers")
            .is_some_and(|h| h.to_ascii_lowercase().contains("content-range")),
        "{:?}",
        cors.headers
    );
    let preflight = request(
        a,
        "OPTIONS",
        &path,
        &[
            "Origin: http://viewer.example",
            "Access-Control-Request-Method: GET",
            "Access-Control-Request-Headers: range",
        ],
    );
    assert!(preflight.status < 300, "preflight {}", preflight.status);
    assert!(
        preflight
            .header("access-control-allow-headers")
            .is_some_and(|h| h.to_ascii_lowercase().contains("range"))
    );

    assert_eq!(request(a, "PUT", &path, &[]).status, 405, "read-only");
    // `/` is the web viewer when there is one beside the binary; `/stores` always lists the stores.
    let index = get(a, "/stores", &[]);
    assert_eq!(index.status, 200);
    assert!(
        index
            .header("content-type")
            .unwrap()
            .starts_with("text/html")
    );
    assert!(String::from_utf8_lossy(&index.body).contains("s.zarr"));
    assert_eq!(get(a, "/s.zarr/no-such-file", &[]).status, 404);
}

#[test]
fn every_way_out_of_a_store_is_refused() {
    let dir = store();
    let secret = "the secret next to the store";
    std::fs::write(dir.path().join("secret.txt"), secret).unwrap();
    let root = dir.path().join("s.zarr");
    std::os::unix::fs::symlink(dir.path().join("secret.txt"), root.join("link.txt")).unwrap();
    std::os::unix::fs::symlink(dir.path(), root.join("up")).unwrap();
    let server = serve(dir.path(), &["s.zarr"]);
    let a = server.address.as_str();
    for path in [
        "/s.zarr/../secret.txt",
        "/s.zarr/%2e%2e/secret.txt",
        "/s.zarr/%2E%2E%2Fsecret.txt",
        "/s.zarr/..%2fsecret.txt",
        "/s.zarr/c/../../secret.txt",
        "/s.zarr/..\\secret.txt",
        "/s.zarr/%5c..%5csecret.txt",
        "/s.zarr/link.txt",
        "/s.zarr/up/secret.txt",
        "/s.zarr//secret.txt",
        "/../secret.txt",
        "/secret.txt",
        "/s.zarr/%00",
        "/s.zarr",
    ] {
        let reply = get(a, path, &[]);
        assert_eq!(reply.status, 404, "{path}");
        assert!(
            !String::from_utf8_lossy(&reply.body).contains(secret),
            "{path} leaked the secret"
        );
    }
    assert_eq!(
        get(a, "/s.zarr/zarr.json", &[]).status,
        200,
        "still serving"
    );
}

#[test]
fn the_log_has_a_line_per_request_with_its_status_and_bytes() {
    let dir = store();
    let mut server = serve_with(dir.path(), &["s.zarr", "--log"], Stdio::piped());
    let a = server.address.clone();
    get(&a, "/s.zarr/zarr.json", &[]);
    get(&a, "/s.zarr/missing", &[]);
    get(&a, "/s.zarr/zarr.json", &["Range: bytes=0-9"]);
    request(&a, "HEAD", "/s.zarr/zarr.json", &[]);
    server.child.0.kill().unwrap();
    let mut stderr = String::new();
    server
        .child
        .0
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let meta = std::fs::metadata(dir.path().join("s.zarr/zarr.json"))
        .unwrap()
        .len();
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("GET ") || l.starts_with("HEAD "))
        .collect();
    assert_eq!(
        lines,
        [
            format!("GET /s.zarr/zarr.json 200 {meta}"),
            "GET /s.zarr/missing 404 10".to_string(),
            "GET /s.zarr/zarr.json 206 10".to_string(),
            "HEAD /s.zarr/zarr.json 200 0".to_string(),
        ],
        "{stderr}"
    );
}

#[test]
fn a_render_over_http_equals_the_local_render() {
    let dir = store();
    let server = serve(dir.path(), &["s.zarr"]);
    let look = ["--size", "40x32", "--backend", "cpu", "--spp", "2"];
    for (source, out) in [("s.zarr", "local.png"), (server.url.as_str(), "remote.png")] {
        ok(gigavox(
            &[&["render", source, "-o", out][..], &look[..]].concat(),
            dir.path(),
        ));
    }
    let read = |name: &str| image::open(dir.path().join(name)).unwrap().to_rgba8();
    let (local, remote) = (read("local.png"), read("remote.png"));
    assert!(local.pixels().any(|p| p[3] > 0), "the store shows");
    assert!(local == remote, "bit-identical over HTTP");
}

fn one_line_error(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr}");
}

#[test]
fn bad_stores_and_a_busy_port_exit_2_with_one_line() {
    let dir = store();
    std::fs::create_dir(dir.path().join("plain")).unwrap();
    std::fs::create_dir(dir.path().join("other")).unwrap();
    std::fs::create_dir(dir.path().join("other/s.zarr")).unwrap();
    for entry in std::fs::read_dir(dir.path().join("s.zarr")).unwrap() {
        let entry = entry.unwrap();
        if entry.path().is_file() {
            std::fs::copy(
                entry.path(),
                dir.path().join("other/s.zarr").join(entry.file_name()),
            )
            .unwrap();
        }
    }
    one_line_error(
        &gigavox(&["serve", "missing.zarr"], dir.path()),
        "not an OME-Zarr store",
    );
    one_line_error(
        &gigavox(&["serve", "plain"], dir.path()),
        "not an OME-Zarr store",
    );
    one_line_error(
        &gigavox(
            &["serve", "s.zarr", "other/s.zarr", "--port", "0"],
            dir.path(),
        ),
        "names must differ",
    );
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port().to_string();
    one_line_error(
        &gigavox(&["serve", "s.zarr", "--port", &port], dir.path()),
        "cannot listen",
    );
}

/// A folder with the web viewer's three files (their contents are what `serve` must hand back as is).
fn web_folder(dir: &Path) -> PathBuf {
    let web = dir.join("web");
    std::fs::create_dir_all(&web).unwrap();
    std::fs::write(
        web.join("index.html"),
        "<!doctype html><title>gigavox</title>",
    )
    .unwrap();
    std::fs::write(
        web.join("gigavox_web.js"),
        "export default function init() {}",
    )
    .unwrap();
    std::fs::write(web.join("gigavox_web_bg.wasm"), b"\0asm\x01\0\0\0").unwrap();
    std::fs::write(web.join("other.txt"), "not a viewer file").unwrap();
    web
}

#[test]
fn the_web_viewer_is_served_at_the_root_beside_the_stores() {
    let dir = store();
    let web = web_folder(dir.path());
    let server = serve(dir.path(), &["s.zarr", "--web", web.to_str().unwrap()]);
    let a = &server.address;
    let page = get(a, "/", &[]);
    assert_eq!(page.status, 200);
    assert!(
        page.header("content-type")
            .unwrap()
            .starts_with("text/html")
    );
    assert_eq!(page.body, std::fs::read(web.join("index.html")).unwrap());
    let wasm = get(a, "/gigavox_web_bg.wasm", &[]);
    assert_eq!(wasm.status, 200);
    // Browsers compile a module while it streams in only when it says it is wasm.
    assert_eq!(wasm.header("content-type"), Some("application/wasm"));
    assert_eq!(wasm.body, b"\0asm\x01\0\0\0");
    assert!(
        get(a, "/gigavox_web.js", &[])
            .header("content-type")
            .unwrap()
            .contains("javascript")
    );
    // Only the viewer's files: nothing else of its folder, nothing above it.
    assert_eq!(get(a, "/other.txt", &[]).status, 404);
    assert_eq!(get(a, "/../web/index.html", &[]).status, 404);
    assert_eq!(get(a, "/%2e%2e/s.zarr/zarr.json", &[]).status, 404);
    // The stores are still there, and listed.
    assert_eq!(get(a, "/s.zarr/zarr.json", &[]).status, 200);
    let listing = String::from_utf8_lossy(&get(a, "/stores", &[]).body).to_string();
    assert!(
        listing.contains("href=\"/?source=/s.zarr\""),
        "the listing opens each store in the viewer: {listing}"
    );
}

#[test]
fn a_web_folder_without_the_viewer_exits_2_with_one_line() {
    let dir = store();
    let web = web_folder(dir.path());
    std::fs::remove_file(web.join("gigavox_web_bg.wasm")).unwrap();
    one_line_error(
        &gigavox(
            &["serve", "s.zarr", "--web", "web", "--port", "0"],
            dir.path(),
        ),
        "no gigavox_web_bg.wasm",
    );
}
