//! The `gigavox` binary. This minimal entry point carries only `convert` and `info`; errors print on one
//! line, with exit code 2 for problems with the user's input (`gigavox_store::Error::is_user_error`) and
//! 1 for anything else.

mod convert;
mod info;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "gigavox",
    version,
    about = "GigaVoxels: ray-guided streaming of sparse voxel volumes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Convert a volume into a gigavox OME-Zarr store.
    Convert(convert::ConvertArgs),
    /// Describe a store.
    Info(info::InfoArgs),
}

/// Exit code for an error: 2 when the user can fix it by changing the input or arguments.
fn exit_code(err: &anyhow::Error) -> i32 {
    match err.downcast_ref::<gigavox_store::Error>() {
        Some(e) if e.is_user_error() => 2,
        _ => 1,
    }
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Convert(args) => convert::run(args),
        Command::Info(args) => info::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {}", format!("{err:#}").replace('\n', " "));
        std::process::exit(exit_code(&err));
    }
}
