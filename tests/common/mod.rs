//! Helpers shared by the integration tests (`mod common;`).
#![allow(dead_code)] // each test crate uses its own subset

use std::path::{Path, PathBuf};

/// The shared data folder: `$UAVTRACK_SHARED`, else `<crate root>/../shared`.
///
/// Absent: prints a loud `SKIPPED` line and returns `None`, so a checkout without the data still
/// passes; under `CI=true` it panics instead, so CI can never skip silently.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("UAVTRACK_SHARED") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"),
    };
    if dir.is_dir() {
        return Some(dir);
    }
    let message = format!(
        "shared data not found at {} (set UAVTRACK_SHARED to the shared folder)",
        dir.display()
    );
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{message}, and CI=true forbids skipping");
    }
    eprintln!("SKIPPED: {message}");
    None
}

/// A path inside the shared folder, `None` (after the `SKIPPED` line) when it is not there.
pub fn shared_path(relative: &str) -> Option<PathBuf> {
    let path = shared_dir()?.join(relative);
    if path.exists() {
        return Some(path);
    }
    let message = format!("shared data not found: {}", path.display());
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{message}, and CI=true forbids skipping");
    }
    eprintln!("SKIPPED: {message}");
    None
}

/// Whether ffmpeg and ffprobe are on PATH; when not, prints `SKIPPED` (panics under `CI=true`).
pub fn have_ffmpeg() -> bool {
    have_tools(
        &[("ffmpeg", "-version"), ("ffprobe", "-version")],
        "ffmpeg/ffprobe not found on PATH (bash scripts/setup.sh installs them)",
    )
}

/// Whether each `(program, version flag)` runs; when not, prints `SKIPPED: {missing}` (panics
/// under `CI=true`, since `scripts/setup.sh` installs what the tests use).
pub fn have_tools(tools: &[(&str, &str)], missing: &str) -> bool {
    let found = tools.iter().all(|(p, flag)| {
        std::process::Command::new(p)
            .arg(flag)
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if !found {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{missing}, and CI=true forbids skipping");
        }
        eprintln!("SKIPPED: {missing}");
    }
    found
}

/// Whether the ONNX Runtime library can be found (see `uavtrack::detect::onnx::runtime`); when
/// not, prints `SKIPPED` (panics under `CI=true`, since `scripts/setup.sh` installs it).
pub fn have_onnxruntime() -> bool {
    match uavtrack::detect::onnx::runtime::find_library() {
        Ok(_) => true,
        Err(message) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("{message}, and CI=true forbids skipping");
            }
            eprintln!("SKIPPED: {message}");
            false
        }
    }
}

/// A file of `tests/fixtures/onnx/` (synthetic models made by `make_fixtures.py`).
pub fn onnx_fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/onnx")
        .join(name)
}

pub mod server;
