//! Running the `gigavox` binary from the integration tests, as a user would in `dir`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the binary with `args` in `dir` (Mesa's runtime-dir warning silenced, so stderr is gigavox's).
pub fn gigavox(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gigavox"))
        .args(args)
        .current_dir(dir)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .expect("the binary runs")
}

/// Runs the binary and asserts it succeeded (its stderr on failure).
#[allow(dead_code)] // not every test file checks success this way
pub fn gigavox_ok(args: &[&str], dir: &Path) -> Output {
    let out = gigavox(args, dir);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A fresh folder per call (tests run in parallel threads of one process).
#[allow(dead_code)] // not every test file makes folders this way
pub fn scratch(name: &str) -> PathBuf {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("gigavox-cli-{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Exit code 2, exactly one line on stderr mentioning `needle`, and nothing written (run in a fresh
/// [`scratch`] folder).
#[allow(dead_code)] // not every test file checks refusals this way
pub fn assert_user_error(args: &[&str], needle: &str) {
    let dir = scratch("bad");
    let out = gigavox(args, &dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: stderr {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: one line expected, got {lines:?}");
    assert!(
        stderr.contains(needle),
        "{args:?}: {stderr:?} lacks {needle:?}"
    );
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert!(leftovers.is_empty(), "{args:?} left {leftovers:?}");
}
