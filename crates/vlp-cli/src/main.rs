//! `vlp`: visible light positioning for robots, on the command line.
//!
//! Output that a program reads goes to stdout; progress and diagnostics go
//! to stderr.

mod calibrate;
mod demo;
mod device;
mod eval;
mod inputs;
mod lamps;
mod locate;
#[cfg(feature = "ros2")]
mod registry;
#[cfg(feature = "ros2")]
mod ros;
mod simulate;
mod survey;
mod track;
mod train;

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
    /// The seed's experiment end to end, simulated: calibration by each method, 432 located frames, the seed's table beside ours.
    Demo(demo::Args),
    /// Render a scenario: rolling-shutter frames of ceiling lamps with their ground truth.
    Simulate(simulate::Args),
    /// Locate the camera in each image from the lamps it sees: one JSON line per image.
    Locate(locate::Args),
    /// Correct a camera file from calibration recordings (rotation, dispersion, joint).
    #[command(subcommand)]
    Calibrate(calibrate::Command),
    /// Score positioning results against a scenario's truth: report and plots (error CDF, histogram, positions).
    Eval(eval::Args),
    /// Learn an LED-ID model for a map and camera from simulated lamps and/or labelled recordings
    Train(train::Args),
    /// Locate a frame sequence and filter it over time: one JSON line per frame with t, source and covariance
    Track(Box<track::Args>),
    /// The lamp map from a drive: every seen lamp's position estimated with the drive's poses (bundle adjustment), written with its sigmas
    Survey(Box<survey::Args>),
    /// The lamp registry and commissioning: check a map for a camera, plan tones, make signed lamp configuration commands
    #[command(subcommand)]
    Lamps(lamps::Command),
    /// ROS 2 nodes over Zenoh (rmw_zenoh): a camera publisher and the locator (feature `ros2`)
    #[cfg(feature = "ros2")]
    #[command(subcommand)]
    Ros(Box<ros::Command>),
    /// The plant's lamp registry for a fleet over Zenoh: serve the map and its hazard notes, change them, follow the versions (feature `ros2`)
    #[cfg(feature = "ros2")]
    #[command(subcommand)]
    Registry(registry::Command),
}

/// Writes a command's result to stdout (diagnostics go to stderr).
pub(crate) fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| anyhow::anyhow!("cannot write to stdout: {e}"))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Locate(args) => locate::run(&args),
        Command::Calibrate(command) => calibrate::run(&command),
        Command::Eval(args) => eval::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Track(args) => track::run(&args),
        Command::Survey(args) => survey::run(&args),
        Command::Lamps(command) => lamps::run(&command),
        #[cfg(feature = "ros2")]
        Command::Ros(command) => ros::run(&command),
        #[cfg(feature = "ros2")]
        Command::Registry(command) => registry::run(&command),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The error and its causes, each once: many of the libraries'
            // errors say their cause in their own message already.
            let mut message = e.to_string();
            for cause in e.chain().skip(1) {
                let cause = cause.to_string();
                if !message.contains(&cause) {
                    message = format!("{message}: {cause}");
                }
            }
            eprintln!("vlp: error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// A terminal bar for each long stage (`vlp demo`, `vlp simulate`).
#[derive(Default)]
struct Bar(std::sync::Mutex<Option<indicatif::ProgressBar>>);

impl vlp_app::Progress for Bar {
    fn begin(&self, what: &str, frames: usize) {
        use indicatif::{ProgressBar, ProgressStyle};
        let b = ProgressBar::new(frames as u64).with_style(
            ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b.set_message(what.to_owned());
        if let Ok(mut bar) = self.0.lock() {
            *bar = Some(b);
        }
    }

    fn frame(&self) {
        if let Ok(bar) = self.0.lock()
            && let Some(b) = bar.as_ref()
        {
            b.inc(1);
        }
    }

    fn end(&self) {
        if let Ok(mut bar) = self.0.lock()
            && let Some(b) = bar.take()
        {
            b.finish_and_clear();
        }
    }
}
