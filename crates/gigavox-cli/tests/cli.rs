//! The `gigavox` binary as a user meets it: bad input is one line on stderr and exit code 2, no output
//! file left behind; good input writes what it says it wrote.

use std::process::Command;

mod common;

use common::{assert_user_error, gigavox, gigavox_ok, scratch};

#[test]
fn bad_input_is_one_line_and_exit_code_2() {
    assert_user_error(
        &["render", "no-such-scene", "-o", "x.png"],
        "neither a built-in scene",
    );
    assert_user_error(
        &["render", "noise", "--size", "64xabc", "-o", "x.png"],
        "WIDTHxHEIGHT",
    );
    assert_user_error(&["render", "noise", "--eye", "1,2", "-o", "x.png"], "x,y,z");
    assert_user_error(
        &["render", "noise", "--window", "5,1", "-o", "x.png"],
        "window",
    );
    assert_user_error(
        &["render", "noise", "--lod-bias", "-1", "-o", "x.png"],
        "--lod-bias",
    );
    assert_user_error(&["render", "noise", "--spp", "0", "-o", "x.png"], "--spp");
    for bad in ["-0.1", "nan", "inf"] {
        assert_user_error(
            &["render", "noise", "--aperture", bad, "-o", "x.png"],
            "--aperture must be zero or positive and finite",
        );
    }
    for bad in ["0", "-2", "inf"] {
        assert_user_error(
            &[
                "render",
                "noise",
                "--aperture",
                "0.1",
                "--focus",
                bad,
                "-o",
                "x.png",
            ],
            "--focus must be positive and finite",
        );
    }
    assert_user_error(
        &["render", "noise", "--aperture", "wide", "-o", "x.png"],
        "--aperture",
    );
    assert_user_error(
        &["render", "noise", "--spp", "5000", "-o", "x.png"],
        "--spp",
    );
    assert_user_error(
        &["render", "noise", "--frobnicate", "-o", "x.png"],
        "--frobnicate",
    );
    assert_user_error(
        &["render", "noise", "--tf", "missing.json", "-o", "x.png"],
        "neither a preset",
    );
    assert_user_error(&["render", "sponge", "--n", "2", "-o", "x.png"], "N=3");
    assert_user_error(&["render", "noise", "--brick", "2", "-o", "x.png"], "brick");
    assert_user_error(
        &[
            "render",
            "noise",
            "--brick-pool",
            "12parsecs",
            "-o",
            "x.png",
        ],
        "size unit",
    );
}

#[test]
fn raw_files_are_checked_against_their_dims() {
    let dir = scratch("raw");
    let raw = dir.join("v.raw");
    std::fs::write(&raw, vec![7u8; 10 * 10 * 10 * 2]).unwrap();
    let path = raw.to_str().unwrap();
    assert_user_error(
        &[
            "render", path, "--dims", "10,10,11", "--dtype", "u16", "-o", "x.png",
        ],
        "bytes",
    );
    assert_user_error(
        &[
            "render", path, "--dims", "10,10,10", "--dtype", "u8", "-o", "x.png",
        ],
        "bytes",
    );
    assert_user_error(&["render", path, "--dtype", "u16", "-o", "x.png"], "--dims");
    assert_user_error(
        &["render", path, "--dims", "10,10,10", "-o", "x.png"],
        "--dtype",
    );
    assert_user_error(
        &[
            "render", path, "--dims", "10,10,10", "--dtype", "u7", "-o", "x.png",
        ],
        "dtype",
    );
    assert_user_error(
        &[
            "render", path, "--dims", "10,0,10", "--dtype", "u16", "-o", "x.png",
        ],
        "X,Y,Z",
    );
}

#[test]
fn an_unreadable_transfer_function_file_is_a_user_error() {
    let dir = scratch("tf");
    let tf = dir.join("tf.json");
    std::fs::write(&tf, "{ not json").unwrap();
    assert_user_error(
        &[
            "render",
            "noise",
            "--tf",
            tf.to_str().unwrap(),
            "-o",
            "x.png",
        ],
        "not valid JSON",
    );
    std::fs::write(&tf, r#"{"points": [[0.5, 2, 0, 0, 1]]}"#).unwrap();
    assert_user_error(
        &[
            "render",
            "noise",
            "--tf",
            tf.to_str().unwrap(),
            "-o",
            "x.png",
        ],
        "colour",
    );
}

#[test]
fn renders_a_png_depth_and_stats() {
    let dir = scratch("ok");
    let out = gigavox_ok(
        &[
            "render", "noise", "--levels", "4", "--brick", "8", "--size", "48x32", "-o", "n.png",
            "--depth", "d.png", "--stats", "s.json",
        ],
        &dir,
    );
    let img = image::open(dir.join("n.png")).unwrap();
    assert_eq!((img.width(), img.height()), (48, 32));
    assert!(
        img.to_rgba8().pixels().any(|p| p[3] > 0),
        "the cloud is visible"
    );
    let depth = image::open(dir.join("d.png")).unwrap().to_luma16();
    assert!(
        depth.pixels().any(|p| p[0] < u16::MAX),
        "some rays reached the depth opacity"
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    for field in [
        "passes",
        "convergence",
        "last_pass",
        "rendered",
        "rays_finished_per_pass",
        "rays_per_second",
        "samples_per_second",
        "bricks_produced",
        "cache",
        "pool",
    ] {
        assert!(stats.get(field).is_some(), "stats lack {field}: {stats}");
    }
    // Four sub-pixel rays per pixel (the default --spp), each finished exactly once.
    let finished: u64 = stats["rays_finished_per_pass"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(finished, 48 * 32 * 4);
    assert!(stats["rendered"]["rays"].as_u64().unwrap() >= 48 * 32 * 4);
    assert_eq!(stats["convergence"], "converged");
    assert!(
        stats["last_pass"]["nodes_visited"]
            .as_array()
            .is_some_and(|v| !v.is_empty())
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("wrote n.png"),
        "says where it wrote: {stderr}"
    );
}

/// The paper's multi-pass update with locked pixels, as a user meets it: a brick pool far smaller than
/// the view's working set converges to the same PNG, byte for byte, as the default pool, and the stats
/// say what it cost (more passes, bricks produced again); a pool below the still minimum is refused
/// before any work.
#[test]
fn a_tiny_brick_pool_converges_to_the_same_image_and_below_the_minimum_is_refused() {
    let dir = scratch("tiny-pool");
    // Bricks of 9 voxels: one brick with its normals is 11³ · 6 = 7986 bytes.
    let render = |pool: &str, name: &str| {
        let out = gigavox(
            &[
                "render",
                "sponge",
                "--levels",
                "5",
                "--brick",
                "9",
                "--size",
                "40x40",
                "--spp",
                "2",
                "--lod-bias",
                "0.34",
                "--brick-pool",
                pool,
                "-o",
                &format!("{name}.png"),
                "--depth",
                &format!("{name}-depth.png"),
                "--stats",
                &format!("{name}.json"),
            ],
            &dir,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stats: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(stats["convergence"], "converged", "{pool}");
        stats
    };
    let big = render("256MiB", "big");
    let tiny = render("48000", "tiny");
    assert_eq!(tiny["pool"]["slot_grid"].as_array().unwrap().len(), 3);
    for file in ["png", "-depth.png"] {
        let sep = if file.starts_with('-') { "" } else { "." };
        assert_eq!(
            std::fs::read(dir.join(format!("big{sep}{file}"))).unwrap(),
            std::fs::read(dir.join(format!("tiny{sep}{file}"))).unwrap(),
            "{file}: the same bytes"
        );
    }
    let count = |s: &serde_json::Value, key: &str| s["cache"][key].as_u64().unwrap();
    assert_eq!(count(&big, "bricks_reproduced"), 0);
    assert!(count(&tiny, "bricks_reproduced") > 0, "{}", tiny["cache"]);
    assert!(tiny["passes"].as_u64() > big["passes"].as_u64());
    // Two bricks (8094 bytes each: voxels, normals, macro-cell ranges) fit in 17000 bytes: below the still
    // minimum of three.
    assert_user_error(
        &[
            "render",
            "sponge",
            "--levels",
            "5",
            "--brick",
            "9",
            "--brick-pool",
            "17000",
            "-o",
            "x.png",
        ],
        "at least 3 bricks",
    );
}

#[test]
fn renders_a_raw_volume_and_an_orbit_with_its_csv() {
    let dir = scratch("orbit");
    // A 20×12×9 u16 ramp, big-endian.
    let mut bytes = Vec::new();
    for z in 0..9u16 {
        for y in 0..12u16 {
            for x in 0..20u16 {
                bytes.extend_from_slice(&(x * 100 + y * 10 + z).to_be_bytes());
            }
        }
    }
    std::fs::write(dir.join("ramp.raw"), bytes).unwrap();
    gigavox_ok(
        &[
            "render",
            "ramp.raw",
            "--dims",
            "20,12,9",
            "--dtype",
            "u16",
            "--endian",
            "big",
            "--spacing",
            "1,1,2",
            "--size",
            "24x24",
            "-o",
            "r.png",
        ],
        &dir,
    );
    assert!(dir.join("r.png").exists());
    gigavox_ok(
        &[
            "render",
            "noise",
            "--levels",
            "4",
            "--brick",
            "8",
            "--size",
            "24x24",
            "--path",
            "orbit",
            "--frames",
            "3",
            "--out-dir",
            "frames",
        ],
        &dir,
    );
    let csv = std::fs::read_to_string(dir.join("frames/frames.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4, "header + 3 frames: {csv}");
    assert!(lines[0].starts_with("frame,seconds"));
    for i in 0..3 {
        assert!(dir.join(format!("frames/frame_{i:04}.png")).exists());
    }
    assert_eq!(csv_column(&csv, "width"), [24; 3]);
    assert_eq!(csv_column(&csv, "height"), [24; 3]);
    let at = lines[0].split(',').position(|h| h == "elapsed").unwrap();
    let elapsed: Vec<f64> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(at).unwrap().parse().unwrap())
        .collect();
    assert_eq!(
        csv_column(&csv, "still"),
        [0; 3],
        "frames of a path, not passes of a still"
    );
    assert!(
        elapsed[0] > 0.0 && elapsed.windows(2).all(|w| w[0] < w[1]),
        "elapsed grows frame by frame: {elapsed:?}"
    );
}

#[test]
fn help_explains_every_option() {
    let dir = scratch("help");
    let out = gigavox(&["render", "--help"], &dir);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for option in [
        "--size",
        "--eye",
        "--target",
        "--up",
        "--fov",
        "--ortho",
        "--tf",
        "--window",
        "--shading",
        "--lod-bias",
        "--background",
        "--threads",
        "--output",
        "--stats",
        "--dims",
        "--dtype",
        "--spacing",
        "--endian",
        "--node-pool",
        "--brick-pool",
        "--max-passes",
        "--progressive",
        "--path",
        "--frames",
        "--out-dir",
    ] {
        assert!(help.contains(option), "render --help lacks {option}");
    }
}

/// A CT-like i16 volume (dims no multiple of any brick size, odd level sizes), little-endian: air, a
/// fill value outside the scan, tissue with noise and a bone rod.
fn ct_bytes(dims: [usize; 3]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(dims.iter().product::<usize>() * 2);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let noise = ((state >> 40) % 81) as f64 - 40.0;
                let p = [
                    x as f64 / dims[0] as f64 - 0.5,
                    y as f64 / dims[1] as f64 - 0.5,
                    z as f64 / dims[2] as f64 - 0.5,
                ];
                let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
                let v = if r > 0.49 {
                    -3024.0
                } else if (p[0] / 0.4).powi(2) + (p[1] / 0.3).powi(2) + (p[2] / 0.45).powi(2) > 1.0
                {
                    -1024.0
                } else if (p[0] - 0.1).powi(2) + p[1].powi(2) < 0.01 {
                    1300.0 + 10.0 * noise
                } else {
                    40.0 + noise + 300.0 * (9.0 * p[2]).sin()
                };
                bytes.extend_from_slice(&(v.round() as i16).to_le_bytes());
            }
        }
    }
    bytes
}

/// The report of issue 10: a raw CT rendered directly and from the store `convert` made of it, both with
/// their defaults, must be the same image (they were not: render defaulted to M=16, convert to M=32, so
/// the two were different trees of the same volume).
#[test]
fn a_raw_volume_and_its_store_render_the_same_image_with_default_options() {
    let dir = scratch("raw-vs-store");
    let dims = [75usize, 61, 27];
    std::fs::write(dir.join("ct.raw"), ct_bytes(dims)).unwrap();
    let raw = [
        "--dims",
        "75,61,27",
        "--dtype",
        "i16",
        "--spacing",
        "0.957,0.957,1.5",
    ];
    gigavox_ok(
        &[&["convert", "ct.raw", "ct.zarr"][..], &raw].concat(),
        &dir,
    );
    // Small images, so rays sample and blend the coarser levels, where the two trees differed (with
    // the old defaults 32² and 36² differ by up to 13/255; at 96² both show only the finest level).
    for size in ["32x32", "36x36"] {
        let look = [
            "--size",
            size,
            "--window",
            "-1024,2000",
            "--shading",
            "none",
            "--backend",
            "cpu",
        ];
        let mut trees = Vec::new();
        for (source, png, extra) in [
            ("ct.zarr", "store.png", &[][..]),
            ("ct.raw", "raw.png", &raw[..]),
        ] {
            let args = [&["render", source, "-o", png][..], &look, extra].concat();
            let out = gigavox(&args, &dir);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "{args:?}: {stderr}");
            assert!(stderr.contains("converged"), "{args:?}: {stderr}");
            // "gigavox: NAME — 75×61×27 voxels, N=2 M=32 depth=3 (128³ virtual); cpu …"
            let tree = stderr
                .lines()
                .find_map(|l| {
                    l.split_once(" voxels, ")
                        .and_then(|(_, t)| t.split_once(';'))
                })
                .map(|(tree, _)| tree.to_owned());
            trees.push(tree.unwrap_or_else(|| panic!("{args:?}: no tree in {stderr}")));
        }
        assert_eq!(trees[0], trees[1], "store and raw file are different trees");
        let store = image::open(dir.join("store.png")).unwrap().to_rgba8();
        let raw = image::open(dir.join("raw.png")).unwrap().to_rgba8();
        assert!(
            raw.pixels().filter(|p| p[3] > 10).count() > 100,
            "the view shows the volume"
        );
        let differ = store
            .pixels()
            .zip(raw.pixels())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differ, 0, "{size}: {differ} pixels differ");
    }
}

/// Without `XDG_RUNTIME_DIR` (containers, cron, CI) nothing but gigavox's own lines reaches stderr: the
/// CPU backend loads no GPU driver, and `auto`'s probe (and `gpu`'s, where an adapter exists) keeps
/// Mesa's device-select layer from printing `error: XDG_RUNTIME_DIR is invalid or not set …` (it did,
/// twice, on every default render on a machine with Mesa's Vulkan drivers installed).
#[test]
fn no_runtime_dir_leaves_stderr_to_gigavox() {
    let dir = scratch("no-xdg");
    for backend in ["cpu", "auto", "gpu"] {
        let out = Command::new(env!("CARGO_BIN_EXE_gigavox"))
            .args([
                "render",
                "noise",
                "--levels",
                "3",
                "--brick",
                "8",
                "--size",
                "16x16",
                "-o",
                "n.png",
                "--backend",
                backend,
            ])
            .current_dir(&dir)
            .env_remove("XDG_RUNTIME_DIR")
            .env_remove("NODEVICE_SELECT")
            .output()
            .expect("the binary runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        if backend == "gpu" && out.status.code() == Some(2) {
            // No adapter on this machine: a one-line gigavox error, nothing else.
            assert!(stderr.trim_end().lines().count() == 1, "{stderr}");
        } else {
            assert!(out.status.success(), "--backend {backend}: {stderr}");
        }
        let foreign: Vec<&str> = stderr
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.starts_with("gigavox: "))
            .collect();
        assert!(foreign.is_empty(), "--backend {backend}: {foreign:?}");
        assert!(
            !stderr.contains("XDG_RUNTIME_DIR"),
            "--backend {backend}: {stderr}"
        );
    }
}

/// Finest-level voxels of a producer over `dims` (x fastest): the interiors of its finest bricks.
fn finest_voxels(p: &dyn gigavox::producer::Producer, dims: [usize; 3]) -> Vec<u16> {
    let tree = p.info().tree;
    let (m, e) = (tree.brick_size as usize, tree.brick_size as usize + 2);
    let mut brick = vec![0u16; e * e * e];
    let mut out = vec![0u16; dims.iter().product()];
    let grid = dims.map(|d| d.div_ceil(m));
    for nz in 0..grid[2] {
        for ny in 0..grid[1] {
            for nx in 0..grid[0] {
                let key = gigavox::tree::NodeKey::new(
                    tree.finest_level(),
                    nx as u32,
                    ny as u32,
                    nz as u32,
                );
                p.produce_brick(key, &mut brick).unwrap();
                for z in nz * m..((nz + 1) * m).min(dims[2]) {
                    for y in ny * m..((ny + 1) * m).min(dims[1]) {
                        for x in nx * m..((nx + 1) * m).min(dims[0]) {
                            let b = [x - nx * m + 1, y - ny * m + 1, z - nz * m + 1];
                            out[(z * dims[1] + y) * dims[0] + x] =
                                brick[(b[2] * e + b[1]) * e + b[0]];
                        }
                    }
                }
            }
        }
    }
    out
}

/// `gigavox convert noise` streams the noise producer's finest level into a store: level 0 of the store
/// is, voxel for voxel, what the in-memory noise producer samples there (exact in u16 and i16; the
/// coarser levels are the store's box filter, not the noise's procedural prefilter, so only level 0 is
/// compared), cropped to non-cubic dims; --seed picks the cloud; --help documents it.
#[test]
fn convert_streams_a_procedural_scene_into_a_store() {
    use gigavox::producer::Producer;
    let dir = scratch("procedural");
    let dims = [32usize, 24, 20];
    // The noise scene's own tree (N=2, M=16) shallowest with ≥ 32 voxels per axis: depth 2.
    let cloud = |seed| gigavox::producer::noise::NoiseCloud::new(seed, 2, 16, 2).unwrap();
    let want = finest_voxels(&cloud(1), dims);
    assert!(want.iter().any(|&v| v != want[0]), "the cloud varies");
    for (dtype, seed, out) in [
        ("u16", 1, "n.zarr"),
        ("i16", 1, "i.zarr"),
        ("u16", 7, "s7.zarr"),
    ] {
        let args = [
            "convert",
            "noise",
            out,
            "--dims",
            "32,24,20",
            "--dtype",
            dtype,
            "--seed",
            &seed.to_string(),
            "--brick",
            "8",
        ];
        let run = gigavox(&args, &dir);
        assert!(
            run.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let store =
            gigavox_store::StoreProducer::open(&dir.join(out).display().to_string()).unwrap();
        let info = store.info();
        assert_eq!(info.dims, [32, 24, 20]);
        assert_eq!(
            info.spacing,
            [1.0 / 32.0; 3],
            "unit-cube voxels of the 32³ scene"
        );
        let got = finest_voxels(&store, dims);
        if seed == 1 {
            let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
            assert_eq!(
                differ, 0,
                "{dtype}: {differ} level-0 voxels differ from the producer"
            );
        } else {
            assert_eq!(got, finest_voxels(&cloud(seed), dims), "seed {seed}");
            assert_ne!(got, want, "another seed is another cloud");
        }
    }
    for scene in ["sponge", "sphere", "torus"] {
        let args = ["convert", scene, "s.zarr", "--dims", "30,20,10", "--force"];
        let run = gigavox(&args, &dir);
        assert!(
            run.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    assert_user_error(&["convert", "noise", "x.zarr"], "needs --dims");
    assert_user_error(
        &[
            "convert", "noise", "x.zarr", "--dims", "4,4,4", "--dtype", "u32",
        ],
        "--dtype",
    );
    let help = gigavox(&["convert", "--help"], &dir);
    let help = String::from_utf8_lossy(&help.stdout);
    for needle in [
        "procedural",
        "noise",
        "sponge",
        "sphere",
        "torus",
        "--seed",
        "--dims",
    ] {
        assert!(help.contains(needle), "convert --help lacks {needle}");
    }
}

#[test]
fn fractal_instance_and_zoom_refuse_bad_input() {
    assert_user_error(&["render", "fractal", "--n", "2", "-o", "x.png"], "27-tree");
    assert_user_error(&["render", "fractal", "--brick", "16", "-o", "x.png"], "81");
    assert_user_error(
        &["render", "fractal", "--levels", "22", "-o", "x.png"],
        "1 to 21",
    );
    let dir = scratch("brickfile");
    std::fs::write(dir.join("short.raw"), [0u8; 1000]).unwrap();
    let short = dir.join("short.raw");
    let short = short.to_str().unwrap();
    assert_user_error(
        &["render", "fractal", "--brick-file", short, "-o", "x.png"],
        "531441 bytes",
    );
    assert_user_error(
        &[
            "render",
            "fractal",
            "--brick-file",
            "missing.raw",
            "-o",
            "x.png",
        ],
        "cannot read",
    );
    assert_user_error(
        &["render", "noise", "--brick-file", short, "-o", "x.png"],
        "--brick-file is for the fractal scene",
    );
    assert_user_error(
        &["render", "noise", "--instance", "0x1x1", "-o", "x.png"],
        "1 to 4096",
    );
    assert_user_error(
        &["render", "noise", "--instance", "2x2", "-o", "x.png"],
        "AxBxC",
    );
    assert_user_error(
        &[
            "render",
            "noise",
            "--path",
            "zoom",
            "--zoom",
            "0",
            "--out-dir",
            "f",
        ],
        "--zoom",
    );
    assert_user_error(
        &[
            "render",
            "noise",
            "--path",
            "zoom",
            "--zoom",
            "nan",
            "--out-dir",
            "f",
        ],
        "--zoom",
    );
}

fn csv_column(csv: &str, name: &str) -> Vec<u64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn a_fractal_zoom_produces_nothing_after_its_first_frame() {
    let dir = scratch("fractal-zoom");
    let out = gigavox(
        &[
            "render",
            "fractal",
            "--levels",
            "12",
            "--size",
            "32x32",
            "--path",
            "zoom",
            "--frames",
            "6",
            "--target",
            "0,0,0",
            "--zoom",
            "100",
            "--out-dir",
            "frames",
        ],
        &dir,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let csv = std::fs::read_to_string(dir.join("frames/frames.csv")).unwrap();
    let bricks = csv_column(&csv, "bricks_produced");
    let slots = csv_column(&csv, "slots_in_use");
    assert_eq!(bricks.len(), 6, "{csv}");
    assert!(bricks[1..].iter().all(|&b| b == 0), "{csv}");
    assert!(slots.iter().all(|&s| s == slots[0]), "{csv}");
    // One node tile per level at most (shared subtrees), whatever the screen shows.
    let tiles = csv_column(&csv, "tiles_in_use");
    assert!(tiles.iter().all(|&t| t <= 13), "{csv}");
    // A user's brick: any 81³ u8 file.
    let brick: Vec<u8> = (0..81usize.pow(3)).map(|i| (i % 7 * 40) as u8).collect();
    std::fs::write(dir.join("b.raw"), brick).unwrap();
    gigavox_ok(
        &[
            "render",
            "fractal",
            "--brick-file",
            "b.raw",
            "--levels",
            "3",
            "--size",
            "24x24",
            "-o",
            "b.png",
        ],
        &dir,
    );
    assert!(dir.join("b.png").exists());
}

#[test]
fn an_instanced_render_reports_distinct_and_referenced_bricks() {
    let dir = scratch("instance");
    gigavox_ok(
        &[
            "render",
            "noise",
            "--levels",
            "4",
            "--brick",
            "8",
            "--instance",
            "2x2x2",
            "--size",
            "96x96",
            "--lod-bias",
            "0.25",
            "--stats",
            "s.json",
            "-o",
            "i.png",
        ],
        &dir,
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    let distinct = stats["distinct_bricks"].as_u64().unwrap();
    let references = stats["brick_references"].as_u64().unwrap();
    assert!(distinct > 0 && references >= distinct, "{stats}");
    // Copies away from the grid's faces share node tiles too.
    let tiles = stats["distinct_tiles"].as_u64().unwrap();
    let tile_references = stats["tile_references"].as_u64().unwrap();
    assert!(tiles > 0 && tile_references > tiles, "{stats}");
    assert!(
        stats["cache"]["bricks_shared"].as_u64().unwrap() > 0,
        "{stats}"
    );
}

#[test]
fn amplify_refuses_bad_input_and_amplitude_zero_changes_nothing() {
    assert_user_error(
        &["render", "noise", "--amplify", "x", "-o", "x.png"],
        "AMPLITUDE",
    );
    assert_user_error(
        &["render", "noise", "--amplify", "0.3,0", "-o", "x.png"],
        "scale",
    );
    assert_user_error(
        &["render", "noise", "--amplify", "0.3,1,9", "-o", "x.png"],
        "octaves",
    );
    assert_user_error(
        &[
            "render",
            "fractal",
            "--levels",
            "21",
            "--amplify",
            "0.3,1,4",
            "-o",
            "x.png",
        ],
        "levels of detail",
    );
    let dir = scratch("amplify");
    let render = |extra: &[&str], out: &str| {
        let mut args = vec![
            "render",
            "noise",
            "--levels",
            "4",
            "--brick",
            "8",
            "--size",
            "48x48",
            "--lod-bias",
            "0.1",
            "--spp",
            "1",
            "-o",
            out,
        ];
        args.extend_from_slice(extra);
        gigavox_ok(&args, &dir);
        std::fs::read(dir.join(out)).unwrap()
    };
    let plain = render(&[], "plain.png");
    assert_eq!(render(&["--amplify", "0"], "zero.png"), plain);
    // A small lod bias asks for levels past the finest: the noise shows.
    assert_ne!(render(&["--amplify", "0.4"], "noisy.png"), plain);
}
