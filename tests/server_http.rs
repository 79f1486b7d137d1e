//! The service over HTTP: streams, synchronous and asynchronous frame ingest, frame ids,
//! malformed input, limits, health. Every server runs on 127.0.0.1 and is shut down.

mod common;

use common::server::*;
use serde_json::{Value, json};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_lifecycle_and_sync_results() {
    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);

    let v: Value = get_json(&c, format!("{base}/healthz")).await;
    assert_eq!(v["status"], "ok");
    let r = c.get(format!("{base}/readyz")).send().await.unwrap();
    assert_eq!(r.status(), 200);

    let id = create_stream(
        &c,
        &base,
        &dets,
        json!({"id": "cam1", "config": {"mdtc": {"det_thresh": 0.3}}}),
    )
    .await;
    assert_eq!(id, "cam1");
    let v: Value = get_json(&c, format!("{base}/v1/streams/cam1")).await;
    assert_eq!(
        v["config"]["mdtc"]["det_thresh"].as_f64().unwrap(),
        0.3f32 as f64
    );
    assert_eq!(v["tracker"], "mdtc");
    assert_eq!(v["state"], "running");

    // Synchronous: the frame's result.
    let r = raw_frame(&c, &base, "cam1", 0, Some(0), "")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["type"], "frame");
    assert_eq!(v["frame_id"], 0);
    assert_eq!(v["absent"], false);
    assert_eq!(v["tracks"][0]["box"], json!([10.0, 20.0, 12.0, 10.0]));
    assert_eq!(v["tracks"][0]["class"], "drone");
    assert_eq!(v["state"], "confirmed");

    // JPEG, server-numbered.
    let r = c
        .post(format!("{base}/v1/streams/cam1/frames"))
        .header("content-type", "image/jpeg")
        .header("x-frame-timestamp", "0.04")
        .body(jpeg_bytes(1))
        .send()
        .await
        .unwrap();
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["frame_id"], 1);
    assert_eq!(v["timestamp"], 0.04);

    // Asynchronous: 202, and the frame is processed.
    let r = raw_frame(&c, &base, "cam1", 2, Some(2), "?async=true")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let v: Value = r.json().await.unwrap();
    assert_eq!(
        (v["frame_id"].as_u64(), v["status"].as_str()),
        (Some(2), Some("queued"))
    );
    let mut processed = 0;
    for _ in 0..200 {
        let v: Value = get_json(&c, format!("{base}/v1/streams/cam1")).await;
        processed = v["stats"]["processed"].as_u64().unwrap();
        if processed == 3 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert_eq!(processed, 3);

    let v: Value = get_json(&c, format!("{base}/v1/streams")).await;
    assert_eq!(v["streams"].as_array().unwrap().len(), 1);
    let r = c
        .delete(format!("{base}/v1/streams/cam1"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    expect_error_for(
        c.get(format!("{base}/v1/streams/cam1")),
        404,
        "unknown_stream",
    )
    .await;
    expect_error_for(
        c.delete(format!("{base}/v1/streams/cam1")),
        404,
        "unknown_stream",
    )
    .await;
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frame_ids_gaps_conflicts_and_retries() {
    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({})).await;

    let first: Value = raw_frame(&c, &base, &id, 0, Some(5), "").send_json().await;
    assert_eq!(first["frame_id"], 5, "the first frame may start anywhere");
    // An exact retry returns the cached result.
    let r = raw_frame(&c, &base, &id, 0, Some(5), "")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["x-frame-retry"], "true");
    let again: Value = r.json().await.unwrap();
    assert_eq!(again, first);
    // Same id, other content: conflict. A gap, or an old id: conflict.
    expect_error_for(
        raw_frame(&c, &base, &id, 1, Some(5), ""),
        409,
        "frame_id_conflict",
    )
    .await;
    let m = expect_error_for(
        raw_frame(&c, &base, &id, 1, Some(7), ""),
        409,
        "frame_id_conflict",
    )
    .await;
    assert!(m.contains("contiguous"), "{m}");
    expect_error_for(
        raw_frame(&c, &base, &id, 1, Some(3), ""),
        409,
        "frame_id_conflict",
    )
    .await;
    let next: Value = raw_frame(&c, &base, &id, 1, Some(6), "").send_json().await;
    assert_eq!(next["frame_id"], 6);
    let auto: Value = raw_frame(&c, &base, &id, 1, None, "").send_json().await;
    assert_eq!(auto["frame_id"], 7);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_input_gets_json_errors_and_the_stream_keeps_working() {
    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    let url = format!("{base}/v1/streams/{id}/frames");
    let jpeg = jpeg_bytes(0);

    let post = |ct: &str, body: Vec<u8>| c.post(&url).header("content-type", ct).body(body);
    expect_error_for(
        post("image/jpeg", jpeg[..jpeg.len() / 2].to_vec()),
        400,
        "bad_frame",
    )
    .await;
    expect_error_for(post("image/png", jpeg.clone()), 400, "bad_frame").await;
    expect_error_for(post("image/jpeg", vec![]), 400, "bad_frame").await;
    expect_error_for(
        post("text/plain", b"hello".to_vec()),
        415,
        "unsupported_media_type",
    )
    .await;
    expect_error_for(
        c.post(&url).body(jpeg.clone()),
        415,
        "unsupported_media_type",
    )
    .await;
    // Raw frames: wrong size, missing and bad headers.
    let raw = |w: &str, h: &str, f: &str, n: usize| {
        c.post(&url)
            .header("content-type", "application/octet-stream")
            .header("x-frame-format", f)
            .header("x-frame-width", w)
            .header("x-frame-height", h)
            .body(vec![0u8; n])
    };
    let m = expect_error_for(raw("64", "48", "gray8", 100), 400, "bad_frame_size").await;
    assert!(m.contains("3072"), "{m}");
    expect_error_for(raw("64", "48", "gray16le", 3072), 400, "bad_frame_size").await;
    expect_error_for(raw("64", "x", "gray8", 3072), 400, "bad_header").await;
    expect_error_for(raw("64", "48", "rgb", 3072), 400, "bad_header").await;
    expect_error_for(
        c.post(&url)
            .header("content-type", "application/octet-stream")
            .body(vec![0u8; 10]),
        400,
        "bad_header",
    )
    .await;
    expect_error_for(
        raw_frame(&c, &base, &id, 0, None, "").header("x-frame-id", "-1"),
        400,
        "bad_header",
    )
    .await;
    expect_error_for(
        raw_frame(&c, &base, &id, 0, None, "").header("x-frame-timestamp", "soon"),
        400,
        "bad_header",
    )
    .await;
    expect_error_for(
        raw_frame(&c, &base, &id, 0, None, "?async=maybe"),
        400,
        "bad_query",
    )
    .await;
    // Unknown stream, unknown route, wrong method.
    expect_error_for(
        raw_frame(&c, &base, "nosuch", 0, None, ""),
        404,
        "unknown_stream",
    )
    .await;
    expect_error_for(c.get(format!("{base}/v2/nothing")), 404, "not_found").await;
    expect_error_for(
        c.put(format!("{base}/v1/streams")),
        405,
        "method_not_allowed",
    )
    .await;
    // Bad stream definitions.
    let create = |body: &str| {
        c.post(format!("{base}/v1/streams"))
            .header("content-type", "application/json")
            .body(body.to_string())
    };
    expect_error_for(create("{not json"), 400, "bad_json").await;
    expect_error_for(create("[1,2]"), 400, "bad_json").await;
    let m = expect_error_for(
create(r#"{"detector": "replay:/x", "colour": 1, "config": {"mdtc": {"det_thresold": 0.2}, "nosuch": {"a": 1}}}"#),
        400,
        "unknown_keys",
    )
    .await;
    for key in ["colour", "config.mdtc.det_thresold", "config.nosuch"] {
        assert!(m.contains(key), "{m}");
    }
    expect_error_for(create(r#"{"detector": "onnx-ish"}"#), 400, "bad_detector").await;
    expect_error_for(
        create(r#"{"detector": "replay:/nonexistent/dir"}"#),
        403,
        "not_allowed",
    )
    .await;
    expect_error_for(
        create(r#"{"detector": "replay:/x", "tracker": "nope"}"#),
        400,
        "bad_tracker",
    )
    .await;
    expect_error_for(
        create(r#"{"detector": "replay:/x", "config": {"mdtc": {"det_thresh": 3.0}}}"#),
        400,
        "bad_config",
    )
    .await;
    expect_error_for(
        create(r#"{"detector": "replay:/x", "config": {"server": {"workers": 3}}}"#),
        400,
        "bad_field",
    )
    .await;
    for id in ["a/b", ".hidden"] {
        expect_error_for(
            create(&format!(r#"{{"detector": "replay:/x", "id": "{id}"}}"#)),
            400,
            "bad_field",
        )
        .await;
    }
    expect_error_for(
        create(r#"{"detector": "replay:/x", "pace": "max"}"#),
        400,
        "bad_field",
    )
    .await;
    expect_error_for(
        create(&format!(
            r#"{{"detector": "replay:{}", "source": "/tmp/no/such/video.mp4"}}"#,
            dets.display()
        )),
        403,
        "not_allowed",
    )
    .await;
    expect_error_for(
        create(r#"{"detector": "replay:/x", "source": "gopher://x"}"#),
        400,
        "bad_source",
    )
    .await;
    let dup = format!(
        r#"{{"id": "{id}", "name": "clip", "detector": "replay:{}"}}"#,
        dets.display()
    );
    expect_error_for(create(&dup), 409, "stream_exists").await;

    // After all that, the stream still works.
    let r = raw_frame(&c, &base, &id, 0, None, "").send().await.unwrap();
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["frame_id"], 0);
    assert_eq!(v["absent"], false);
    let v: Value = get_json(&c, format!("{base}/v1/streams/{id}")).await;
    assert!(
        v["stats"]["dropped"]["decode_error"].as_u64().unwrap() >= 8,
        "{v}"
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn limits_body_frame_size_streams_detections() {
    let server = start(&[
        "server.limits.body_bytes=4000",
        "server.limits.frame_width=64",
        "server.limits.frame_height=40",
        "server.limits.frame_pixels=2000",
        "server.limits.streams=2",
        "server.limits.detections_per_frame=3",
    ])
    .await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    // 20 detections on frame 1.
    let rows: String = (0..20)
        .map(|i| format!("1,-1,{},5,4,4,0.{},0\n", i * 3, 10 + i))
        .collect();
    std::fs::write(tmp.path().join("clip.txt"), rows).unwrap();
    let id = create_stream(&c, &base, tmp.path(), json!({})).await;
    let url = format!("{base}/v1/streams/{id}/frames");
    let raw = |w: u32, h: u32| {
        c.post(&url)
            .header("content-type", "application/octet-stream")
            .header("x-frame-format", "gray8")
            .header("x-frame-width", w.to_string())
            .header("x-frame-height", h.to_string())
            .body(vec![7u8; (w * h) as usize])
    };
    expect_error_for(raw(64, 80), 413, "body_too_large").await;
    expect_error_for(raw(80, 10), 413, "frame_too_large").await;
    expect_error_for(raw(10, 50), 413, "frame_too_large").await;
    expect_error_for(raw(60, 40), 413, "frame_too_large").await; // 2400 pixels
    // A JPEG whose header says too large is refused before decoding.
    let big = image::GrayImage::from_raw(100, 10, vec![1; 1000]).unwrap();
    let mut jpeg = Vec::new();
    big.write_to(
        &mut std::io::Cursor::new(&mut jpeg),
        image::ImageFormat::Jpeg,
    )
    .unwrap();
    let r = c
        .post(&url)
        .header("content-type", "image/jpeg")
        .body(jpeg)
        .send()
        .await
        .unwrap();
    expect_error(r, 413, "frame_too_large").await;
    // Detections per frame: the best 3 of 20 reach the tracker.
    let v: Value = raw(40, 40).send_json().await;
    assert_eq!(v["detections"], 3, "{v}");
    let metrics = get_text(&c, format!("{base}/metrics")).await;
    assert!(
        metrics.contains(&format!(
            "uavtrack_detections_truncated_total{{stream=\"{id}\"}} 17"
        )),
        "{metrics}"
    );
    // Streams.
    create_stream(&c, &base, tmp.path(), json!({})).await;
    let r = c
        .post(format!("{base}/v1/streams"))
        .json(&json!({"detector": format!("replay:{}", tmp.path().display()), "name": "clip"}))
        .send()
        .await
        .unwrap();
    expect_error(r, 429, "too_many_streams").await;
    server.shutdown().await.unwrap();
}

/// Frames being decoded count against the queue: a burst gets 429 at once instead of piling
/// up bodies waiting for the decoders.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_waiting_to_decode_count_against_the_queue() {
    let server = start(&["server.workers=1", "server.limits.queue_depth=2"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 20);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    // Hold every decoder: admitted frames wait in decoding.
    let decoders = server.app.decode_pool.available_permits() as u32;
    let hold = server
        .app
        .decode_pool
        .clone()
        .acquire_many_owned(decoders)
        .await
        .unwrap();
    let mut burst = tokio::task::JoinSet::new();
    for t in 0..10u32 {
        let req = raw_frame(&c, &base, &id, t, None, "?async=true");
        burst.spawn(async move { req.send().await.unwrap().status().as_u16() });
    }
    // Eight are refused while the decoders are still held.
    let mut refused = 0;
    while refused < 8 {
        let s = tokio::time::timeout(std::time::Duration::from_secs(10), burst.join_next())
            .await
            .expect("refusals come before any decode")
            .unwrap()
            .unwrap();
        assert_eq!(s, 429);
        refused += 1;
    }
    drop(hold);
    let mut rest = Vec::new();
    while let Some(s) = burst.join_next().await {
        rest.push(s.unwrap());
    }
    assert_eq!(rest, [202, 202]);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_queue_answers_429_with_retry_after_and_loses_nothing_accepted() {
    let server = start(&["server.workers=1", "server.limits.queue_depth=2"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 20);
    let id = create_stream(&c, &base, &dets, json!({})).await;
    // Hold the only worker: frames wait in the queue.
    let hold = server.app.pool.clone().acquire_many_owned(1).await.unwrap();
    let r = raw_frame(&c, &base, &id, 0, None, "?async=true")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    // Wait until the worker has taken it (and blocks on the pool): the queue is then empty.
    let stream = server.app.stream(&id).unwrap();
    for _ in 0..500 {
        if stream.queue_len() == 0 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    assert_eq!(stream.queue_len(), 0);
    let mut accepted = 1;
    let mut refused = 0;
    for t in 1..6u32 {
        let r = raw_frame(&c, &base, &id, t, None, "?async=true")
            .send()
            .await
            .unwrap();
        match r.status().as_u16() {
            202 => accepted += 1,
            429 => {
                assert_eq!(r.headers()["retry-after"], "1");
                expect_error(r, 429, "queue_full").await;
                refused += 1;
            }
            s => panic!("status {s}"),
        }
    }
    // One frame taken by the (blocked) worker plus two waiting.
    assert_eq!((accepted, refused), (3, 3));
    drop(hold);
    // Every accepted frame is processed; the refused ones are counted.
    let mut v = Value::Null;
    for _ in 0..200 {
        v = get_json(&c, format!("{base}/v1/streams/{id}")).await;
        if v["stats"]["processed"] == 3 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert_eq!(v["stats"]["processed"], 3, "{v}");
    assert_eq!(v["stats"]["dropped"]["queue_full"], 3, "{v}");
    assert_eq!(v["stats"]["received"], 6, "{v}");
    server.shutdown().await.unwrap();
}
