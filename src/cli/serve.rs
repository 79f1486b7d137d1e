//! `uavtrack serve`: the service on the config's `[server]` section, until SIGINT/SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::ConfigArgs;
use crate::server::Server;

#[derive(Debug, Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Listen address (overrides server.bind), e.g. 127.0.0.1:8080.
    #[arg(long, value_name = "HOST:PORT")]
    pub bind: Option<String>,
    /// Also create a stream `demo` so the web page has something to show: a real thermal video of
    /// the shared data (`$UAVTRACK_SHARED/data/ir-drone/val/IR_DRONE_054.mp4`) through the default
    /// detector, looped in real time; without those, a generated clip with simulated detections.
    #[arg(long)]
    pub demo: bool,
    /// Folder for the demo clip.
    #[arg(long, default_value = "out/serve-demo", value_name = "DIR")]
    pub demo_dir: PathBuf,
}

pub fn run(args: &ServeArgs) -> anyhow::Result<ExitCode> {
    let mut config = args.config.load()?;
    if let Some(b) = &args.bind {
        config.server.bind = b.clone();
    }
    if args.demo {
        std::fs::create_dir_all(&args.demo_dir)
            .with_context(|| format!("cannot create {}", args.demo_dir.display()))?;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async move {
        let server = Server::start(config.clone()).await?;
        eprintln!(
            "uavtrack serving on {} (web page at {}/, metrics at {}/metrics); Ctrl-C stops",
            server.url(),
            server.url(),
            server
                .metrics_addr
                .map_or(server.url(), |a| format!("http://{a}"))
        );
        if args.demo {
            let what = start_demo(&server, &config, &args.demo_dir).await?;
            eprintln!(
                "demo stream `demo` running ({what}): open {}/?stream=demo",
                server.url()
            );
        }
        shutdown_signal().await;
        eprintln!("shutting down: finishing accepted frames, closing sockets");
        server.shutdown().await?;
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(ExitCode::SUCCESS)
}

/// The real video the demo stream shows, relative to the shared data.
const DEMO_VIDEO: &str = "data/ir-drone/val/IR_DRONE_054.mp4";

/// Creates the `demo` stream as the operator's own (like a `[[streams]]` entry: its source is not
/// added to what clients may open); says what it shows.
async fn start_demo(
    server: &Server,
    config: &crate::config::Config,
    dir: &std::path::Path,
) -> anyhow::Result<String> {
    let operator = crate::server::streams::Creation {
        declared: true,
        resume: None,
    };
    let video = crate::config::shared_dir().join(DEMO_VIDEO);
    let detector = &config.server.default_detector;
    if video.is_file() && !detector.is_empty() {
        let body = json!({
            "id": "demo",
            "name": "IR_DRONE_054",
            "source": video.display().to_string(),
            "pace": "realtime",
            "loop": true,
        });
        match crate::server::create_stream_as(&server.app, &body, operator).await {
            Ok(_) => return Ok(format!("{} through {detector}", video.display())),
            Err(e) => eprintln!(
                "the demo cannot run {} through {detector} ({e}); showing the generated clip instead",
                video.display()
            ),
        }
    } else {
        eprintln!(
            "{} not found (set UAVTRACK_SHARED) or no server.default_detector: the demo shows a \
             generated clip with simulated detections",
            video.display()
        );
    }
    let clip = dir.join("clip");
    let dets = dir.join("detections");
    super::demo::write_clip(&clip, &dets, &config.detector.replay_class_names)?;
    let body = json!({
        "id": "demo",
        "name": "clip",
        "detector": format!("replay:{}", dets.display()),
        "source": clip.display().to_string(),
        "pace": "realtime",
        "fps": 10.0,
        "loop": true,
    });
    crate::server::create_stream_as(&server.app, &body, operator)
        .await
        .map_err(|e| anyhow::anyhow!("cannot create the demo stream: {e}"))?;
    Ok("a generated clip with simulated detections".into())
}

/// SIGINT (Ctrl-C) or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
