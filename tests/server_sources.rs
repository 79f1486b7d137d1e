//! Server-side sources (real thermal video through ffmpeg, broken files, failing live URLs with
//! backoff, live URLs that stall), WebSocket ingest with the drop_oldest policy, and
//! `uavtrack replay`.

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::server::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio_tungstenite::connect_async;
use tokio_tungstenite::tungstenite::Message;

async fn wait_source(c: &reqwest::Client, base: &str, id: &str, status: &str) -> Value {
    for _ in 0..1500 {
        let v: Value = get_json(c, format!("{base}/v1/streams/{id}")).await;
        if v["source"]["status"] == status && v["stats"]["queued"] == 0 {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("source of {id} never reached {status}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_video_source_at_max_pace_processes_every_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((video, dets, frames)) = real_video(tmp.path()) else {
        return;
    };
    let server = start(&["server.limits.queue_depth=4"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let r = c
        .post(format!("{base}/v1/streams"))
        .json(&json!({
            "id": "cam", "name": "IR_DRONE_054", "detector": format!("replay:{}", dets.display()),
            "source": video.display().to_string(), "pace": "max",
        }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let v = wait_source(&c, &base, "cam", "ended").await;
    // Every decoded frame went through (ffmpeg may decode a frame more or less than labelled).
    let processed = v["stats"]["processed"].as_u64().unwrap();
    assert!(processed.abs_diff(frames) <= 2, "{processed} of {frames}");
    assert_eq!(v["source"]["frames"].as_u64().unwrap(), processed);
    let dropped: u64 = v["stats"]["dropped"]
        .as_object()
        .unwrap()
        .values()
        .map(|d| d.as_u64().unwrap())
        .sum();
    assert_eq!(dropped, 0, "pace max never drops: {v}");
    assert_eq!(
        v["target"], "present",
        "the drone is tracked at the end: {v}"
    );
    let r = c
        .get(format!("{base}/v1/streams/cam/frame.jpg"))
        .send()
        .await
        .unwrap();
    let img = image::load_from_memory(&r.bytes().await.unwrap()).unwrap();
    assert_eq!((img.width(), img.height()), (320, 256));
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn failing_sources_are_reported_retried_and_never_crash() {
    if !common::have_ffmpeg() {
        return;
    }
    let server = start(&[
        "server.sources.backoff_initial_s=0.05",
        "server.sources.backoff_max_s=0.1",
        "server.sources.max_retries=2",
    ])
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 3);
    let broken = tmp.path().join("broken.mp4");
    std::fs::write(&broken, b"this is not a video at all").unwrap();
    create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "bad", "source": broken.display().to_string()}),
    )
    .await;
    let v = wait_source(&c, &base, "bad", "failed").await;
    assert!(
        v["source"]["message"]
            .as_str()
            .unwrap()
            .contains("broken.mp4"),
        "{v}"
    );
    // A live URL that refuses connections (loopback, closed port): retried with backoff, then given up.
    let ws = base.replacen("http://", "ws://", 1);
    create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "live", "source": "http://127.0.0.1:9/none.mp4"}),
    )
    .await;
    let (mut sub, _) = connect_async(format!("{ws}/v1/streams/live/events?since=0"))
        .await
        .unwrap();
    let mut statuses = Vec::new();
    while statuses.last().map(String::as_str) != Some("failed") {
        let m = tokio::time::timeout(Duration::from_secs(20), sub.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["type"] == "source" {
                if v["status"] == "retrying" {
                    assert!(v["retry_in_s"].as_f64().unwrap() > 0.0);
                }
                statuses.push(v["status"].as_str().unwrap().to_string());
            }
        }
    }
    assert_eq!(statuses, ["retrying", "retrying", "failed"]);
    let metrics = get_text(&c, format!("{base}/metrics")).await;
    assert!(metrics.contains("uavtrack_source_restarts_total{stream=\"live\"} 2"));
    // The service and the streams are still there; a failed source does not stop HTTP ingest.
    assert_eq!(
        c.get(format!("{base}/healthz"))
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    let r = raw_frame(&c, &base, "live", 0, None, "")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn websocket_ingest_drop_oldest_reports_every_frame() {
    let server = start(&[
        "server.workers=1",
        "server.limits.queue_depth=2",
        "server.limits.overflow=\"drop_oldest\"",
    ])
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    let ws = base.replacen("http://", "ws://", 1);
    let (mut ing, _) = connect_async(format!("{ws}/v1/streams/{id}/ingest"))
        .await
        .unwrap();
    let hold = server.app.pool.clone().acquire_many_owned(1).await.unwrap();
    let stream = server.app.stream(&id).unwrap();
    let header = r#"{"format":"gray8","width":64,"height":48}"#;
    ing.send(Message::Text(header.into())).await.unwrap();
    ing.send(Message::Binary(frame_bytes(0).into()))
        .await
        .unwrap();
    // Frame 0 is taken by the blocked worker; then 4 more into a queue of 2.
    for _ in 0..500 {
        if stream.queue_len() == 0
            && stream
                .last_frame_id
                .load(std::sync::atomic::Ordering::SeqCst)
                == u64::MAX
            && !stream.is_idle()
        {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    for t in 1..5 {
        ing.send(Message::Text(header.into())).await.unwrap();
        ing.send(Message::Binary(frame_bytes(t).into()))
            .await
            .unwrap();
    }
    for _ in 0..500 {
        if server
            .app
            .metrics
            .frames_received
            .with_label_values(&[&id])
            .get()
            == 5
        {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    drop(hold);
    let mut replies = Vec::new();
    while replies.len() < 5 {
        if let Message::Text(t) = tokio::time::timeout(Duration::from_secs(10), ing.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap()
        {
            replies.push(serde_json::from_str::<Value>(t.as_str()).unwrap());
        }
    }
    let summary: Vec<(String, Value)> = replies
        .iter()
        .map(|v| {
            (
                v["type"].as_str().unwrap().to_string(),
                v.get("error")
                    .map_or(v["frame_id"].clone(), |e| e["code"].clone()),
            )
        })
        .collect();
    assert_eq!(
        summary,
        [
            ("frame".to_string(), json!(0)),
            ("error".to_string(), json!("dropped")),
            ("error".to_string(), json!("dropped")),
            ("frame".to_string(), json!(3)),
            ("frame".to_string(), json!(4)),
        ]
    );
    let v: Value = get_json(&c, format!("{base}/v1/streams/{id}")).await;
    assert_eq!(v["stats"]["dropped"]["queue_full_oldest"], 2);
    assert_eq!(v["stats"]["processed"], 3);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_command_pushes_a_real_video() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((video, dets, _)) = real_video(tmp.path()) else {
        return;
    };
    let server = start(&["server.auth.tokens=[\"rtok\"]"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let r = c
        .post(format!("{base}/v1/streams"))
        .bearer_auth("rtok")
        .json(&json!({"id": "r", "name": "IR_DRONE_054", "detector": format!("replay:{}", dets.display())}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_uavtrack"));
    cmd.args([
        "replay", "--server", &base, "--stream", "r", "--limit", "12", "--format", "jpeg",
    ])
    .arg(&video)
    .env("UAVTRACK_TOKEN", "rtok");
    let out = tokio::task::spawn_blocking(move || cmd.output().unwrap())
        .await
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("12 frames") && err.contains("0 errors"),
        "{err}"
    );
    let v: Value = c
        .get(format!("{base}/v1/streams/r"))
        .bearer_auth("rtok")
        .send_json()
        .await;
    assert_eq!(v["stats"]["processed"], 12);
    assert_eq!(v["stats"]["last_frame_id"], 11);
    // Without the token the command fails, saying why.
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_uavtrack"));
    cmd.args([
        "replay", "--server", &base, "--stream", "r", "--limit", "2", "--rate", "max",
    ])
    .arg(&video)
    .env_remove("UAVTRACK_TOKEN");
    let out = tokio::task::spawn_blocking(move || cmd.output().unwrap())
        .await
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("401"));
    server.shutdown().await.unwrap();
}

/// A video source's own frame rate reaches the tracker, as in the CLI: at the clip's 10 fps
/// ByteTrack keeps a lost track int(10 / 30 x track_buffer 30) = 10 frames, so a box that is
/// gone for 15 frames comes back as a new track (at the configured 30 fps it kept its id).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_video_sources_frame_rate_reaches_the_tracker() {
    if !common::have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    make_ts_clip(tmp.path(), 4);
    // A still box on frames 1-10 and 26-40 (replay rows count from 1), none in between.
    let rows: String = (1..=40u32)
        .filter(|t| *t <= 10 || *t >= 26)
        .map(|t| format!("{t},-1,20,20,12,10,0.9,0\n"))
        .collect();
    std::fs::write(tmp.path().join("clip4.txt"), rows).unwrap();
    let server = start(&[]).await;
    let base = server.url();
    let ws_base = base.replacen("http://", "ws://", 1);
    let c = reqwest::Client::new();
    let r = c
        .post(format!("{base}/v1/streams"))
        .json(&json!({
            "id": "cam", "name": "clip4", "tracker": "bytetrack", "pace": "max",
            "detector": format!("replay:{}", tmp.path().display()),
            "source": tmp.path().join("clip4.ts").display().to_string(),
        }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let (mut sub, _) = connect_async(format!("{ws_base}/v1/streams/cam/events?since=0"))
        .await
        .unwrap();
    // Track ids by frame, until the source ends.
    let mut ids: Vec<(u64, u64)> = Vec::new();
    loop {
        let m = tokio::time::timeout(Duration::from_secs(20), sub.next())
            .await
            .expect("events")
            .unwrap()
            .unwrap();
        let Message::Text(t) = m else { continue };
        let v: Value = serde_json::from_str(t.as_str()).unwrap();
        if v["type"] == "source" && v["status"] == "ended" {
            break;
        }
        if v["type"] == "frame" {
            for track in v["tracks"].as_array().unwrap() {
                ids.push((
                    v["frame_id"].as_u64().unwrap(),
                    track["id"].as_u64().unwrap(),
                ));
            }
        }
    }
    let v: Value = get_json(&c, format!("{base}/v1/streams/cam")).await;
    assert_eq!(v["source"]["frame_rate"], 10.0, "{v}");
    let before: Vec<u64> = ids.iter().filter(|(f, _)| *f < 10).map(|p| p.1).collect();
    let after: Vec<u64> = ids.iter().filter(|(f, _)| *f >= 26).map(|p| p.1).collect();
    assert!(!before.is_empty() && !after.is_empty(), "{ids:?}");
    assert!(
        after.iter().all(|id| !before.contains(id)),
        "the track outlived 10 fps' buffer: {ids:?}"
    );
    server.shutdown().await.unwrap();
}

/// A `seconds` long, 10 fps, 64x48 MPEG-TS clip made by ffmpeg (like `write_dets`' frames).
fn make_ts_clip(dir: &Path, seconds: u32) -> Vec<u8> {
    let out = dir.join(format!("clip{seconds}.ts"));
    let o = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=64x48:rate=10",
        ])
        .args(["-t", &seconds.to_string(), "-f", "mpegts"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out).unwrap()
}

/// An HTTP server standing in for a camera that stalls: each GET is answered with a 200 header
/// and the first half of `clip`, then the connection is held open without another byte (the
/// first `full` connections get the whole clip and are closed instead).
struct StallServer {
    url: String,
    accepted: Arc<AtomicUsize>,
    /// Connections the client (ffprobe/ffmpeg) closed while they were held.
    closed: tokio::sync::mpsc::UnboundedReceiver<Instant>,
}

impl StallServer {
    async fn start(clip: Vec<u8>, full: usize) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("http://{}/x.ts", listener.local_addr().unwrap());
        let accepted = Arc::new(AtomicUsize::new(0));
        let (tx, closed) = tokio::sync::mpsc::unbounded_channel();
        let (clip, count) = (Arc::new(clip), accepted.clone());
        tokio::spawn(async move {
            while let Ok((mut sock, _)) = listener.accept().await {
                let n = count.fetch_add(1, Ordering::SeqCst);
                let (clip, tx) = (clip.clone(), tx.clone());
                tokio::spawn(async move {
                    let mut req = Vec::new();
                    let mut buf = [0u8; 1024];
                    while !req.windows(4).any(|w| w == b"\r\n\r\n") {
                        match sock.read(&mut buf).await {
                            Ok(0) | Err(_) => return,
                            Ok(k) => req.extend_from_slice(&buf[..k]),
                        }
                    }
                    let head =
                        "HTTP/1.1 200 OK\r\nContent-Type: video/mp2t\r\nConnection: close\r\n\r\n";
                    let body = if n < full {
                        &clip[..]
                    } else {
                        &clip[..clip.len() / 2]
                    };
                    if sock.write_all(head.as_bytes()).await.is_err()
                        || sock.write_all(body).await.is_err()
                    {
                        return;
                    }
                    if n < full {
                        let _ = sock.shutdown().await;
                        return;
                    }
                    // Held: nothing more is sent; the client closing it is reported.
                    loop {
                        match sock.read(&mut buf).await {
                            Ok(0) | Err(_) => break,
                            Ok(_) => {}
                        }
                    }
                    let _ = tx.send(Instant::now());
                });
            }
        });
        Self {
            url,
            accepted,
            closed,
        }
    }

    async fn wait_accepted(&self, n: usize) {
        for _ in 0..1000 {
            if self.accepted.load(Ordering::SeqCst) >= n {
                return;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!("the source never connected {n} times");
    }

    /// Waits up to `within` for a held connection to be closed by the client.
    async fn expect_closed(&mut self, within: Duration, what: &str) {
        match tokio::time::timeout(within, self.closed.recv()).await {
            Ok(Some(_)) => {}
            _ => panic!("{what}: the held connection was not closed within {within:?}"),
        }
    }
}

async fn source_of(c: &reqwest::Client, base: &str, id: &str) -> Value {
    let v: Value = get_json(c, format!("{base}/v1/streams/{id}")).await;
    v["source"].clone()
}

/// Waits until the stream's source status (read from the server's own state, so it works after
/// the stream is deleted) is `status`.
async fn wait_status(server: &uavtrack::server::Server, id: &str, status: &str, within: Duration) {
    let stream = server.app.stream(id).unwrap();
    wait_stream_status(&stream, status, within).await;
}

async fn wait_stream_status(
    stream: &uavtrack::server::streams::Stream,
    status: &str,
    within: Duration,
) {
    let end = Instant::now() + within;
    loop {
        let now = stream
            .source_status
            .lock()
            .unwrap()
            .as_ref()
            .map(|s| s.status);
        if now == Some(status) {
            return;
        }
        assert!(
            Instant::now() < end,
            "source status is {now:?}, not {status} after {within:?}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stalled_live_source_times_out_and_is_retried() {
    if !common::have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let camera = StallServer::start(make_ts_clip(tmp.path(), 3), 0).await;
    let server = start(&[
        "source.network_timeout_s=1",
        "server.sources.backoff_initial_s=0.2",
        "server.sources.backoff_max_s=0.2",
    ])
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    let dets = write_dets(tmp.path(), "clip", 30);
    create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "stall", "source": camera.url, "pace": "max"}),
    )
    .await;
    // ffprobe waits the 1 s timeout for more than half a clip, then ffmpeg decodes the half it
    // gets and gives up 1 s after the data stops.
    let started = Instant::now();
    let mut last = Value::Null;
    while last["status"] != "retrying" {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the stall was never detected: {last}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
        last = source_of(&c, &base, "stall").await;
    }
    let message = last["message"].as_str().unwrap_or_default();
    assert!(
        message.contains("stalled") && message.contains("no data for 1 s"),
        "{last}"
    );
    assert!(
        message.contains(&camera.url),
        "the message names the URL: {last}"
    );
    assert!(
        last["frames"].as_u64().unwrap() > 0,
        "frames before the stall were processed: {last}"
    );
    // Retried: another pass connects again.
    let before = camera.accepted.load(Ordering::SeqCst);
    camera.wait_accepted(before + 1).await;
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn deleting_a_stalled_source_kills_ffmpeg_at_once() {
    if !common::have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    // 20 s: ffmpeg's half (10 s) is more than its stream analysis reads (5 s), so it decodes
    // frames before it blocks.
    let clip = make_ts_clip(tmp.path(), 20);
    let dets = write_dets(tmp.path(), "clip", 200);
    // No timeout: only the kill can end a read of a stalled source.
    let server = start(&["source.network_timeout_s=0"]).await;
    let base = server.url();
    let c = reqwest::Client::new();

    // ffprobe gets the whole clip; ffmpeg gets half and then nothing: blocked in `next()`.
    let mut camera = StallServer::start(clip.clone(), 1).await;
    create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "read", "source": camera.url, "pace": "max"}),
    )
    .await;
    let stream = server.app.stream("read").unwrap();
    let started = Instant::now();
    while source_of(&c, &base, "read").await["frames"]
        .as_u64()
        .unwrap_or(0)
        < 5
    {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "no frames arrived"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    wait_status(&server, "read", "running", Duration::from_secs(1)).await;
    let t = Instant::now();
    let r = c
        .delete(format!("{base}/v1/streams/read"))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    assert!(
        t.elapsed() < Duration::from_secs(2),
        "DELETE took {:?}",
        t.elapsed()
    );
    camera
        .expect_closed(Duration::from_secs(2), "reading ffmpeg")
        .await;
    // The pass ended as stopped (not failed): ffmpeg was reaped and the reader is gone.
    wait_stream_status(&stream, "stopped", Duration::from_secs(2)).await;

    // A stall while ffprobe is still probing (half of a 3 s clip is too little for it): deleting
    // kills ffprobe, and no ffmpeg follows.
    let mut camera = StallServer::start(make_ts_clip(tmp.path(), 3), 0).await;
    create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "probe", "source": camera.url}),
    )
    .await;
    let stream = server.app.stream("probe").unwrap();
    camera.wait_accepted(1).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let r = c
        .delete(format!("{base}/v1/streams/probe"))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    camera
        .expect_closed(Duration::from_secs(2), "probing ffprobe")
        .await;
    wait_stream_status(&stream, "stopped", Duration::from_secs(2)).await;
    assert_eq!(
        camera.accepted.load(Ordering::SeqCst),
        1,
        "no ffmpeg after a killed probe"
    );

    // The same when the service shuts down with a source blocked in `next()`.
    let mut camera = StallServer::start(clip.clone(), 1).await;
    create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "shut", "source": camera.url, "pace": "max"}),
    )
    .await;
    let stream = server.app.stream("shut").unwrap();
    camera.wait_accepted(2).await;
    wait_stream_status(&stream, "running", Duration::from_secs(10)).await;
    let t = Instant::now();
    server.shutdown().await.unwrap();
    camera
        .expect_closed(Duration::from_secs(2), "ffmpeg at shutdown")
        .await;
    wait_stream_status(&stream, "stopped", Duration::from_secs(2)).await;
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "shutdown took {:?}",
        t.elapsed()
    );
}
