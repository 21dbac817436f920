//! What a run leaves for people: the Markdown table, BENCHMARKS.md with a chart of the ratios, and the
//! side-by-side montages. Drawn with the `image` crate alone (bars and a 3×5 pixel font), so the suite
//! needs no plotting or font dependency.

use std::path::Path;

use anyhow::Context;
use gigavox::render::View;
use image::{Rgba, RgbaImage};

use super::peers::PeerResult;
use super::suite::SceneSpec;
use super::{BenchFile, Case};
use gigavox_viewer::files as output;

fn ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn si(v: f64) -> String {
    match v {
        v if v >= 1e9 => format!("{:.2} G", v / 1e9),
        v if v >= 1e6 => format!("{:.1} M", v / 1e6),
        v if v >= 1e3 => format!("{:.1} k", v / 1e3),
        v => format!("{v:.0}"),
    }
}

fn ratio(r: Option<f64>) -> String {
    r.map_or("–".into(), |r| format!("{r:.2}×"))
}

/// The results table (and the peers' and the agreement check's), in Markdown.
pub fn markdown(file: &BenchFile) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "gigavox bench suite v{} ({}), {} runs per case; {}\n\n",
        file.suite_version, file.mode, file.runs_per_case, file.date
    ));
    s.push_str(
        "| scene | volume | size | backend | cache | shading | ms/frame median (min–max) | rays/s | \
         samples/s | passes | bricks/s | read | uploaded | peak mem | vs dense |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for c in &file.cases {
        let t = &c.ms_per_frame;
        s.push_str(&format!(
            "| {} | {} | {}×{} | {} | {} | {} | {} ({}–{}) | {} | {} | {:.1} | {} | {}B | {}B | {}B | {} |\n",
            c.scene,
            c.volume,
            c.width,
            c.height,
            c.backend,
            c.cache,
            c.shading,
            ms(t.median_ms),
            ms(t.min_ms),
            ms(t.max_ms),
            si(c.rays_per_s),
            si(c.samples_per_s),
            c.passes,
            si(c.bricks_produced_per_s),
            si(c.bytes_read),
            si(c.bytes_uploaded),
            si(c.peak_memory_bytes as f64),
            ratio(c.speedup_vs_dense),
        ));
    }
    if !file.peers.is_empty() {
        s.push_str(
            "\nPeers (ratio = peer ms ÷ gigavox CPU ms with the shading named; > 1: gigavox is faster):\n\n",
        );
        s.push_str(
            "| scene | volume | size | peer | status | first frame ms median (min–max) | warm ms median \
             (min–max) | gigavox shading | gigavox cold / warm ms | ratio first | ratio warm |\n",
        );
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
        for p in &file.peers {
            let t = |t: &Option<super::measure::Timing>| {
                t.as_ref().map_or("–".into(), |t| {
                    format!("{} ({}–{})", ms(t.median_ms), ms(t.min_ms), ms(t.max_ms))
                })
            };
            s.push_str(&format!(
                "| {} | {} | {}×{} | {} | {} | {} | {} | {} | {} / {} | {} | {} |\n",
                p.scene,
                p.volume,
                p.width,
                p.height,
                p.peer,
                p.status,
                t(&p.first_frame),
                t(&p.warm),
                p.gigavox_shading,
                p.gigavox_cold_ms.map_or("–".into(), ms),
                p.gigavox_warm_ms.map_or("–".into(), ms),
                ratio(p.speedup_first),
                ratio(p.speedup_warm),
            ));
        }
        s.push_str("\nPeer settings:\n\n");
        for p in file.peers.iter().filter(|p| !p.settings.is_empty()) {
            s.push_str(&format!(
                "- **{}** ({}) on {}: {}{}\n",
                p.peer,
                p.renderer,
                p.scene,
                p.settings,
                if p.notes.is_empty() {
                    String::new()
                } else {
                    format!(" — {}", p.notes)
                }
            ));
        }
    }
    s.push_str(&quality_table(file));
    let a = &file.agreement;
    s.push_str(&format!(
        "\nImage agreement, dense vs gigavox with lod bias {} ({}, {}×{}): {:.2} % of channels within \
         {}/255, worst {}/255 — {}.\n",
        a.lod_bias,
        a.scene,
        a.width,
        a.height,
        a.within_fraction * 100.0,
        a.tolerance,
        a.worst_difference,
        if a.passed { "passes" } else { "FAILS" }
    ));
    if !file.notes.is_empty() {
        s.push_str("\nNotes:\n\n");
        for n in &file.notes {
            s.push_str(&format!("- {n}\n"));
        }
    }
    s
}

/// The equal-quality table: each renderer's cold (first) and warm time beside its image's difference
/// from its own render of the view with 4×4 samples per pixel ([`crate::quality`]); empty when no case
/// measured one.
fn quality_table(file: &BenchFile) -> String {
    let mut rows = Vec::new();
    for c in file.cases.iter().filter(|c| c.error_vs_reference.is_some()) {
        let warm = file
            .cases
            .iter()
            .find(|w| {
                w.scene == c.scene
                    && w.backend == c.backend
                    && w.cache == "warm"
                    && w.shading == c.shading
                    && (w.width, w.height) == (c.width, c.height)
            })
            .map_or("–".into(), |w| ms(w.ms_per_frame.median_ms));
        let who = match c.backend.as_str() {
            "dense" => "dense baseline".to_owned(),
            backend => format!("gigavox {backend}"),
        };
        rows.push((
            c.scene.clone(),
            c.volume.clone(),
            c.width,
            c.height,
            who,
            ms(c.ms_per_frame.median_ms),
            warm,
            c.error_vs_reference,
        ));
    }
    for p in file.peers.iter().filter(|p| p.error_vs_reference.is_some()) {
        let t = |t: &Option<super::measure::Timing>| {
            t.as_ref().map_or("–".into(), |t| ms(t.median_ms))
        };
        rows.push((
            p.scene.clone(),
            p.volume.clone(),
            p.width,
            p.height,
            p.peer.clone(),
            t(&p.first_frame),
            t(&p.warm),
            p.error_vs_reference,
        ));
    }
    if rows.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\nEqual quality (each image against the same renderer's render of the view with 4×4 samples per \
         pixel, box-filtered: mean |difference| of RGB over black in 8-bit units; lower is better; \
         gigavox's GPU image against the CPU's reference, the same algorithm):\n\n\
         | scene | volume | size | renderer | cold / first ms | warm ms | error vs its 4×4 reference |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for (scene, volume, w, h, who, cold, warm, error) in rows {
        let error = error.map_or("–".into(), |e| format!("{e:.2}"));
        s.push_str(&format!(
            "| {scene} | {volume} | {w}×{h} | {who} | {cold} | {warm} | {error} |\n"
        ));
    }
    s
}

/// One bar of the chart: a label and a ratio (> 1: gigavox is faster).
fn chart_bars(file: &BenchFile) -> Vec<(String, f64)> {
    let mut bars = Vec::new();
    let short = |c: &Case| format!("{} {}x{} {}", c.scene, c.width, c.height, c.backend);
    for c in file
        .cases
        .iter()
        .filter(|c| c.shading == "phong" && c.backend != "dense")
    {
        if let Some(r) = c.speedup_vs_dense {
            bars.push((format!("{} {} vs dense", short(c), c.cache), r));
        }
    }
    for p in &file.peers {
        let base = format!("{} {}x{} cpu", p.scene, p.width, p.height);
        if let Some(r) = p.speedup_first {
            bars.push((format!("{base} first vs {}", p.peer), r));
        }
        if let Some(r) = p.speedup_warm {
            bars.push((format!("{base} warm vs {}", p.peer), r));
        }
    }
    bars
}

/// A horizontal bar chart of the ratios on a log scale (1× marked), with its labels.
pub fn chart(file: &BenchFile) -> RgbaImage {
    let bars = chart_bars(file);
    let scale = 2u32;
    let row = 9 * scale;
    let label_w = bars
        .iter()
        .map(|(l, _)| text_width(l) * scale)
        .max()
        .unwrap_or(0)
        + 8;
    let plot_w = 520u32;
    let width = label_w + plot_w + 90;
    let height = (bars.len() as u32 + 2) * row + 16;
    let mut img = RgbaImage::from_pixel(width, height, Rgba([255, 255, 255, 255]));
    let lo = bars
        .iter()
        .map(|b| b.1)
        .fold(1.0f64, f64::min)
        .max(1e-3)
        .log10()
        .floor();
    let hi = bars
        .iter()
        .map(|b| b.1)
        .fold(1.0f64, f64::max)
        .log10()
        .ceil()
        .max(lo + 1.0);
    let x_of = |r: f64| label_w + ((r.max(1e-3).log10() - lo) / (hi - lo) * plot_w as f64) as u32;
    // Decade grid lines, labelled.
    let grey = Rgba([200, 200, 200, 255]);
    let mut d = lo;
    while d <= hi + 1e-9 {
        let x = x_of(10f64.powf(d));
        fill(&mut img, x, 4, 1, height - 8, grey);
        let label = format!("{}x", fmt_decade(d));
        draw_text(
            &mut img,
            &label,
            x.saturating_sub(6),
            height - 7 * scale,
            scale,
            grey,
        );
        d += 1.0;
    }
    let one = x_of(1.0);
    for (i, (label, r)) in bars.iter().enumerate() {
        let y = 8 + i as u32 * row;
        let colour = if *r >= 1.0 {
            Rgba([46, 125, 50, 255])
        } else {
            Rgba([198, 40, 40, 255])
        };
        let x = x_of(*r);
        let (x0, x1) = if x >= one { (one, x) } else { (x, one) };
        fill(&mut img, x0, y, (x1 - x0).max(1), row - 4, colour);
        draw_text(&mut img, label, 4, y + 1, scale, Rgba([0, 0, 0, 255]));
        draw_text(
            &mut img,
            &format!("{r:.1}x"),
            x1 + 4,
            y + 1,
            scale,
            Rgba([0, 0, 0, 255]),
        );
    }
    fill(&mut img, one, 4, 2, height - 8, Rgba([0, 0, 0, 255]));
    img
}

fn fmt_decade(d: f64) -> String {
    let v = 10f64.powf(d);
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

/// The title of every report [`write_benchmarks`] writes.
const TITLE: &str = "# gigavox benchmarks\n\n";
/// The words that follow [`TITLE`]: a file that starts with both is one it may replace.
const GENERATED: &str = "Generated from `bench.json` by `gigavox bench --write-benchmarks`";

/// The suite's report and its chart (`<stem>.png` beside it). The repository's BENCHMARKS.md is
/// curated (current results first, the suite's report pasted into its section), so a file that this
/// function did not write is refused rather than replaced whole.
pub fn write_benchmarks(file: &BenchFile, path: &Path) -> anyhow::Result<()> {
    if let Ok(existing) = std::fs::read_to_string(path)
        && !existing.starts_with(&format!("{TITLE}{GENERATED}"))
    {
        return Err(anyhow::Error::new(crate::BenchError::Input(format!(
            "--write-benchmarks {}: the file exists and was not written by `gigavox bench`, which \
             would replace it whole; write the report to a new file (e.g. bench-results/suite.md) and \
             paste its tables",
            path.display()
        ))));
    }
    let chart_path = path.with_extension("png");
    let chart_name = chart_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "BENCHMARKS.png".into());
    let img = chart(file);
    output::write_atomically(&chart_path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("cannot write {}", chart_path.display()))
    })?;
    let m = &file.machine;
    let mut s = String::new();
    s.push_str(TITLE);
    s.push_str(GENERATED);
    s.push_str(
        " (regenerate without running: `gigavox bench --from bench-results/bench.json \
         --write-benchmarks bench-results/suite.md`). Every number below was measured in one run of the \
         suite, gigavox, the dense baseline and the peers side by side.\n\n",
    );
    s.push_str(&format!("- **Command:** `{}`\n", file.command));
    s.push_str(&format!("- **Date:** {}\n", file.date));
    s.push_str(&format!(
        "- **Machine:** {}, {} cores ({} render threads), {:.1} GiB, {}; GPU adapter: {}\n",
        m.cpu,
        m.cores,
        m.threads,
        m.memory_bytes as f64 / (1u64 << 30) as f64,
        m.os,
        m.gpu_adapter.as_deref().unwrap_or("none used")
    ));
    s.push_str(&format!(
        "- **Suite:** v{} ({} mode), {} runs per case\n\n",
        file.suite_version, file.mode, file.runs_per_case
    ));
    s.push_str(&format!(
        "![speed-up ratios, log scale; green: gigavox faster]({chart_name})\n\n"
    ));
    s.push_str(&markdown(file));
    s.push_str(
        "\n## How to read this\n\n\
         - *cold*: a fresh session and producer per run, timed from creating them to the converged still \
         (all passes; producers and, for the store, file reads included). *warm*: single frames along an \
         orbit with the pools already populated, as an interactive session renders them (one pass each; \
         what the camera move asks for arrives in the next frame). *dense*: the brute-force \
         marcher over the full-resolution grid, same step, same transfer function, no level of detail.\n\
         - gigavox's level of detail is its default (lod bias 1): it samples the level whose voxel matches \
         the pixel; the dense baseline and the peers always sample the full-resolution grid.\n\
         - rays/s and samples/s count every pass of a still; peak memory is VmHWM over the case.\n",
    );
    output::write_atomically(path, |tmp| {
        std::fs::write(tmp, s).with_context(|| format!("cannot write {}", path.display()))
    })
}

/// `montage_<scene>.png`: gigavox (Phong), dense (Phong), each peer, gigavox without shading, side by
/// side over a dark grey background, each labelled.
pub fn montage(
    out: &Path,
    scene: &SceneSpec,
    view: &View,
    peers: &[PeerResult],
) -> anyhow::Result<()> {
    let size = format!("{}x{}", view.width, view.height);
    let mut tiles: Vec<(String, std::path::PathBuf)> = vec![
        (
            "gigavox".into(),
            out.join(format!("images/{}_{size}_cpu_phong.png", scene.name)),
        ),
        (
            "dense".into(),
            out.join(format!("images/{}_{size}_dense_phong.png", scene.name)),
        ),
    ];
    for p in peers.iter().filter(|p| p.scene == scene.name) {
        if let Some(image) = &p.image {
            tiles.push((p.peer.clone(), out.join(image)));
        }
    }
    tiles.push((
        "gigavox no shading".into(),
        out.join(format!("images/{}_{size}_cpu_none.png", scene.name)),
    ));
    let (w, h) = (view.width, view.height);
    let label_h = 16;
    let gap = 4;
    let n = tiles.len() as u32;
    let mut canvas = RgbaImage::from_pixel(
        n * w + (n + 1) * gap,
        h + label_h + 2 * gap,
        Rgba([40, 40, 40, 255]),
    );
    for (i, (label, path)) in tiles.iter().enumerate() {
        let x0 = gap + i as u32 * (w + gap);
        draw_text(
            &mut canvas,
            label,
            x0 + 2,
            gap + 2,
            2,
            Rgba([230, 230, 230, 255]),
        );
        let Ok(img) = image::open(path) else { continue };
        let img = img.to_rgba8();
        let img = if img.dimensions() == (w, h) {
            img
        } else {
            image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle)
        };
        for (x, y, p) in img.enumerate_pixels() {
            let a = p[3] as u32;
            let dst = canvas.get_pixel_mut(x0 + x, gap + label_h + y);
            for c in 0..3 {
                dst[c] = ((p[c] as u32 * a + dst[c] as u32 * (255 - a)) / 255) as u8;
            }
        }
    }
    let path = out.join(format!("montage_{}.png", scene.name));
    output::write_atomically(&path, |tmp| {
        canvas
            .save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("cannot write {}", path.display()))
    })
}

fn fill(img: &mut RgbaImage, x: u32, y: u32, w: u32, h: u32, c: Rgba<u8>) {
    for yy in y..(y + h).min(img.height()) {
        for xx in x..(x + w).min(img.width()) {
            img.put_pixel(xx, yy, c);
        }
    }
}

/// 3×5 glyphs, one row of 3 bits per entry, most significant bit on the left.
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_lowercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'a' => [2, 5, 7, 5, 5],
        'b' => [6, 5, 6, 5, 6],
        'c' => [3, 4, 4, 4, 3],
        'd' => [6, 5, 5, 5, 6],
        'e' => [7, 4, 6, 4, 7],
        'f' => [7, 4, 6, 4, 4],
        'g' => [3, 4, 5, 5, 3],
        'h' => [5, 5, 7, 5, 5],
        'i' => [7, 2, 2, 2, 7],
        'j' => [1, 1, 1, 5, 2],
        'k' => [5, 5, 6, 5, 5],
        'l' => [4, 4, 4, 4, 7],
        'm' => [5, 7, 7, 5, 5],
        'n' => [6, 5, 5, 5, 5],
        'o' => [2, 5, 5, 5, 2],
        'p' => [6, 5, 6, 4, 4],
        'q' => [2, 5, 5, 6, 3],
        'r' => [6, 5, 6, 5, 5],
        's' => [3, 4, 2, 1, 6],
        't' => [7, 2, 2, 2, 2],
        'u' => [5, 5, 5, 5, 7],
        'v' => [5, 5, 5, 5, 2],
        'w' => [5, 5, 7, 7, 5],
        'x' => [5, 5, 2, 5, 5],
        'y' => [5, 5, 2, 2, 2],
        'z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' | '_' => [0, 0, 7, 0, 0],
        '/' => [1, 1, 2, 4, 4],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        _ => [0; 5],
    }
}

fn text_width(s: &str) -> u32 {
    s.chars().count() as u32 * 4
}

fn draw_text(img: &mut RgbaImage, s: &str, x: u32, y: u32, scale: u32, c: Rgba<u8>) {
    for (i, ch) in s.chars().enumerate() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    fill(
                        img,
                        x + (i as u32 * 4 + col) * scale,
                        y + row as u32 * scale,
                        scale,
                        scale,
                        c,
                    );
                }
            }
        }
    }
}
