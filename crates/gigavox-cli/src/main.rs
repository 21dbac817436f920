//! The `gigavox` command: render, view, convert, info, bench, serve.
//!
//! Errors: anything wrong with what the user gave (arguments, files, values) is a [`UserError`] and exits
//! with code 2 after one line on stderr; other failures exit with 1 ([`error`]).

use gigavox::options::parse as args;
mod convert;
mod error;
mod info;
mod output;
mod render;
mod scene;
mod serve;
mod setup;
mod view;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use error::UserError;
use error::exit_code;

#[derive(Debug, Parser)]
#[command(
    name = "gigavox",
    version,
    about = "GigaVoxels: ray-guided streaming rendering of huge voxel volumes",
    long_about = "gigavox renders voxel volumes far larger than memory as an N³-tree of mipmapped bricks. Rays \
                  pick the level of detail their pixel needs, report the bricks they miss, and a cache \
                  manager produces those (from memory, files or procedures) into fixed-size pools; a still \
                  image repeats passes until nothing is missing.\n\nWith no arguments, `gigavox` renders the \
                  built-in Menger sponge (19683³ virtual voxels) to gigavox.png."
)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Without a subcommand, gigavox takes `render`'s arguments.
    #[command(flatten)]
    render: Box<render::RenderArgs>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Render a still image (converged to full detail) or a camera path.
    Render(Box<render::RenderArgs>),
    /// Fly through a volume in a window while the rays stream it: the same sources and options as
    /// `render`, a transfer-function editor and a live cache HUD (needs a display; see `render` without).
    View(Box<view::ViewArgs>),
    /// Convert a volume (raw, NRRD, NIfTI, DICOM series, TIFF stack, .npy, OME-Zarr) into a sharded
    /// OME-Zarr multiscale store with per-brick statistics, streaming: the volume is never held whole.
    Convert(convert::ConvertArgs),
    /// Describe a store: levels, dims, dtype, spacing, bricks, empty/constant fractions, bytes on disk.
    Info(info::InfoArgs),
    /// Run the fixed benchmark suite (gigavox cold/warm, the dense baseline, VTK and vdb_render when
    /// installed) and write bench.json, a Markdown table and side-by-side images.
    Bench(gigavox_bench::BenchArgs),
    /// Serve the web viewer (at /, built by web/build.sh) and stores over HTTP (byte ranges, CORS; this
    /// machine only unless --bind says otherwise), so that a browser, or `gigavox render|view
    /// http://HOST:PORT/NAME` on another machine, streams them.
    Serve(serve::ServeArgs),
}

/// Keeps the GPU probe's stderr to gigavox's own lines. Mesa's Vulkan device-select layer (an implicit
/// layer that every Mesa install enables, `VK_LAYER_MESA_device_select`) connects to the Wayland display
/// while adapters are enumerated, to find the compositor's GPU; without `XDG_RUNTIME_DIR` (containers,
/// cron, CI, `sudo`) libwayland then prints `error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment.` once per enumeration. Without a runtime dir there is no compositor to ask, and gigavox
/// ranks adapters itself, so in that case the layer is switched off with its documented switch,
/// `NODEVICE_SELECT=1` — unless the user steers it (`MESA_VK_DEVICE_SELECT`, `DRI_PRIME`).
#[allow(unsafe_code)]
fn quiet_vulkan_probe() {
    let unset = |key: &str| std::env::var_os(key).is_none_or(|v| v.is_empty());
    if unset("XDG_RUNTIME_DIR")
        && unset("NODEVICE_SELECT")
        && unset("MESA_VK_DEVICE_SELECT")
        && unset("DRI_PRIME")
    {
        // SAFETY: called first thing in `main`, before any other thread exists, so nothing can read
        // the environment while it changes.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

/// Output piped into a reader that stops early (`gigavox info s.zarr | head -3`) closes stdout, and the
/// next `println!` panics. That is no error of gigavox's: end quietly, as `head` expects of a program
/// whose reader left.
fn quiet_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.starts_with("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info)
    }));
}

fn main() -> ExitCode {
    quiet_vulkan_probe();
    quiet_broken_pipe();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version go to stdout as clap formats them; a usage error is one line and exit 2.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let rendered = e.to_string();
            let first = rendered
                .lines()
                .next()
                .unwrap_or("invalid arguments")
                .trim_start_matches("error: ");
            eprintln!("gigavox: error: {first} (see gigavox --help)");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Some(Command::Render(args)) => render::run(*args),
        Some(Command::View(args)) => view::run(*args),
        Some(Command::Convert(args)) => convert::run(args),
        Some(Command::Info(args)) => info::run(args),
        Some(Command::Bench(args)) => gigavox_bench::run(args),
        Some(Command::Serve(args)) => serve::run(args),
        None => render::run(*cli.render),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gigavox: error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(exit_code(&e))
        }
    }
}
