//! Operations: Prometheus metrics (names, bounded labels, separate port), bearer-token auth,
//! and graceful shutdown on SIGTERM of the real binary (accepted frames finish, events flush,
//! sockets get a close frame, tokens never reach the log).

mod common;

use std::process::Command;
use std::time::Duration;

use common::server::*;
use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// Metric families the issue asks for; each must be in a scrape once a stream has run.
pub const METRICS: &[&str] = &[
    "uavtrack_frames_received_total",
    "uavtrack_frames_processed_total",
    "uavtrack_frames_dropped_total",
    "uavtrack_stream_fps",
    "uavtrack_stage_seconds_bucket",
    "uavtrack_detector_input_size",
    "uavtrack_detector_gflops_total",
    "uavtrack_detector_gflops_saved_total",
    "uavtrack_active_tracks",
    "uavtrack_ws_subscribers",
    "uavtrack_ws_lagged_messages_total",
    "uavtrack_http_requests_total",
    "uavtrack_http_request_seconds_bucket",
    "uavtrack_queue_depth",
    "uavtrack_workers",
    "uavtrack_workers_busy",
    "uavtrack_streams",
    "process_resident_memory_bytes",
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_cover_the_pipeline_with_bounded_labels() {
    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({"id": "m1"})).await;
    for t in 0..5 {
        raw_frame(&c, &base, &id, t, None, "").send().await.unwrap();
    }
    c.get(format!("{base}/v1/streams/does-not-exist"))
        .send()
        .await
        .unwrap();
    // A path token no metric value can contain (a number could: memory bytes, CPU seconds).
    c.get(format!("{base}/some/random/path/unrouted-token"))
        .send()
        .await
        .unwrap();
    let r = c.get(format!("{base}/metrics")).send().await.unwrap();
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/plain")
    );
    let text = r.text().await.unwrap();
    for m in METRICS {
        assert!(text.lines().any(|l| l.starts_with(m)), "{m} missing");
    }
    assert!(text.contains("uavtrack_frames_processed_total{stream=\"m1\"} 5"));
    assert!(text.contains("uavtrack_frames_received_total{stream=\"m1\"} 5"));
    assert!(text.contains("uavtrack_detector_input_size{dim=\"width\",stream=\"m1\"} 64"));
    assert!(text.contains("uavtrack_active_tracks{stream=\"m1\"} 1"));
    for stage in [
        "queue", "decode", "resize", "detect", "track", "events", "total",
    ] {
        assert!(
            text.contains(&format!(
                "uavtrack_stage_seconds_count{{stage=\"{stage}\"}} 5"
            )),
            "{stage}"
        );
    }
    // Route templates, never raw paths.
    assert!(text.contains(r#"uavtrack_http_requests_total{method="POST",route="/v1/streams/{id}/frames",status="200"} 5"#));
    assert!(text.contains(r#"route="/v1/streams/{id}",status="404""#));
    assert!(text.contains(r#"route="unmatched",status="404""#));
    assert!(!text.contains("does-not-exist") && !text.contains("unrouted-token"));
    // A deleted stream's series go away.
    c.delete(format!("{base}/v1/streams/m1"))
        .send()
        .await
        .unwrap();
    let text = get_text(&c, format!("{base}/metrics")).await;
    assert!(!text.contains("stream=\"m1\""));
    server.shutdown().await.unwrap();
}

/// The value of the series `name{labels}` in a scrape.
fn metric(text: &str, series: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(series)?.trim().parse().ok())
}

/// Polls /readyz until it answers 200 (or `seconds` pass); returns the last status and body.
async fn wait_ready(c: &reqwest::Client, base: &str, seconds: u64) -> (u16, Value) {
    let end = std::time::Instant::now() + Duration::from_secs(seconds);
    loop {
        let r = c.get(format!("{base}/readyz")).send().await.unwrap();
        let status = r.status().as_u16();
        let body: Value = r.json().await.unwrap();
        if status == 200 || std::time::Instant::now() > end {
            return (status, body);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The bundled default (our model `uavdet_ir`): loaded before /readyz says ready, used by
/// streams that name no detector, on real thermal frames, with its resize stage and compute
/// counted; a default that cannot load keeps /readyz at 503 and says why.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn default_model_is_loaded_before_ready_and_runs_on_real_frames() {
    let Some(video) = common::shared_path("data/ir-drone/val/IR_DRONE_054.mp4") else {
        return;
    };
    if !common::have_ffmpeg() || !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let pattern = tmp.path().join("%02d.jpg");
    let ok = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&video)
        .args(["-frames:v", "5", "-pix_fmt", "gray"])
        .arg(&pattern)
        .status()
        .unwrap();
    assert!(ok.success());
    let server = start(&["server.default_detector=\"uavdet_ir\""]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let (status, body) = wait_ready(&c, &base, 60).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["default_detector"]["status"], "ready");
    assert_eq!(body["default_detector"]["classes"][0], "drone");
    let r = c
        .post(format!("{base}/v1/streams"))
        .json(&json!({"id": "ir"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let mut found = 0;
    for i in 1..=5 {
        let jpeg = std::fs::read(tmp.path().join(format!("{i:02}.jpg"))).unwrap();
        let v: Value = c
            .post(format!("{base}/v1/streams/ir/frames"))
            .header("content-type", "image/jpeg")
            .body(jpeg)
            .send_json()
            .await;
        assert_eq!(v["input_size"], json!([320, 256]), "{v}");
        assert!(v["latency_ms"]["resize"].as_f64().unwrap() > 0.0, "{v}");
        found += usize::from(v["detections"].as_u64().unwrap() > 0);
    }
    assert!(
        found >= 4,
        "the drone in view was detected on {found} of 5 frames"
    );
    let text = get_text(&c, format!("{base}/metrics")).await;
    // Five inferences at the native size, from the card's figure.
    let card: toml::Table = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/uavdet_ir.toml"
    ))
    .unwrap()
    .parse()
    .unwrap();
    let per_frame = card["gflops"].as_float().unwrap();
    let gflops = metric(&text, "uavtrack_detector_gflops_total{stream=\"ir\"}").unwrap();
    assert!(
        (gflops - 5.0 * per_frame).abs() < 1e-6,
        "{gflops} vs 5 x {per_frame}"
    );
    assert_eq!(
        metric(&text, "uavtrack_stage_seconds_count{stage=\"resize\"}"),
        Some(5.0)
    );
    assert_eq!(
        metric(&text, "uavtrack_detector_gflops_saved_total{stream=\"ir\"}"),
        Some(0.0),
        "a fixed-size stream saves nothing"
    );
    // A stream of its own with an adaptive input size (soar): what it did not spend, against
    // every frame at the largest of soar.sizes, is counted beside what it spent.
    let r = c
        .post(format!("{base}/v1/streams"))
        .json(&json!({"id": "soar", "config": {"soar": {"policy": "heuristic", "window": 2}}}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let mut sizes = Vec::new();
    for i in 1..=5 {
        let jpeg = std::fs::read(tmp.path().join(format!("{i:02}.jpg"))).unwrap();
        let v: Value = c
            .post(format!("{base}/v1/streams/soar/frames"))
            .header("content-type", "image/jpeg")
            .body(jpeg)
            .send_json()
            .await;
        sizes.push(v["input_size"][0].as_u64().unwrap());
    }
    assert_eq!(
        &sizes[..2],
        &[320, 320],
        "the first window runs at the largest size"
    );
    assert!(
        sizes.iter().all(|w| [160, 256, 320].contains(w)),
        "{sizes:?}"
    );
    let text = get_text(&c, format!("{base}/metrics")).await;
    let spent = metric(&text, "uavtrack_detector_gflops_total{stream=\"soar\"}").unwrap();
    let saved = metric(
        &text,
        "uavtrack_detector_gflops_saved_total{stream=\"soar\"}",
    )
    .unwrap();
    assert!(
        (spent + saved - 5.0 * per_frame).abs() < 1e-6,
        "spent {spent} + saved {saved} vs 5 x {per_frame} ({sizes:?})"
    );
    server.shutdown().await.unwrap();

    let server = start(&["server.default_detector=\"no_such_model\""]).await;
    let base = server.url();
    let (status, body) = wait_ready(&c, &base, 2).await;
    assert_eq!(status, 503, "{body}");
    assert_eq!(body["default_detector"]["status"], "failed");
    assert!(
        body["default_detector"]["error"]
            .as_str()
            .unwrap()
            .contains("no_such_model"),
        "{body}"
    );
    let r = c.get(format!("{base}/healthz")).send().await.unwrap();
    assert_eq!(r.status(), 200, "alive even when not ready");
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_on_a_separate_port() {
    let server = start(&["server.metrics_bind=\"127.0.0.1:0\""]).await;
    let c = reqwest::Client::new();
    let maddr = server.metrics_addr.expect("a metrics listener");
    let text = get_text(&c, format!("http://{maddr}/metrics")).await;
    assert!(text.contains("uavtrack_workers"));
    expect_error_for(c.get(format!("{}/metrics", server.url())), 404, "not_found").await;
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bearer_tokens_guard_v1() {
    let server = start(&[
        "server.auth.tokens=[\"s3cret\", \"other\"]",
        "server.auth.open_metrics=false",
    ])
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let r = c.get(format!("{base}/v1/streams")).send().await.unwrap();
    assert_eq!(r.headers()["www-authenticate"], "Bearer realm=\"uavtrack\"");
    expect_error(r, 401, "unauthorized").await;
    let r = c
        .get(format!("{base}/v1/streams"))
        .bearer_auth("wrong")
        .send()
        .await
        .unwrap();
    expect_error(r, 401, "unauthorized").await;
    let r = raw_frame(&c, &base, "any", 0, None, "")
        .send()
        .await
        .unwrap();
    expect_error(r, 401, "unauthorized").await;
    let r = c
        .get(format!("{base}/v1/streams"))
        .bearer_auth("other")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    // Health stays open; metrics are closed here (server.auth.open_metrics = false).
    assert_eq!(
        c.get(format!("{base}/healthz"))
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    expect_error_for(c.get(format!("{base}/metrics")), 401, "unauthorized").await;
    assert_eq!(
        c.get(format!("{base}/metrics"))
            .bearer_auth("s3cret")
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    // The web page is static and open; its API calls carry the token.
    assert_eq!(
        c.get(format!("{base}/")).send().await.unwrap().status(),
        200
    );
    // WebSockets: header or access_token query parameter.
    let r = c
        .post(format!("{base}/v1/streams"))
        .bearer_auth("s3cret")
        .json(&json!({"id": "a", "name": "clip", "detector": format!("replay:{}", dets.display())}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let ws = base.replacen("http://", "ws://", 1);
    assert!(
        tokio_tungstenite::connect_async(format!("{ws}/v1/streams/a/events"))
            .await
            .is_err()
    );
    let mut req = format!("{ws}/v1/streams/a/events")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("authorization", "Bearer s3cret".parse().unwrap());
    assert!(tokio_tungstenite::connect_async(req).await.is_ok());
    assert!(
        tokio_tungstenite::connect_async(format!("{ws}/v1/streams/a/events?access_token=s3cret"))
            .await
            .is_ok()
    );
    assert!(
        tokio_tungstenite::connect_async(format!("{ws}/v1/streams/a/events?access_token=nope"))
            .await
            .is_err()
    );
    server.shutdown().await.unwrap();
}

#[test]
fn sigterm_finishes_accepted_frames_flushes_events_and_closes_sockets() {
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 40);
    let args = [
        "--set".to_string(),
        "server.workers=1".into(),
        "--set".into(),
        "server.limits.queue_depth=64".into(),
        "--set".into(),
        format!(
            "server.sources.allowed_roots=[{:?}]",
            tmp.path().display().to_string()
        ),
    ];
    let mut server = ServeProcess::start(
        &args,
        &[("UAVTRACK_TOKENS", "tok-XYZZY-123"), ("RUST_LOG", "debug")],
    );
    let base = server.base.clone();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (frames, tail, close) = rt.block_on(async {
        let c = reqwest::Client::new();
        let r = c
            .post(format!("{base}/v1/streams"))
            .bearer_auth("tok-XYZZY-123")
            .json(&json!({"id": "s", "name": "clip", "detector": format!("replay:{}", dets.display())}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
        let ws = base.replacen("http://", "ws://", 1);
        let (mut sub, _) =
            tokio_tungstenite::connect_async(format!("{ws}/v1/streams/s/events?access_token=tok-XYZZY-123"))
                .await
                .unwrap();
        for t in 0..30 {
            let r = raw_frame(&c, &base, "s", t, None, "?async=true")
                .bearer_auth("tok-XYZZY-123")
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 202);
        }
        // SIGTERM while frames are still queued.
        let _ = Command::new("kill").args(["-TERM", &server.child.id().to_string()]).status();
        let (mut frames, mut tail, mut close) = (0, Vec::new(), None);
        loop {
            let m = tokio::time::timeout(Duration::from_secs(20), sub.next()).await.expect("no stall");
            match m {
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(t.as_str()).unwrap();
                    if v["type"] == "frame" {
                        frames += 1;
                    } else {
                        tail.push(v);
                    }
                }
                Some(Ok(Message::Close(c))) => {
                    close = c.map(|c| u16::from(c.code));
                    break;
                }
                Some(Ok(_)) => {}
                _ => break,
            }
        }
        (frames, tail, close)
    });
    let status = server.child.wait().unwrap();
    let log = server.log();
    assert!(status.success(), "exit {status}: {log}");
    assert_eq!(frames, 30, "every accepted frame finished and was sent");
    assert!(
        tail.iter()
            .any(|v| v["type"] == "stream_end" && v["reason"] == "shutdown"),
        "{tail:?}"
    );
    assert_eq!(close, Some(1001), "close frame: going away");
    assert!(
        log.contains("GET") || log.contains("POST"),
        "requests are logged at debug: {log}"
    );
    assert!(!log.contains("XYZZY"), "a token reached the log:\n{log}");
}
