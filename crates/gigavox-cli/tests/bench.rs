//! `gigavox bench` plumbing on the hidden tiny suite: it runs, writes bench.json with every field, its
//! dense and gigavox images agree within the oracle tolerance, and BENCHMARKS.md (with its chart) is
//! generated, both from a run and from an existing bench.json. No timing is asserted; the peers are not
//! required (CI may lack VTK and OpenVDB).

use std::path::Path;
use std::process::Command;

fn gigavox() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gigavox"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("gigavox starts");
    assert!(
        out.status.success(),
        "gigavox failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number in {v}"))
}

#[test]
fn tiny_suite_writes_every_field_and_agrees_with_dense() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("results");
    let md = dir.path().join("BENCHMARKS.md");
    let table = run_ok(
        gigavox()
            .args(["bench", "--quick", "--tiny", "--no-peers"])
            .args([
                "--out".as_ref(),
                out.as_os_str(),
                "--write-benchmarks".as_ref(),
                md.as_os_str(),
            ]),
    );
    assert!(table.contains("| scene |"), "{table}");

    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench.json")).expect("bench.json"))
            .expect("bench.json is JSON");
    for key in [
        "suite",
        "suite_version",
        "mode",
        "command",
        "date",
        "machine",
        "runs_per_case",
        "cases",
        "peers",
        "agreement",
        "notes",
    ] {
        assert!(json.get(key).is_some(), "bench.json lacks {key}");
    }
    assert_eq!(json["mode"], "tiny");
    let machine = &json["machine"];
    for key in [
        "cpu",
        "cores",
        "threads",
        "memory_bytes",
        "os",
        "gpu_adapter",
    ] {
        assert!(machine.get(key).is_some(), "machine lacks {key}");
    }
    let cases = json["cases"].as_array().expect("cases");
    let scenes: Vec<&str> = cases.iter().filter_map(|c| c["scene"].as_str()).collect();
    assert!(
        scenes.contains(&"sponge") && scenes.contains(&"noise"),
        "{scenes:?}"
    );
    for c in cases {
        for key in [
            "rays_per_s",
            "samples_per_s",
            "passes",
            "bricks_produced",
            "bricks_produced_per_s",
            "bytes_read",
            "bytes_uploaded",
        ] {
            assert!(number(c, key) >= 0.0, "{key} in {c}");
        }
        assert!(c["peak_memory_bytes"].as_u64().is_some(), "{c}");
        assert!(c["volume"].as_str().is_some_and(|v| !v.is_empty()), "{c}");
        let t = &c["ms_per_frame"];
        let runs = t["runs_ms"].as_array().expect("runs_ms");
        assert_eq!(runs.len() as u64, c["runs"].as_u64().expect("runs"));
        assert!(runs.len() >= 2, "{c}");
        let (min, med, max) = (
            number(t, "min_ms"),
            number(t, "median_ms"),
            number(t, "max_ms"),
        );
        assert!(min > 0.0 && min <= med && med <= max, "{t}");
        // Cold cases are converged stills; a warm case is one interactive frame, which may still be
        // refining what the camera move asked for.
        if c["cache"] != "warm" {
            assert_eq!(c["convergence"], "converged", "{c}");
        }
        match c["backend"].as_str().expect("backend") {
            "dense" => assert!(c["speedup_vs_dense"].is_null()),
            "cpu" | "gpu" => {
                assert!(["cold", "warm"].contains(&c["cache"].as_str().expect("cache")));
                assert!(number(c, "speedup_vs_dense") > 0.0, "{c}");
                assert!(number(c, "dense_ms") > 0.0, "{c}");
            }
            other => panic!("unknown backend {other}"),
        }
    }
    // The equal-quality column: the CPU's cold still and the dense baseline at the peers' size carry
    // their difference from their own 4×4-supersampled render of the view, a few 8-bit units at most.
    for scene in ["sponge", "noise"] {
        for (backend, cache) in [("cpu", "cold"), ("dense", "none")] {
            let errors: Vec<f64> = cases
                .iter()
                .filter(|c| c["scene"] == scene && c["backend"] == backend && c["cache"] == cache)
                .filter_map(|c| c["error_vs_reference"].as_f64())
                .collect();
            assert!(
                errors.len() == 1 && errors[0] > 0.0 && errors[0] < 40.0,
                "{scene} {backend}: {errors:?}"
            );
        }
    }
    assert!(table.contains("Equal quality"), "{table}");
    // Cold and warm on the CPU, and the dense baseline, for every scene.
    for scene in ["sponge", "noise"] {
        for (backend, cache) in [("cpu", "cold"), ("cpu", "warm"), ("dense", "none")] {
            assert!(
                cases
                    .iter()
                    .any(|c| c["scene"] == scene && c["backend"] == backend && c["cache"] == cache),
                "no {scene} {backend} {cache} case"
            );
        }
    }

    let a = &json["agreement"];
    assert!(
        a["passed"].as_bool() == Some(true) && number(a, "within_fraction") >= 0.995,
        "dense and gigavox disagree: {a}"
    );
    assert_eq!(a["tolerance"], 1);
    assert!(number(a, "lod_bias") < 0.01);

    for name in [
        "images/noise_48x40_cpu_phong.png",
        "images/noise_48x40_dense_phong.png",
        "bench.md",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }

    check_benchmarks(&md);
    // Regenerated from the JSON alone.
    let again = dir.path().join("AGAIN.md");
    run_ok(gigavox().args(["bench", "--from"]).args([
        out.join("bench.json").as_os_str(),
        "--write-benchmarks".as_ref(),
        again.as_os_str(),
    ]));
    check_benchmarks(&again);
    // Regenerating over the report it wrote is fine; over a curated file (the repository's
    // BENCHMARKS.md) it is a one-line error that leaves the file as it was.
    run_ok(gigavox().args(["bench", "--from"]).args([
        out.join("bench.json").as_os_str(),
        "--write-benchmarks".as_ref(),
        again.as_os_str(),
    ]));
    let curated = dir.path().join("CURATED.md");
    std::fs::write(&curated, "# benchmarks\n\nHand-written.\n").unwrap();
    let refused = gigavox()
        .args(["bench", "--from"])
        .args([
            out.join("bench.json").as_os_str(),
            "--write-benchmarks".as_ref(),
            curated.as_os_str(),
        ])
        .output()
        .expect("gigavox starts");
    assert_eq!(refused.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&refused.stderr)
            .trim()
            .lines()
            .count(),
        1
    );
    assert_eq!(
        std::fs::read_to_string(&curated).unwrap(),
        "# benchmarks\n\nHand-written.\n"
    );
}

fn check_benchmarks(md: &Path) {
    let text = std::fs::read_to_string(md).expect("BENCHMARKS.md written");
    for needle in ["Machine:", "Command:", "Date:", "| scene |", ".png)"] {
        assert!(text.contains(needle), "{} lacks {needle:?}", md.display());
    }
    let chart = image::open(md.with_extension("png")).expect("chart PNG decodes");
    assert!(chart.width() > 100 && chart.height() > 20);
}

#[test]
fn bad_bench_input_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().expect("tempdir");
    for args in [
        vec!["bench", "--tiny", "--scenes", "teapot"],
        vec![
            "bench",
            "--from",
            "/nonexistent/bench.json",
            "--write-benchmarks",
            "x.md",
        ],
    ] {
        let out = gigavox()
            .current_dir(dir.path())
            .args(&args)
            .output()
            .expect("gigavox starts");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}

/// `bench --gpu-only --store S` (what `scripts/gpu.sh` runs on a real GPU): only GPU cases, cold and
/// warm at every size for the sponge and the store, plus the sponge's fractal dive of the mode's frames
/// from a fresh session; the machine names the adapter. Without an adapter it is a one-line exit 2.
#[test]
fn gpu_only_suite_times_the_gpu_cases_the_store_and_the_dive() {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = dir.path().join("sphere.zarr");
    run_ok(
        gigavox()
            .args(["convert", "sphere"])
            .arg(&store)
            .args(["--dims", "40,40,40", "--dtype", "u16"]),
    );
    let out = dir.path().join("results");
    let run = gigavox()
        .args([
            "bench",
            "--tiny",
            "--gpu-only",
            "--scenes",
            "sponge",
            "--store",
        ])
        .arg(&store)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("gigavox starts");
    if !run.status.success() {
        let why = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{why}");
        assert_eq!(why.trim().lines().count(), 1, "{why}");
        if std::env::var("GIGAVOX_REQUIRE_GPU").as_deref() == Ok("1") {
            panic!("GIGAVOX_REQUIRE_GPU=1 but bench --gpu-only failed: {why}");
        }
        eprintln!("note: skipping bench --gpu-only: {}", why.trim());
        return;
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench.json")).expect("bench.json"))
            .expect("bench.json is JSON");
    assert!(
        json["machine"]["gpu_adapter"]
            .as_str()
            .is_some_and(|a| !a.is_empty()),
        "{}",
        json["machine"]
    );
    assert!(json["peers"].as_array().expect("peers").is_empty());
    let cases = json["cases"].as_array().expect("cases");
    assert!(cases.iter().all(|c| c["backend"] == "gpu"), "{cases:?}");
    let has = |scene: &str, cache: &str| {
        cases
            .iter()
            .any(|c| c["scene"] == scene && c["cache"] == cache)
    };
    for scene in ["sponge", "store"] {
        assert!(
            has(scene, "cold") && has(scene, "warm"),
            "{scene}: {cases:?}"
        );
        let cold = cases
            .iter()
            .find(|c| c["scene"] == scene && c["cache"] == "cold")
            .expect("cold case");
        assert_eq!(cold["convergence"], "converged", "{cold}");
    }
    assert!(!has("store", "dive"));
    let dive = cases
        .iter()
        .find(|c| c["scene"] == "sponge" && c["cache"] == "dive")
        .expect("a dive case");
    assert_eq!(dive["runs"], 4, "the tiny dive's frames: {dive}");
    assert!(number(dive, "rays_per_s") > 0.0, "{dive}");
    assert!(
        out.join("images/store_48x40_gpu_phong.png").is_file(),
        "the store's image"
    );
}
