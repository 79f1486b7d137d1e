//! The command line: one module per subcommand, all on the same library pipeline.

pub mod deblur;
pub mod demo;
pub mod detect;
pub mod eval;
pub mod gmc;
#[cfg(feature = "server")]
pub mod replay;
#[cfg(feature = "server")]
pub mod serve;
pub mod simulate;
pub mod soar;
pub mod track;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::config::Config;

#[derive(Debug, Parser)]
#[command(
    name = "uavtrack",
    version,
    about = "Detect, verify and track drones in thermal video"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Track the target through videos or image folders and write one result per sequence.
    Track(track::TrackArgs),
    /// Run a detector over videos or image folders and write its raw detections per sequence.
    Detect(detect::DetectArgs),
    /// Score tracker output against labels.
    Eval(eval::EvalArgs),
    /// Make replay detections from labels with a detector's typical errors.
    SimulateDetections(simulate::SimulateArgs),
    /// Estimate the camera motion between two images (the pipeline's `gmc_method`).
    Gmc(gmc::GmcArgs),
    /// Restore one image blurred by a known camera motion (the pipeline's Richardson-Lucy).
    Deblur(deblur::DeblurArgs),
    /// Run the whole pipeline on a generated clip and score it.
    Demo(demo::DemoArgs),
    /// Adaptive input resolution (SOAR): collect the offline data its policies learn from.
    Soar(soar::SoarArgs),
    /// Run the HTTP/WebSocket service (ingest, live events, metrics, web page).
    #[cfg(feature = "server")]
    Serve(serve::ServeArgs),
    /// Push a video or image folder to a running service at its native frame rate.
    #[cfg(feature = "server")]
    Replay(replay::ReplayArgs),
}

/// `--config FILE` and `--set key=value`, shared by every subcommand that runs the pipeline.
#[derive(Debug, Clone, Args)]
pub struct ConfigArgs {
    /// TOML file merged over the bundled defaults (config/default.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one key, e.g. --set mdtc.det_thresh=0.3 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

impl ConfigArgs {
    pub fn load(&self) -> anyhow::Result<Config> {
        Ok(Config::load(self.config.as_deref(), &self.sets)?)
    }
}

/// Runs the parsed command; the process exit code is the returned value.
pub fn run(cli: Cli) -> anyhow::Result<std::process::ExitCode> {
    match cli.command {
        Command::Track(args) => track::run(&args),
        Command::Detect(args) => detect::run(&args),
        Command::Eval(args) => eval::run(args),
        Command::SimulateDetections(args) => simulate::run(&args),
        Command::Gmc(args) => gmc::run(&args),
        Command::Deblur(args) => deblur::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Soar(args) => soar::run(&args),
        #[cfg(feature = "server")]
        Command::Serve(args) => serve::run(&args),
        #[cfg(feature = "server")]
        Command::Replay(args) => replay::run(&args),
    }
}
