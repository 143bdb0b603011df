//! `vlp`: visible light positioning for robots, on the command line.
//!
//! Output that a program reads goes to stdout; progress and diagnostics go
//! to stderr.

mod locate;
mod simulate;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "vlp",
    version,
    about = "Camera-based visible light positioning for mobile robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scenario: rolling-shutter frames of ceiling lamps with their ground truth.
    Simulate(simulate::Args),
    /// Locate the camera in each image from the lamps it sees: one JSON line per image.
    Locate(locate::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(&args),
        Command::Locate(args) => locate::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vlp: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
