//! Running the `gigavox` binary from the integration tests, as a user would in `dir`.

use std::path::Path;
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
