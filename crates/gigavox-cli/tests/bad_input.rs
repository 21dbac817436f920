//! Every bad input makes `gigavox convert`/`info` exit 2 with a one-line message and leave no output
//! (not even a partial folder).

#[path = "../../gigavox-store/tests/common/files.rs"]
mod files;

use std::path::Path;
use std::process::Command;

/// Runs the binary in `dir`, asserts exit 2, one stderr line, and nothing left but `keep` files.
fn fails(dir: &Path, args: &[&str], needle: &str) {
    let before: Vec<_> = list(dir);
    let out = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run gigavox");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {stderr}"
    );
    assert!(
        stderr.contains(needle),
        "{args:?}: {stderr:?} lacks {needle:?}"
    );
    assert_eq!(list(dir), before, "{args:?} left files behind");
}

fn list(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("list")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn raw_size_and_missing_options() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    std::fs::write(d.join("short.raw"), vec![0u8; 999]).expect("write");
    std::fs::write(d.join("long.raw"), vec![0u8; 1001]).expect("write");
    let dims = ["--dims", "10,10,10", "--dtype", "u8"];
    fails(
        d,
        &[&["convert", "short.raw", "o.zarr"][..], &dims].concat(),
        "999 bytes",
    );
    fails(
        d,
        &[&["convert", "long.raw", "o.zarr"][..], &dims].concat(),
        "1001 bytes",
    );
    fails(
        d,
        &["convert", "short.raw", "o.zarr", "--dtype", "u8"],
        "--dims",
    );
    fails(
        d,
        &["convert", "short.raw", "o.zarr", "--dims", "10,10,10"],
        "--dtype",
    );
    // Truncated gzip: the error comes mid-stream, after the partial store was started.
    let payload: Vec<u8> = (0..100_000u32).map(|i| (i * 7 % 251) as u8).collect();
    let gz = files::gzip(&payload);
    std::fs::write(d.join("cut.raw.gz"), &gz[..gz.len() / 2]).expect("write");
    fails(
        d,
        &[
            "convert",
            "cut.raw.gz",
            "o.zarr",
            "--dims",
            "100,100,10",
            "--dtype",
            "u8",
        ],
        "cut.raw.gz",
    );
}

#[test]
fn bad_headers() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    std::fs::write(d.join("bad.nrrd"), b"NOTNRRD\nfoo: bar\n\n").expect("write");
    fails(d, &["convert", "bad.nrrd", "o.zarr"], "not a NRRD");
    files::nrrd(
        &d.join("bz.nrrd"),
        "type: short\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\nendian: little\n",
        &[0; 16],
    );
    fails(d, &["convert", "bz.nrrd", "o.zarr"], "bzip2");
    files::nrrd(
        &d.join("d4.nrrd"),
        "type: short\ndimension: 4\nsizes: 2 2 2 2\nencoding: raw\nendian: little\n",
        &[0; 32],
    );
    fails(d, &["convert", "d4.nrrd", "o.zarr"], "dimension 4");
    std::fs::write(d.join("bad.nii"), vec![7u8; 400]).expect("write");
    fails(d, &["convert", "bad.nii", "o.zarr"], "sizeof_hdr");
    files::nifti(
        &d.join("rgb.nii"),
        (128, 24),
        [2, 2, 2],
        [1.0; 3],
        (0.0, 0.0),
        &[0; 24],
    );
    fails(d, &["convert", "rgb.nii", "o.zarr"], "datatype code 128");
    files::nifti(
        &d.join("i32.nii"),
        (8, 32),
        [2, 2, 2],
        [1.0; 3],
        (0.0, 0.0),
        &[0; 32],
    );
    fails(d, &["convert", "i32.nii", "o.zarr"], "I32");
}

#[test]
fn tiff_and_dicom_stacks() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    files::tiff_folder(
        &d.join("tif"),
        &[([4, 4], vec![1; 16]), ([5, 4], vec![1; 20])],
    );
    fails(d, &["convert", "tif", "o.zarr"], "5x4");
    let mixed = d.join("mixed");
    std::fs::create_dir(&mixed).expect("mkdir");
    files::dicom_slice(
        &mixed.join("a.dcm"),
        "1.2.3",
        [4, 4],
        0.0,
        1.0,
        0.0,
        &[0; 16],
    );
    files::dicom_slice(
        &mixed.join("b.dcm"),
        "1.2.4",
        [4, 4],
        1.0,
        1.0,
        0.0,
        &[0; 16],
    );
    fails(d, &["convert", "mixed", "o.zarr"], "mixed series");
    let gap = d.join("gap");
    std::fs::create_dir(&gap).expect("mkdir");
    for (i, z) in [0.0, 1.0, 2.0, 4.0].iter().enumerate() {
        files::dicom_slice(
            &gap.join(format!("{i}.dcm")),
            "1.2.3",
            [4, 4],
            *z,
            1.0,
            0.0,
            &[0; 16],
        );
    }
    fails(d, &["convert", "gap", "o.zarr"], "missing slice");
}

#[test]
fn unreachable_url_and_existing_output() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    // A port nothing listens on: bind, read the port, close.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let url = format!("http://127.0.0.1:{port}/x.zarr");
    fails(d, &["info", &url], "cannot reach");
    std::fs::write(d.join("v.raw"), vec![0u8; 8]).expect("write");
    std::fs::create_dir(d.join("o.zarr")).expect("mkdir");
    fails(
        d,
        &[
            "convert", "v.raw", "o.zarr", "--dims", "2,2,2", "--dtype", "u8",
        ],
        "already exists",
    );
}

/// A URL scheme gigavox does not serve is refused, never taken for a local folder named `s3:`; a unit
/// or a display window that does not parse is a usage error.
#[test]
fn unserved_schemes_units_and_windows() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    std::fs::write(d.join("v.raw"), vec![0u8; 8]).expect("write");
    let raw = ["convert", "v.raw", "--dims", "2,2,2", "--dtype", "u8"];
    fails(
        d,
        &[&raw[..], &["s3://bucket/x.zarr"]].concat(),
        "s3:// is not one of them",
    );
    fails(
        d,
        &["convert", "gs://b/v.raw", "o.zarr"],
        "gs:// is not one of them",
    );
    for command in ["render", "info"] {
        fails(
            d,
            &[command, "s3://bucket/x.zarr"],
            "s3:// is not one of them",
        );
    }
    let out = [&raw[..], &["o.zarr"]].concat();
    fails(
        d,
        &[&out[..], &["--unit", "furlong"]].concat(),
        "unknown unit",
    );
    fails(d, &[&out[..], &["--window", "5,1"]].concat(), "LO < HI");
    fails(d, &[&out[..], &["--window", "a,b"]].concat(), "--window");
}

#[test]
fn convert_then_info_succeeds() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    std::fs::write(
        d.join("v.raw"),
        (0..4096u32).map(|i| (i % 256) as u8).collect::<Vec<_>>(),
    )
    .expect("write");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_gigavox"))
            .current_dir(d)
            .args(args)
            .output()
            .expect("run")
    };
    let c = run(&[
        "convert",
        "v.raw",
        "o.zarr",
        "--dims",
        "16,16,16",
        "--dtype",
        "u8",
        "--brick",
        "8",
        "--spacing",
        "1,1,2",
        "--unit",
        "um",
        "--window",
        "-10,200",
    ]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let i = run(&["info", "o.zarr"]);
    let text = String::from_utf8_lossy(&i.stdout);
    assert!(i.status.success());
    assert!(
        text.contains("16 x 16 x 16")
            && text.contains("[1.0, 1.0, 2.0] micrometer")
            && text.contains("window     [-10, 200]"),
        "{text}"
    );
    assert_eq!(list(d), vec!["o.zarr".to_owned(), "v.raw".to_owned()]);
}

/// An output that cannot be written is a user error found before any work: exit 2, one line (so not
/// even the banner a render prints when it starts), and nothing written.
#[test]
fn unwritable_render_outputs_fail_before_rendering() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    std::fs::create_dir(d.join("adir")).expect("mkdir");
    std::fs::write(d.join("afile"), b"x").expect("write");
    let scene = [
        "render", "noise", "--levels", "3", "--brick", "8", "--size", "16x16",
    ];
    let cases: [(&[&str], &str); 9] = [
        (
            &["-o", "no-such-folder/x.png"],
            "no-such-folder does not exist",
        ),
        (&["-o", "adir"], "is a folder"),
        (&["-o", "afile/x.png"], "afile is not a folder"),
        (&["-o", "ok.png", "--depth", "no-such/d.png"], "--depth"),
        (&["-o", "ok.png", "--stats", "no-such/s.json"], "--stats"),
        (
            &["-o", "ok.png", "--stats", "adir"],
            "--stats adir: is a folder",
        ),
        (
            &["-o", "ok.png", "--progressive", "afile"],
            "--progressive afile: is a file",
        ),
        (
            &["-o", "ok.png", "--progressive", "afile/passes/p"],
            "afile is a file",
        ),
        (
            &["--path", "orbit", "--frames", "2", "--out-dir", "afile"],
            "--out-dir afile",
        ),
    ];
    for (extra, needle) in cases {
        fails(d, &[&scene[..], extra].concat(), needle);
    }
    // The check itself leaves nothing: a good output folder that does not exist yet is fine and is
    // only created by the render.
    let out = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .current_dir(d)
        .args([&scene[..], &["--progressive", "new/passes", "-o", "ok.png"]].concat())
        .env("XDG_RUNTIME_DIR", d)
        .output()
        .expect("run gigavox");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(d.join("ok.png").is_file(), "{:?}", list(d));
    assert!(
        list(&d.join("new/passes"))
            .iter()
            .any(|f| f.ends_with(".png")),
        "passes written into the folder the render created"
    );
    assert!(
        !list(d).iter().any(|f| f.contains("probe")),
        "{:?}",
        list(d)
    );
}

/// A reader that leaves early (`gigavox info s.zarr | head -1`) is no error: no panic, exit 0.
#[test]
fn a_closed_stdout_ends_quietly() {
    let t = tempfile::tempdir().expect("tempdir");
    let d = t.path();
    std::fs::write(d.join("v.raw"), vec![7u8; 4096]).expect("write");
    let c = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .current_dir(d)
        .args([
            "convert", "v.raw", "o.zarr", "--dims", "16,16,16", "--dtype", "u8",
        ])
        .output()
        .expect("convert");
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let mut child = Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .current_dir(d)
        .args(["info", "o.zarr"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("info");
    drop(child.stdout.take()); // the reader leaves before the first line
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && !stderr.contains("panicked"),
        "{:?}: {stderr}",
        out.status
    );
}
