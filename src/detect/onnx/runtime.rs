//! Finding and loading the ONNX Runtime shared library (`ort` with `load-dynamic`), once per
//! process.
//!
//! Lookup order:
//! 1. `ORT_DYLIB_PATH`, when set (a file; an error if it is not there, since it was asked for);
//! 2. the project-local wheel `scripts/setup.sh` installs: `.onnxruntime/onnxruntime/capi/`
//!    under the current folder, then under the source tree this binary was built from;
//! 3. an `onnxruntime` wheel in python3's site-packages (`site.getsitepackages()` and the user
//!    site), then a few common site-packages folders.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::Session;
use serde::de::DeserializeOwned;

use crate::config::OnnxConfig;

/// Folder (relative to the project root) that `scripts/setup.sh` installs the wheel into.
pub const LOCAL_DIR: &str = ".onnxruntime";

/// The wheel `scripts/setup.sh` installs; with the `api-31` feature `ort` needs ONNX Runtime >= 1.31.
pub const WHEEL: &str = "onnxruntime==1.32.0";

fn install_hint() -> String {
    format!(
        "install it with `bash scripts/setup.sh` (runs `python3 -m pip install --no-deps --target \
         {LOCAL_DIR} {WHEEL}` in the project folder), or point ORT_DYLIB_PATH at a \
         libonnxruntime.so"
    )
}

/// Library files in a wheel's `onnxruntime/capi` folder, newest version first.
fn libraries_in(capi: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(capi) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so")
                    || (n.starts_with("libonnxruntime.") && n.ends_with(".dylib"))
                    || n == "onnxruntime.dll"
            })
        })
        .collect();
    // `libonnxruntime.so.1.32.0` sorts after `libonnxruntime.so`; prefer the versioned file.
    found.sort();
    found.reverse();
    found
}

fn python_site_dirs() -> Vec<PathBuf> {
    let script =
        "import site,sys\nfor p in site.getsitepackages()+[site.getusersitepackages()]: print(p)";
    let mut dirs: Vec<PathBuf> = std::process::Command::new("python3")
        .args(["-c", script])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .map(PathBuf::from)
                .collect()
        })
        .unwrap_or_default();
    // Without a python3 on PATH: the usual Debian and pip locations.
    for root in ["/usr/lib", "/usr/local/lib"] {
        if let Ok(entries) = std::fs::read_dir(root) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with("python3") {
                    for sub in ["site-packages", "dist-packages"] {
                        dirs.push(e.path().join(sub));
                    }
                }
            }
        }
    }
    dirs
}

/// Every library found in the project-local folders and site-packages, in lookup order
/// (`ORT_DYLIB_PATH` is handled by [`find_library`]).
pub fn library_candidates() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        roots.push(cwd.join(LOCAL_DIR));
    }
    roots.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(LOCAL_DIR));
    roots.extend(python_site_dirs());
    let mut out = Vec::new();
    for root in roots {
        for lib in libraries_in(&root.join("onnxruntime").join("capi")) {
            if !out.contains(&lib) {
                out.push(lib);
            }
        }
    }
    out
}

/// The libraries to try, in order, or an error that says where it looked and how to install it.
pub fn find_library() -> Result<Vec<PathBuf>, String> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(vec![p])
        } else {
            Err(format!(
                "ORT_DYLIB_PATH is set to {} but no such file exists; {}",
                p.display(),
                install_hint()
            ))
        };
    }
    let found = library_candidates();
    if found.is_empty() {
        let cwd = std::env::current_dir()
            .map(|c| c.join(LOCAL_DIR).display().to_string())
            .unwrap_or_else(|_| LOCAL_DIR.into());
        return Err(format!(
            "ONNX Runtime library not found (looked at ORT_DYLIB_PATH, {cwd}, {}, and python3's \
             site-packages for onnxruntime/capi/libonnxruntime.so*); {}",
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(LOCAL_DIR)
                .display(),
            install_hint()
        ));
    }
    Ok(found)
}

struct Loaded {
    env: Environment,
    library: PathBuf,
}

static RUNTIME: OnceLock<Result<Loaded, String>> = OnceLock::new();

/// The process's ONNX Runtime environment (ONNX Runtime allows one per process), loading the
/// library on first use. A failure is remembered: every later call reports the same error.
pub fn environment() -> Result<&'static Environment, String> {
    RUNTIME
        .get_or_init(load)
        .as_ref()
        .map(|l| &l.env)
        .map_err(Clone::clone)
}

/// The library the environment was loaded from, once loaded.
pub fn loaded_library() -> Option<&'static Path> {
    RUNTIME
        .get()
        .and_then(|r| r.as_ref().ok())
        .map(|l| l.library.as_path())
}

fn load() -> Result<Loaded, String> {
    let candidates = find_library()?;
    let mut errors = Vec::new();
    for path in candidates {
        // Absolute paths: ort resolves relative ones against the executable's folder.
        let path = std::fs::canonicalize(&path).unwrap_or(path);
        match ort::init_from(&path) {
            Ok(builder) => {
                let env = builder
                    .with_name("uavtrack")
                    .with_telemetry(false)
                    .build()
                    .map_err(|e| format!("{}: cannot start ONNX Runtime: {e}", path.display()))?;
                tracing::info!("ONNX Runtime loaded from {}", path.display());
                return Ok(Loaded { env, library: path });
            }
            Err(e) => errors.push(format!("{}: {e}", path.display())),
        }
    }
    Err(format!(
        "no usable ONNX Runtime library ({}); {}",
        errors.join("; "),
        install_hint()
    ))
}

/// `NAME.onnx` of the model folders: the small models a stream's config names by NAME (SOAR
/// policies, appearance embedders). `what` ("policy", "embedder") words the error, which names
/// no path.
pub fn find_named(name: &str, onnx: &OnnxConfig, what: &str) -> Result<PathBuf, String> {
    onnx.model_dirs()
        .into_iter()
        .map(|d| d.join(format!("{name}.onnx")))
        .find(|p| p.is_file())
        .ok_or_else(|| format!("no such {what} in the models folder"))
}

/// A small model and its card (`NAME.toml` beside `NAME.onnx`, parsed as `T`), run on one
/// thread. `what` words the errors, which name no path.
pub fn load_with_card<T: DeserializeOwned>(
    path: &Path,
    what: &str,
) -> Result<(T, Session), String> {
    let text = std::fs::read_to_string(path.with_extension("toml"))
        .map_err(|_| format!("the {what} has no card (NAME.toml beside NAME.onnx)"))?;
    let card: T = toml::from_str(&text).map_err(|e| format!("its card does not parse: {e}"))?;
    let session = Session::builder(environment()?)
        .map_err(|e| e.to_string())?
        .with_intra_threads(1)
        .map_err(|e| e.to_string())?
        .commit_from_file(path)
        .map_err(|e| format!("ONNX Runtime cannot load it: {e}"))?;
    Ok((card, session))
}
