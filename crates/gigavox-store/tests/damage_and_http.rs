//! A damaged store fails per brick with an error naming the chunk (never a panic), and a store served
//! over HTTP (a tiny range-capable server in this test) gives the same bricks as the local one.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use gigavox::mip::DType;
use gigavox::producer::{ProduceError, Producer};
use gigavox::tree::NodeKey;
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

fn make_store(dir: &Path) -> PathBuf {
    let vol = common::synthetic([40, 24, 20], DType::U16);
    let raw = dir.join("v.raw");
    common::write_raw(&raw, &vol, DType::U16);
    let opts = RawOptions {
        dims: Some(vol.dims),
        dtype: StoredType::parse("u16"),
        ..Default::default()
    };
    let out = dir.join("v.zarr");
    let co = ConvertOptions {
        brick_size: 8,
        shard: 2,
        ..Default::default()
    };
    convert(
        source::open(&raw, &opts).expect("open"),
        &out,
        &co,
        &NoProgress,
    )
    .expect("convert");
    out
}

fn all_bricks(p: &StoreProducer) -> Vec<Result<Vec<u16>, String>> {
    let m = p.info().tree.brick_size as usize;
    let mut out = Vec::new();
    for l in 0..p.info().tree.depth {
        let k = 1u32 << l;
        for z in 0..k {
            for y in 0..k {
                for x in 0..k {
                    let mut b = vec![0u16; (m + 2).pow(3)];
                    let key = NodeKey::new(l, x, y, z);
                    out.push(
                        p.produce_brick(key, &mut b)
                            .map(|_| b)
                            .map_err(|e| e.to_string()),
                    );
                }
            }
        }
    }
    out
}

#[test]
fn missing_and_corrupt_chunks_are_errors_for_their_bricks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = make_store(dir.path());
    // Level 0's shard (0,0,0) holds node (0,0,0) of the finest tree level.
    let shard = store.join("0/c/0/0/0");
    assert!(shard.is_file());
    let finest = StoreProducer::open(&store.display().to_string())
        .expect("open")
        .info()
        .tree
        .finest_level();
    let key = NodeKey::new(finest, 0, 0, 0);
    let far = NodeKey::new(finest, 4, 2, 2); // another shard

    let bytes = std::fs::read(&shard).expect("read shard");
    std::fs::remove_file(&shard).expect("remove");
    let p = StoreProducer::open(&store.display().to_string()).expect("open");
    let mut b = vec![0u16; 1000];
    match p.produce_brick(key, &mut b) {
        Err(ProduceError::Corrupt { key: k, reason }) => {
            assert_eq!(k, key);
            assert!(
                reason.contains("0/c/0/0/0") && reason.contains("missing"),
                "{reason}"
            );
        }
        other => panic!("expected a missing-chunk error, got {other:?}"),
    }
    assert!(p.produce_brick(far, &mut b).is_ok());

    let mut garbage = bytes.clone();
    for v in garbage.iter_mut() {
        *v ^= 0x5A;
    }
    std::fs::write(&shard, &garbage).expect("write");
    let p = StoreProducer::open(&store.display().to_string()).expect("open");
    match p.produce_brick(key, &mut b) {
        Err(ProduceError::Corrupt { key: k, .. }) | Err(ProduceError::Io { key: k, .. }) => {
            assert_eq!(k, key)
        }
        other => panic!("expected a corrupt-chunk error, got {other:?}"),
    }
    std::fs::write(&shard, &bytes[..bytes.len() / 3]).expect("truncate");
    let p = StoreProducer::open(&store.display().to_string()).expect("open");
    assert!(p.produce_brick(key, &mut b).is_err());
    // Every brick either succeeds or errors; none panics.
    let results = all_bricks(&p);
    assert!(results.iter().any(|r| r.is_ok()) && results.iter().any(|r| r.is_err()));
}

/// Serves `root` on 127.0.0.1 (GET and HEAD, with `Range`), until dropped or 120 s pass.
struct Server {
    url: String,
    stop: Arc<AtomicBool>,
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

fn serve(root: PathBuf) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    listener.set_nonblocking(true).expect("nonblocking");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::spawn(move || {
        let deadline = Instant::now() + Duration::from_secs(120);
        while !flag.load(Ordering::SeqCst) && Instant::now() < deadline {
            match listener.accept() {
                Ok((stream, _)) => {
                    let _ = stream.set_nonblocking(false);
                    let _ = answer(&root, stream);
                }
                Err(_) => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    });
    Server { url, stop }
}

fn answer(root: &Path, mut stream: std::net::TcpStream) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let mut parts = line.split_whitespace();
    let method = parts.next().unwrap_or("").to_owned();
    let target = parts.next().unwrap_or("/").to_owned();
    let mut range = None;
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h)? == 0 || h.trim().is_empty() {
            break;
        }
        if let Some(v) = h.to_ascii_lowercase().strip_prefix("range: bytes=") {
            range = Some(v.trim().to_owned());
        }
    }
    let path = root.join(target.trim_start_matches('/'));
    let Ok(mut file) = std::fs::File::open(&path).and_then(|f| {
        if path.is_file() {
            Ok(f)
        } else {
            Err(std::io::ErrorKind::NotFound.into())
        }
    }) else {
        return stream.write_all(
            b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
        );
    };
    let mut body = Vec::new();
    file.read_to_end(&mut body)?;
    let len = body.len();
    let (status, slice) = match range {
        Some(r) => {
            let (a, b) = r.split_once('-').unwrap_or((&r, ""));
            let (start, end) = if a.is_empty() {
                let n: usize = b.parse().unwrap_or(0);
                (len.saturating_sub(n), len)
            } else {
                let s: usize = a.parse().unwrap_or(0);
                let e = b.parse::<usize>().map(|e| e + 1).unwrap_or(len).min(len);
                (s.min(len), e)
            };
            ("206 Partial Content", &body[start..end.max(start)])
        }
        None => ("200 OK", &body[..]),
    };
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Length: {}\r\nAccept-Ranges: bytes\r\nConnection: close\r\n\r\n",
        slice.len()
    );
    stream.write_all(head.as_bytes())?;
    if method != "HEAD" {
        stream.write_all(slice)?;
    }
    stream.flush()
}

#[test]
fn http_store_matches_local_store() {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = make_store(dir.path());
    let local = StoreProducer::open(&store.display().to_string()).expect("open local");
    let server = serve(dir.path().to_owned());
    let remote = StoreProducer::open(&format!("{}/v.zarr", server.url)).expect("open over http");
    assert_eq!(local.info(), remote.info());
    let (a, b) = (all_bricks(&local), all_bricks(&remote));
    assert!(a.iter().all(|r| r.is_ok()));
    assert_eq!(a, b);
    let f = local.info().tree.finest_level();
    assert_eq!(
        local.classify(NodeKey::new(f, 1, 1, 1)).ok(),
        remote.classify(NodeKey::new(f, 1, 1, 1)).ok()
    );
    // Nothing at that path: one clear error.
    let err =
        StoreProducer::open(&format!("{}/nothing.zarr", server.url)).expect_err("no store there");
    assert!(err.to_string().contains("zarr.json"), "{err}");
}
