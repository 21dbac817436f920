//! The web viewer in headless Chromium: `gigavox serve --web DIR` serves the page; Chromium (WebGPU on
//! SwiftShader here) opens it with a view in the URL, driven in real time through the DevTools protocol
//! (a WebGPU canvas shows in no screenshot, and virtual time never resolves `mapAsync`): the page's
//! `gigavox.converged()` resolves, and `gigavox.snapshot()` — the view read back from the GPU — equals
//! `gigavox render --backend cpu` of the same view within the CPU–GPU agreement bound.
//!
//! The harness ([`web_page`]) is shared with the page's benchmark (`benches/web_page.rs`). Needs
//! `chromium` and the built viewer; without either the tests skip with a note, unless
//! `GIGAVOX_REQUIRE_CHROMIUM=1` (CI).

mod web_page;

use std::path::Path;

use web_page::*;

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
    gigavox(&[
        "convert",
        "torus",
        store.to_str().unwrap(),
        "--dims",
        "128,128,128",
        "--brick",
        "16",
        "--shard",
        "2",
    ]);
    let (_server, store_url) = serve(&web, &[&store]);
    let upstream = port_of(&store_url);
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

    // The page, through a network where every 5th store read fails (first tries only) and the others
    // take up to 40 ms.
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
