//! Event WebSockets: per-stream sequence numbers, replay with `?since=`, gaps, slow subscribers
//! skipping (counted and told), `/v1/events`, subscriber limits, close frames.

mod common;

use std::time::Duration;

use axum::http::StatusCode;
use common::server::*;
use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::connect_async;
use tokio_tungstenite::tungstenite::Message;
use uavtrack::server::error::{ApiError, ErrorCode};
use uavtrack::server::events::Event;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(url: &str) -> Ws {
    connect_async(url).await.expect("websocket connects").0
}

/// The next text message as JSON (5 s at most).
async fn next_json(ws: &mut Ws) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("a message within 5 s")
            .expect("socket open")
            .expect("no socket error");
        match m {
            Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
            Message::Close(c) => panic!("closed: {c:?}"),
            _ => {}
        }
    }
}

/// Messages until one of `kind` arrives (inclusive).
async fn until(ws: &mut Ws, kind: &str) -> Vec<Value> {
    let mut out = Vec::new();
    loop {
        let v = next_json(ws).await;
        let done = v["type"] == kind;
        out.push(v);
        if done {
            return out;
        }
    }
}

fn ws_url(base: &str, path: &str) -> String {
    format!("{}{path}", base.replacen("http://", "ws://", 1))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frame_results_and_transitions_with_sequence_numbers() {
    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    // Detections on frames 0-2 and 5: present, absent, present again.
    std::fs::write(
        tmp.path().join("clip.txt"),
        "1,-1,10,20,12,10,0.9,0\n2,-1,12,20,12,10,0.9,0\n3,-1,14,20,12,10,0.9,0\n6,-1,20,20,12,10,0.9,0\n",
    )
    .unwrap();
    let id = create_stream(&c, &base, tmp.path(), json!({})).await;
    let mut ws = connect(&ws_url(&base, &format!("/v1/streams/{id}/events"))).await;
    let mut all = connect(&ws_url(&base, "/v1/events")).await;
    let hello = next_json(&mut ws).await;
    assert_eq!(
        (hello["type"].as_str(), hello["next_seq"].as_u64()),
        (Some("hello"), Some(1))
    );
    assert_eq!(next_json(&mut all).await["type"], "hello");
    for t in 0..6 {
        let r = raw_frame(&c, &base, &id, t, None, "").send().await.unwrap();
        assert_eq!(r.status(), 200);
    }
    let mut got = Vec::new();
    while got.iter().filter(|v: &&Value| v["type"] == "frame").count() < 6 {
        got.push(next_json(&mut ws).await);
    }
    let seqs: Vec<u64> = got.iter().map(|v| v["seq"].as_u64().unwrap()).collect();
    assert_eq!(
        seqs,
        (1..=seqs.len() as u64).collect::<Vec<_>>(),
        "contiguous per-stream seq"
    );
    let kinds: Vec<&str> = got.iter().map(|v| v["type"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        [
            "present", "frame", "frame", "frame", "absent", "frame", "frame", "present", "frame"
        ]
    );
    assert_eq!(got[0]["track"]["id"], 1);
    assert_eq!(got[4]["track_id"], 1);
    assert_eq!(got[4]["reason"], "lost");
    assert_eq!(got[7]["track"]["id"], 2);
    assert_eq!(got[8]["absent"], false);
    assert_eq!(got[8]["tracks"][0]["id"], 2);
    for v in &got {
        assert_eq!(v["stream"], id.as_str());
    }
    // The all-streams socket saw the same messages.
    let first_all = next_json(&mut all).await;
    assert_eq!(first_all, got[0]);

    // Reconnect with since: the missed messages from the ring.
    let mut again = connect(&ws_url(&base, &format!("/v1/streams/{id}/events?since=7"))).await;
    assert_eq!(next_json(&mut again).await["type"], "hello");
    let v = next_json(&mut again).await;
    assert_eq!(
        (v["seq"].as_u64(), v["type"].as_str()),
        (Some(8), Some("present"))
    );
    assert_eq!(next_json(&mut again).await["seq"], 9);

    // Delete: subscribers get the end of the track and of the stream, then a close frame.
    let del = c
        .delete(format!("{base}/v1/streams/{id}"))
        .send()
        .await
        .unwrap();
    assert_eq!(del.status(), 204);
    let tail = until(&mut ws, "stream_end").await;
    let absent = tail
        .iter()
        .find(|v| v["type"] == "absent")
        .expect("the present track ends");
    assert_eq!(absent["reason"], "stream_deleted");
    let closing = tokio::time::timeout(Duration::from_secs(5), ws.next())
        .await
        .unwrap();
    match closing {
        Some(Ok(Message::Close(Some(frame)))) => assert_eq!(u16::from(frame.code), 1000),
        other => panic!("expected a close frame, got {other:?}"),
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn since_older_than_the_ring_is_an_explicit_gap() {
    let server = start(&["server.replay_buffer=4"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    for t in 0..6 {
        raw_frame(&c, &base, &id, t, None, "").send().await.unwrap();
    }
    // 7 messages (present + 6 frames); the ring keeps seq 4..=7.
    let mut ws = connect(&ws_url(&base, &format!("/v1/streams/{id}/events?since=1"))).await;
    assert_eq!(next_json(&mut ws).await["next_seq"], 8);
    let gap = next_json(&mut ws).await;
    assert_eq!(gap["type"], "gap");
    assert_eq!(
        (
            gap["from"].as_u64(),
            gap["to"].as_u64(),
            gap["missed"].as_u64()
        ),
        (Some(2), Some(3), Some(2))
    );
    for seq in 4..=7 {
        assert_eq!(next_json(&mut ws).await["seq"], seq);
    }
    // since in the future, or not a number.
    let r = c
        .get(format!("{base}/v1/streams/{id}/events?since=abc"))
        .send()
        .await
        .unwrap();
    expect_error(r, 400, "bad_query").await;
    let r = connect_async(ws_url(&base, "/v1/events?since=3")).await;
    assert!(r.is_err(), "since= is per stream");
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_subscriber_skips_counted_and_told_while_ingest_goes_on() {
    let server = start(&["server.replay_buffer=8", "server.subscriber_buffer=4"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    let stream = server.app.stream(&id).unwrap();
    // A subscriber that reads nothing: once the socket's buffers are full its sender waits, and
    // its place in the channel falls behind.
    let mut slow = connect(&ws_url(&base, &format!("/v1/streams/{id}/events"))).await;
    assert_eq!(next_json(&mut slow).await["type"], "hello");
    let pad = "x".repeat(64 * 1024);
    let n = 1500u64; // 96 MiB: far more than loopback socket buffers hold (rmem max is often 32 MiB).
    for i in 0..n {
        let error = ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, ErrorCode::Internal, &pad);
        server
            .app
            .publish(&stream, &Event::Error { frame_id: i, error });
        if i % 50 == 0 {
            tokio::task::yield_now().await;
        }
    }
    // Ingest is not blocked by the slow subscriber.
    let r = raw_frame(&c, &base, &id, 0, None, "").send().await.unwrap();
    assert_eq!(r.status(), 200);
    // Now read everything: what arrived plus what it was told it missed is everything published.
    let (mut seen, mut missed, mut lag_messages) = (0u64, 0u64, 0);
    loop {
        let v = next_json(&mut slow).await;
        match v["type"].as_str().unwrap() {
            "lagged" => {
                missed += v["missed"].as_u64().unwrap();
                lag_messages += 1;
            }
            "frame" => break,
            "error" => seen += 1,
            _ => {}
        }
    }
    assert!(lag_messages > 0 && missed > 0, "the slow subscriber lagged");
    assert_eq!(seen + missed, n, "seen {seen} + missed {missed}");
    let metrics = get_text(&c, format!("{base}/metrics")).await;
    let line = format!("uavtrack_ws_lagged_messages_total{{stream=\"{id}\"}} {missed}");
    assert!(metrics.contains(&line), "{line} not in metrics");
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn subscribers_per_stream_limit() {
    let server = start(&["server.limits.subscribers_per_stream=2"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    let url = ws_url(&base, &format!("/v1/streams/{id}/events"));
    let mut a = connect(&url).await;
    let _b = connect(&url).await;
    match connect_async(&url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 429);
            let body: Value = serde_json::from_slice(resp.body().as_deref().unwrap()).unwrap();
            assert_eq!(body["error"]["code"], "too_many_subscribers");
        }
        other => panic!("expected 429, got {:?}", other.map(|_| ())),
    }
    // A place frees when a subscriber leaves.
    assert_eq!(next_json(&mut a).await["type"], "hello");
    a.close(None).await.unwrap();
    drop(a);
    let mut ok = false;
    for _ in 0..100 {
        if connect_async(&url).await.is_ok() {
            ok = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(ok, "a freed place is usable");
    expect_error_for(
        c.get(format!("{base}/v1/streams/nosuch/events")),
        400,
        "not_websocket",
    )
    .await;
    server.shutdown().await.unwrap();
}
