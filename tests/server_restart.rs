//! Durable streams: the real binary is killed (SIGKILL) while it pulls a video source and takes
//! posted frames, then started again on the same `server.state_dir`. The streams come back with
//! their definitions, the source runs again, `seq` goes on (a subscriber resuming with `?since=`
//! is told what it missed with a `gap`), and track ids do not repeat. The config's `[[streams]]`
//! start with the server.

mod common;

use std::time::Duration;

use common::server::*;
use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

/// `uavtrack serve ARGS` without tokens.
fn serve(args: &[String]) -> ServeProcess {
    ServeProcess::start(args, &[("UAVTRACK_TOKENS", "")])
}

/// The ids `GET /v1/streams` lists.
async fn stream_ids(c: &reqwest::Client, base: &str) -> Vec<String> {
    let list = get_json(c, format!("{base}/v1/streams")).await;
    list["streams"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_string())
        .collect()
}

async fn next_json(
    ws: &mut (impl StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin),
) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(20), ws.next())
            .await
            .expect("a message in time")
            .expect("socket open")
            .unwrap();
        if let Message::Text(t) = m {
            return serde_json::from_str(t.as_str()).unwrap();
        }
    }
}

async fn source_frames(c: &reqwest::Client, base: &str, id: &str) -> u64 {
    get_json(c, format!("{base}/v1/streams/{id}")).await["source"]["frames"]
        .as_u64()
        .unwrap_or(0)
}

async fn wait_source_frames(c: &reqwest::Client, base: &str, id: &str, more_than: u64) -> u64 {
    for _ in 0..500 {
        let n = source_frames(c, base, id).await;
        if n > more_than {
            return n;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("the source of {id} does not run");
}

#[test]
fn a_killed_server_comes_back_with_its_streams_sources_seq_and_fresh_track_ids() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((video, video_dets, _)) = real_video(tmp.path()) else {
        return;
    };
    let dets = write_dets(&tmp.path().join("posted"), "clip", 60);
    let state = tmp.path().join("state");
    // A stream of the config file: started by the server itself.
    let config = tmp.path().join("uavtrack.toml");
    std::fs::write(
        &config,
        format!(
            "[[streams]]\nid = \"declared\"\nname = \"clip\"\ndetector = \"replay:{}\"\n",
            dets.display()
        ),
    )
    .unwrap();
    let args = vec![
        "--config".to_string(),
        config.display().to_string(),
        "--set".into(),
        format!("server.state_dir={:?}", state.display().to_string()),
        "--set".into(),
        format!(
            "server.sources.allowed_roots=[{:?}, {:?}]",
            tmp.path().display().to_string(),
            video.display().to_string()
        ),
        "--set".into(),
        "server.default_detector=\"\"".into(),
    ];
    let rt = tokio::runtime::Runtime::new().unwrap();
    let c = reqwest::Client::new();

    let mut first = serve(&args);
    let base = first.base.clone();
    let (last_seq, max_track, cam_seq, cam_frames) = rt.block_on(async {
        let r = c
            .post(format!("{base}/v1/streams"))
            .json(&json!({"id": "cam", "name": "IR_DRONE_054",
                "detector": format!("replay:{}", video_dets.display()),
                "source": video.display().to_string(), "pace": "realtime", "loop": true}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
        let id = create_stream(&c, &base, &dets, json!({"id": "post"})).await;
        let ws = base.replacen("http://", "ws://", 1);
        let (mut sub, _) = tokio_tungstenite::connect_async(format!("{ws}/v1/streams/{id}/events"))
            .await
            .unwrap();
        let mut max_track = 0;
        for t in 0..10 {
            let v: Value = raw_frame(&c, &base, &id, t, Some(u64::from(t)), "")
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            for tr in v["tracks"].as_array().unwrap() {
                max_track = max_track.max(tr["id"].as_u64().unwrap());
            }
        }
        assert!(max_track >= 1, "the posted frames make a track");
        // Every message of the ten frames arrived; the last one's seq is where we resume from.
        let mut last_seq = 0;
        loop {
            let m = next_json(&mut sub).await;
            if let Some(s) = m["seq"].as_u64() {
                last_seq = s;
            }
            if m["type"] == "frame" && m["frame_id"] == 9 {
                break;
            }
        }
        // Frames accepted but maybe not processed when the server dies.
        for t in 10..15 {
            let r = raw_frame(&c, &base, &id, t, Some(u64::from(t)), "?async=true")
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 202);
        }
        let cam_frames = wait_source_frames(&c, &base, "cam", 5).await;
        let cam = get_json(&c, format!("{base}/v1/streams/cam")).await;
        let cam_seq = cam["stats"]["next_seq"].as_u64().unwrap_or(0);
        (last_seq, max_track, cam_seq, cam_frames)
    });
    first.kill();

    let mut second = serve(&args);
    let base = second.base.clone();
    rt.block_on(async {
        assert_eq!(stream_ids(&c, &base).await, ["cam", "declared", "post"]);
        let post = get_json(&c, format!("{base}/v1/streams/post")).await;
        assert_eq!(post["name"], "clip", "definition restored: {post}");
        // The camera's source runs again, and its messages go on after the old ones.
        wait_source_frames(&c, &base, "cam", 0).await;
        let cam = get_json(&c, format!("{base}/v1/streams/cam")).await;
        assert!(
            cam["stats"]["next_seq"].as_u64().unwrap() > cam_seq,
            "cam seq went back: {cam} (was {cam_seq}, {cam_frames} frames)"
        );

        // Resuming after the last message seen: told what may be lost, then new messages only.
        let ws = base.replacen("http://", "ws://", 1);
        let (mut sub, _) = tokio_tungstenite::connect_async(format!(
            "{ws}/v1/streams/post/events?since={last_seq}"
        ))
        .await
        .unwrap();
        let mut gap = None;
        let v: Value = raw_frame(&c, &base, "post", 20, None, "")
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let new_ids: Vec<u64> = v["tracks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["id"].as_u64().unwrap())
            .collect();
        assert!(!new_ids.is_empty(), "{v}");
        assert!(
            new_ids.iter().all(|&i| i > max_track),
            "track ids repeat after the restart: {new_ids:?} vs up to {max_track}"
        );
        // The first numbered message after the gap (the frame's transitions come before it).
        let first_seq = loop {
            let m = next_json(&mut sub).await;
            match (m["type"].as_str(), m["seq"].as_u64()) {
                (Some("gap"), _) => gap = Some(m),
                (_, Some(seq)) => break seq,
                _ => {}
            }
        };
        let gap = gap.expect("a gap message for what the restart lost");
        assert_eq!(gap["from"].as_u64(), Some(last_seq + 1), "{gap}");
        assert_eq!(gap["to"].as_u64(), Some(first_seq - 1), "{gap}");
        assert!(first_seq > last_seq);
    });
    // Deleted streams stay deleted after a restart.
    rt.block_on(async {
        let r = c
            .delete(format!("{base}/v1/streams/cam"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 204);
    });
    second.kill();
    let mut third = serve(&args);
    let base = third.base.clone();
    rt.block_on(async {
        assert_eq!(stream_ids(&c, &base).await, ["declared", "post"]);
    });
    third.kill();
}

#[test]
fn a_corrupt_state_file_is_moved_aside_and_skipped_not_a_crash_loop() {
    let tmp = tempfile::tempdir().unwrap();
    let state = tmp.path().join("state");
    std::fs::create_dir_all(state.join("streams")).unwrap();
    std::fs::write(state.join("streams/cam.json"), b"{\"version\": 1, \"id\": ").unwrap();
    let args = vec![
        "--set".to_string(),
        format!("server.state_dir={:?}", state.display().to_string()),
        "--set".into(),
        "server.default_detector=\"\"".into(),
    ];
    let mut child = serve(&args);
    let base = child.base.clone();
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let c = reqwest::Client::new();
        assert!(stream_ids(&c, &base).await.is_empty());
    });
    child.kill();
    assert!(state.join("streams/cam.json.corrupt").exists());
    // One clear line says which file and why.
    let log = child.log();
    assert!(
        log.contains("a stream state file cannot be read") && log.contains("cam.json"),
        "{log}"
    );
}
