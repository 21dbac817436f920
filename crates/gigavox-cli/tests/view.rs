//! `gigavox view`: errors before any window, and the real window under Xvfb (the viewer's converged
//! screenshot equals `gigavox render`; a script's final camera equals the analytic one).
//!
//! The window tests run `xvfb-run -a gigavox view ...`; without xvfb-run they skip with a note unless
//! `GIGAVOX_REQUIRE_XVFB=1`.

use std::path::Path;
use std::process::{Command, Output};

fn gigavox() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gigavox"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn one_line_error(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected exit 2, stderr: {stderr}"
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    stderr
}

#[test]
fn no_display_exits_2_pointing_to_render() {
    let out = gigavox()
        .args(["view", "sponge", "--size", "8x8"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let e = one_line_error(&out);
    assert!(e.contains("no display"), "{e}");
    assert!(
        e.contains("DISPLAY") && e.contains("WAYLAND_DISPLAY"),
        "{e}"
    );
    assert!(e.contains("gigavox render"), "{e}");
}

#[test]
fn bad_input_exits_2_before_any_window() {
    let dir = tempfile::tempdir().unwrap();
    let bad_script = dir.path().join("bad.json");
    std::fs::write(&bad_script, r#"[{"at_frame": 0, "zoom": -2}]"#).unwrap();
    let bad_script = bad_script.to_str().unwrap();
    let missing = dir.path().join("missing.json");
    let missing = missing.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["view", "no-such-scene"], "neither a built-in scene"),
        (&["view", "sponge", "--script", missing], "--script"),
        (
            &["view", "sponge", "--script", bad_script],
            "zoom must be positive",
        ),
        (&["view", "sponge", "--target-fps", "0"], "--target-fps"),
        (&["view", "sponge", "--tf", "nonesuch"], "--tf"),
        (
            &["view", "sponge", "--path", "orbit"],
            "`gigavox render` options",
        ),
        (&["view", "sponge", "--size", "0x5"], "size"),
    ];
    for (args, needle) in cases {
        // A display that does not exist: reaching the window would fail differently (exit 1).
        let out = gigavox()
            .args(*args)
            .env("DISPLAY", ":31999")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        let e = one_line_error(&out);
        assert!(e.contains(needle), "{args:?}: {e}");
    }
}

/// `xvfb-run` on PATH, or `None` after a note (a failure when Xvfb is required).
fn xvfb_run() -> Option<&'static str> {
    let found = Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        return Some("xvfb-run");
    }
    if std::env::var("GIGAVOX_REQUIRE_XVFB").as_deref() == Ok("1") {
        panic!("GIGAVOX_REQUIRE_XVFB=1 but xvfb-run is not installed (apt-get install xvfb)");
    }
    eprintln!("note: skipping the window test: xvfb-run is not installed (apt-get install xvfb)");
    None
}

/// `xvfb-run -a` picks a free display number racily: one virtual server at a time.
static XVFB: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `gigavox view ARGS` in a virtual X server.
fn view_under_xvfb(xvfb: &str, args: &[&str]) -> Output {
    let _one_at_a_time = XVFB.lock().unwrap_or_else(|e| e.into_inner());
    let out = Command::new(xvfb)
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_gigavox"))
        .arg("view")
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "gigavox view {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `gigavox render ARGS -o out`, which must succeed.
fn render_to(args: &[&str], out: &Path) {
    let run = gigavox()
        .arg("render")
        .args(args)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// The CPU–GPU agreement bound the viewer's screenshots are held to: at least 99% of the channels within
/// 1/255 of the reference.
fn assert_agrees(a: &image::RgbaImage, b: &image::RgbaImage, what: &str) {
    assert_eq!(a.dimensions(), b.dimensions(), "{what}");
    let total = a.as_raw().len();
    let close = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .filter(|(x, y)| x.abs_diff(**y) <= 1)
        .count();
    assert!(
        close as f64 >= 0.99 * total as f64,
        "{what}: {close}/{total} channels within 1/255"
    );
}

fn rgba(path: &Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

#[test]
fn converged_view_equals_the_render_of_the_same_camera() {
    let Some(xvfb) = xvfb_run() else { return };
    compare_view_with_render(xvfb, "cpu");
}

#[test]
fn converged_gpu_view_equals_the_gpu_render() {
    let Some(xvfb) = xvfb_run() else { return };
    let probe_png =
        std::env::temp_dir().join(format!("gigavox-view-probe-{}.png", std::process::id()));
    let probe = gigavox()
        .args([
            "render",
            "sphere",
            "--size",
            "4x4",
            "--backend",
            "gpu",
            "--levels",
            "2",
        ])
        .arg("-o")
        .arg(&probe_png)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&probe_png);
    if !probe.status.success() {
        let why = String::from_utf8_lossy(&probe.stderr);
        if std::env::var("GIGAVOX_REQUIRE_GPU").as_deref() == Ok("1") {
            panic!("GIGAVOX_REQUIRE_GPU=1 but the GPU backend failed: {why}");
        }
        eprintln!(
            "note: skipping the GPU viewer test: no adapter ({})",
            why.trim()
        );
        return;
    }
    compare_view_with_render(xvfb, "gpu");
}

/// `view --exit-when-converged --screenshot` and `render` of the same default camera agree within 1/255
/// on at least 99% of the channels.
fn compare_view_with_render(xvfb: &str, backend: &str) {
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("view.png");
    let reference = dir.path().join("render.png");
    let common = ["sponge", "--size", "96x96", "--backend", backend];
    let mut args = common.to_vec();
    args.extend([
        "--exit-when-converged",
        "--max-frames",
        "2000",
        "--screenshot",
        shot.to_str().unwrap(),
    ]);
    view_under_xvfb(xvfb, &args);
    render_to(&common, &reference);
    let (a, b) = (rgba(&shot), rgba(&reference));
    assert_eq!(a.dimensions(), (96, 96));
    let opaque = b.pixels().filter(|p| p[3] > 0).count();
    assert!(opaque > 96 * 96 / 10, "the reference shows the sponge");
    assert_agrees(&a, &b, "the converged view against the render");
}

fn parse_vec3(line: &str, option: &str) -> [f32; 3] {
    let at = line
        .find(&format!("{option} "))
        .unwrap_or_else(|| panic!("{option} in {line}"));
    let value = line[at + option.len() + 1..].split(' ').next().unwrap();
    let v: Vec<f32> = value.split(',').map(|x| x.parse().unwrap()).collect();
    [v[0], v[1], v[2]]
}

/// Plays `script` (JSON steps) in the viewer on a small sphere seen from (0.5, 0.5, 3) towards the
/// centre, up +y, until it converges; returns the final camera's `gigavox render` line. `extra` adds
/// options.
fn final_camera_after_script(xvfb: &str, dir: &Path, script: &str, extra: &[&str]) -> String {
    let path = dir.join("script.json");
    std::fs::write(&path, script).unwrap();
    let mut args = vec![
        "sphere",
        "--size",
        "32x32",
        "--backend",
        "cpu",
        "--levels",
        "3",
        "--spp",
        "1",
        "--eye",
        "0.5,0.5,3",
        "--target",
        "0.5,0.5,0.5",
        "--up",
        "0,1,0",
        "--script",
        path.to_str().unwrap(),
        "--exit-when-converged",
        "--max-frames",
        "500",
    ];
    args.extend_from_slice(extra);
    let out = view_under_xvfb(xvfb, &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    stdout
        .lines()
        .rfind(|l| l.starts_with("gigavox render "))
        .unwrap_or_else(|| panic!("no final camera on stdout: {stdout}"))
        .to_string()
}

#[test]
fn a_scripted_orbit_ends_at_the_analytic_camera_and_records_every_frame() {
    let Some(xvfb) = xvfb_run() else { return };
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("frames.csv");
    let line = final_camera_after_script(
        xvfb,
        dir.path(),
        r#"[{"at_frame": 0, "orbit": [30, 0]}, {"at_frame": 2, "orbit": [60, 0]},
            {"at_frame": 4, "orbit": [0, 20]}, {"at_frame": 6, "zoom": 1.25}]"#,
        &["--record", csv.to_str().unwrap()],
    );
    let line = line.as_str();
    // Yaw 90° about +y takes (0, 0, 2.5) to (2.5, 0, 0); pitch 20° raises it; zoom 1.25 leaves distance 2.
    let (s, c) = 20f32.to_radians().sin_cos();
    let expected = [0.5 + 2.0 * c, 0.5 + 2.0 * s, 0.5];
    let eye = parse_vec3(line, "--eye");
    for i in 0..3 {
        assert!(
            (eye[i] - expected[i]).abs() < 1e-4,
            "{eye:?} vs {expected:?}"
        );
    }
    assert_eq!(parse_vec3(line, "--target"), [0.5, 0.5, 0.5]);
    // Every rendered frame is recorded, numbered by the viewer's frame counter.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("frame,seconds,"));
    let frames: Vec<u32> = lines
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(frames.len() >= 7, "{frames:?}");
    assert!(frames.windows(2).all(|w| w[0] < w[1]), "{frames:?}");
    assert_eq!(frames[0], 0);
}

#[test]
fn a_scripted_fly_through_ends_at_the_analytic_camera() {
    let Some(xvfb) = xvfb_run() else { return };
    let dir = tempfile::tempdir().unwrap();
    // Fly mode on, forward 1 and up 0.25 (looking down −z with up +y), then turn 90° left and fly 0.5.
    let line = final_camera_after_script(
        xvfb,
        dir.path(),
        r#"[{"at_frame": 0, "key": "F"}, {"at_frame": 1, "fly": [1, 0, 0.25]},
            {"at_frame": 3, "look": [90, 0]}, {"at_frame": 5, "fly": [0.5, 0, 0]}]"#,
        &[],
    );
    let line = line.as_str();
    // After the first flight the eye is (0.5, 0.75, 2) looking at (0.5, 0.75, −0.5); turning left faces −x
    // at distance 2.5, and flying 0.5 moves both along −x.
    let close = |a: [f32; 3], b: [f32; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-4);
    let (eye, target) = (parse_vec3(line, "--eye"), parse_vec3(line, "--target"));
    assert!(close(eye, [0.0, 0.75, 2.0]), "{eye:?}");
    assert!(close(target, [-2.5, 0.75, 2.0]), "{target:?}");
}

/// The columns `name` of a frames.csv, one value per frame.
fn csv_column(text: &str, name: &str) -> Vec<f64> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    lines
        .map(|l| l.split(',').nth(at).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn no_frame_waits_for_a_slow_producer_and_the_view_still_converges() {
    let Some(xvfb) = xvfb_run() else { return };
    // Every brick takes 200 ms (a slow disk or network); an interactive frame that waited for one would
    // take at least that long. (200 rather than 50 ms leaves a debug build's frames room on a noisy
    // machine.) The camera orbits for 30 frames while the bricks stream, then stops and converges.
    const LATENCY_MS: f64 = 200.0;
    const MOVES: usize = 30;
    let dir = tempfile::tempdir().unwrap();
    let (shot, reference, csv, script) = (
        dir.path().join("view.png"),
        dir.path().join("render.png"),
        dir.path().join("frames.csv"),
        dir.path().join("script.json"),
    );
    let steps: Vec<String> = (0..MOVES)
        .map(|i| format!(r#"{{"at_frame": {i}, "orbit": [1, 0]}}"#))
        .collect();
    std::fs::write(&script, format!("[{}]", steps.join(","))).unwrap();
    let args = [
        "sponge",
        "--size",
        "96x96",
        "--backend",
        "cpu",
        "--spp",
        "1",
        "--producer-latency",
        "200",
        "--producer-threads",
        "2",
        "--script",
        script.to_str().unwrap(),
        "--exit-when-converged",
        "--max-frames",
        "100000",
        "--screenshot",
        shot.to_str().unwrap(),
        "--record",
        csv.to_str().unwrap(),
    ];
    let out = view_under_xvfb(xvfb, &args);
    let text = std::fs::read_to_string(&csv).unwrap();
    let still = csv_column(&text, "still");
    let seconds = csv_column(&text, "seconds");
    let produced = csv_column(&text, "bricks_produced");
    let moving: Vec<f64> = seconds
        .iter()
        .zip(&still)
        .filter(|(_, s)| **s == 0.0)
        .map(|(t, _)| *t)
        .collect();
    assert!(moving.len() >= MOVES, "{} interactive frames", moving.len());
    let slowest = moving.iter().copied().fold(0.0, f64::max);
    assert!(
        slowest * 1e3 < LATENCY_MS,
        "an interactive frame took {:.0} ms: it waited for the producer",
        slowest * 1e3
    );
    let while_moving: f64 = produced
        .iter()
        .zip(&still)
        .filter(|(_, s)| **s == 0.0)
        .map(|(b, _)| *b)
        .sum();
    assert!(
        while_moving >= 2.0,
        "bricks arrived while the camera moved ({while_moving})"
    );
    // The final camera as a render command: the converged view equals `gigavox render` of it.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .rfind(|l| l.starts_with("gigavox render "))
        .expect("the final camera");
    let camera: Vec<&str> = line.split(' ').skip(2).collect();
    render_to(&camera, &reference);
    assert_agrees(
        &rgba(&shot),
        &rgba(&reference),
        "converged through the slow producer, against the render",
    );
}
