//! uavtrack: detect, verify and track drones in thermal-infrared and RGB video.
//!
//! One per-stream [`pipeline`] (source -> detector -> tracker -> result) serves the CLI and the
//! server. Algorithm code is pure; I/O lives in [`source`], the server and the CLI writers.

pub mod appearance;
pub mod cli;
pub mod config;
pub mod core;
pub mod deblur;
pub mod detect;
pub mod eval;
pub mod motion;
pub mod pipeline;
#[cfg(feature = "server")]
pub mod server;
pub mod soar;
pub mod source;
pub mod track;
pub mod verify;
