//! The web viewer's benchmark: `cargo bench -p gigavox-cli --bench web_page` (BENCHMARKS.md has its
//! results). Needs `chromium` and the built viewer (`web/build.sh`).
//!
//! For the sponge and the CT bunny's store, each in a fresh browser (no HTTP cache)
//! `GIGAVOX_WEB_BENCH_RUNS` times (default 3): seconds to the first image and to convergence (the
//! page's clock, from `start`), wall seconds from the navigation to convergence, frames and their mean
//! ray time, and the requests and bytes the server sent (counted by a proxy); then, as the baseline in
//! the same run, `gigavox render --backend cpu` of the bunny's view over HTTP. Prints medians as a
//! Markdown table. The size is `GIGAVOX_WEB_BENCH_SIZE` (default 320x240). The bunny's store is
//! `GIGAVOX_WEB_BENCH_STORE`, else converted from ../shared/data (bricks of 32).

#[allow(dead_code)] // the test's parts of the harness
#[path = "../tests/web_page/mod.rs"]
mod web_page;

use std::path::{Path, PathBuf};
use std::time::Instant;

use web_page::*;

fn main() {
    let chromium = chromium().expect("chromium");
    let web = web_dir().expect("the built viewer (web/build.sh)");
    let dir = tempfile::tempdir().unwrap();
    let store = match std::env::var_os("GIGAVOX_WEB_BENCH_STORE") {
        Some(s) => PathBuf::from(s),
        None => {
            let raw = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../../shared/data/bunny/bunny_512x512x361_int16le.raw.zst");
            let out = dir.path().join("bunny.zarr");
            gigavox(&[
                "convert",
                raw.to_str().unwrap(),
                out.to_str().unwrap(),
                "--dims",
                "512,512,361",
                "--dtype",
                "i16",
                "--spacing",
                "0.337891,0.337891,0.5",
                "--brick",
                "32",
            ]);
            out
        }
    };
    let name = store.file_name().unwrap().to_string_lossy().to_string();
    let runs: usize = std::env::var("GIGAVOX_WEB_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let (_server, store_url) = serve(&web, &[&store]);
    let upstream = port_of(&store_url);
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
