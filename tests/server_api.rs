//! The API documents in `api/` against the running server: every documented route is served and
//! nothing else is, real HTTP answers match the OpenAPI schemas, and real WebSocket messages
//! (events, subscriber messages, ingest replies) match `api/events.schema.json`.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::time::Duration;

use common::server::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::connect_async;
use tokio_tungstenite::tungstenite::Message;
use uavtrack::server::error::{ApiError, ErrorCode};
use uavtrack::server::events::message::*;
use uavtrack::server::events::{Event, EventLog, Notice};
use uavtrack::server::routes::ROUTES;
use uavtrack::track::{EndReason, TargetState, TrackState};

fn api(file: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("api").join(file)).unwrap()
}

fn events_schema() -> Value {
    serde_json::from_str(&api("events.schema.json")).unwrap()
}

fn openapi() -> Value {
    serde_yaml::from_str(&api("openapi.yaml")).unwrap()
}

/// Validates `instance` against `schema_ref` (`#/components/schemas/X` or `#/$defs/X`) with the
/// OpenAPI components and the events schema's `$defs` in one root (OpenAPI 3.1 schemas are JSON
/// Schema 2020-12).
struct Checker {
    root: Value,
}

impl Checker {
    fn new() -> Self {
        let doc = openapi();
        let components = serde_json::to_string(&doc["components"])
            .unwrap()
            .replace("./events.schema.json#/$defs/", "#/$defs/");
        Self {
            root: json!({
                "components": serde_json::from_str::<Value>(&components).unwrap(),
                "$defs": events_schema()["$defs"],
            }),
        }
    }

    fn check(&self, schema_ref: &str, instance: &Value) {
        let schema_ref = schema_ref.replace("./events.schema.json#/$defs/", "#/$defs/");
        let mut schema = self.root.clone();
        schema["$ref"] = schema_ref.clone().into();
        let v = jsonschema::draft202012::new(&schema).expect("schema compiles");
        let errors: Vec<String> = v
            .iter_errors(instance)
            .map(|e| format!("{} at {}", e, e.instance_path))
            .collect();
        assert!(
            errors.is_empty(),
            "{instance} does not match {schema_ref}: {errors:?}"
        );
    }
}

/// Validates a WebSocket message against the whole events schema (exactly one kind matches).
fn check_message(v: &Value) {
    let validator = jsonschema::draft202012::new(&events_schema()).expect("events schema compiles");
    let errors: Vec<String> = validator.iter_errors(v).map(|e| e.to_string()).collect();
    assert!(
        errors.is_empty(),
        "message {v} does not match events.schema.json: {errors:?}"
    );
}

/// The documented response schema of `path` `method` `status` for JSON answers.
fn response_ref(doc: &Value, path: &str, method: &str, status: u16) -> Option<String> {
    let resp = &doc["paths"][path][method]["responses"][status.to_string()];
    let resp = match resp.get("$ref").and_then(Value::as_str) {
        Some(r) => &doc["components"]["responses"][r.rsplit('/').next().unwrap()],
        None => resp,
    };
    let schema = resp.pointer("/content/application~1json/schema")?;
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => Some(r.to_string()),
        None => Some(format!("INLINE:{schema}")),
    }
}

async fn check_http(
    checker: &Checker,
    doc: &Value,
    path: &str,
    method: &str,
    resp: reqwest::Response,
) -> Value {
    let status = resp.status().as_u16();
    assert!(
        doc["paths"][path][method]["responses"]
            .get(status.to_string())
            .is_some(),
        "{method} {path} answered {status}, which is not documented"
    );
    let body: Value = resp.json().await.unwrap_or(Value::Null);
    match response_ref(doc, path, method, status) {
        Some(r) if r.starts_with("INLINE:") => {
            let inline: Value = serde_json::from_str(&r["INLINE:".len()..]).unwrap();
            let mut schema = checker.root.clone();
            for (k, v) in inline.as_object().unwrap() {
                schema[k] = v.clone();
            }
            let v = jsonschema::draft202012::new(&schema).unwrap();
            assert!(v.is_valid(&body), "{method} {path} {status}: {body}");
        }
        Some(r) => checker.check(&r, &body),
        None => {}
    }
    body
}

#[test]
fn openapi_documents_exactly_the_served_routes() {
    let doc = openapi();
    let mut documented = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in ["get", "post", "put", "delete", "patch"] {
            if item.get(method).is_some() {
                documented.insert((method.to_uppercase(), path.clone()));
            }
        }
    }
    let served: BTreeSet<(String, String)> = ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    assert_eq!(documented, served);
    // Both schema files compile.
    jsonschema::draft202012::new(&events_schema()).unwrap();
    let ck = Checker::new();
    ck.check(
        "#/components/schemas/Error",
        &json!({"error": {"code": "bad_json", "message": "y"}}),
    );
    // The checker does reject what does not match.
    let mut schema = ck.root.clone();
    schema["$ref"] = "#/$defs/frame".into();
    let v = jsonschema::draft202012::new(&schema).unwrap();
    assert!(!v.is_valid(&json!({"type": "frame"})));
    schema["$ref"] = "#/components/schemas/Error".into();
    let v = jsonschema::draft202012::new(&schema).unwrap();
    assert!(
        !v.is_valid(&json!({"error": {"code": "no_such_code", "message": "y"}})),
        "codes are a closed list"
    );
    schema["$ref"] = "#/components/schemas/Stream".into();
    let v = jsonschema::draft202012::new(&schema).unwrap();
    assert!(!v.is_valid(&json!({"id": "a"})));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn running_server_matches_the_openapi_document() {
    let server = start(&["server.limits.streams=3"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let doc = openapi();
    let ck = Checker::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);

    // Every route is served (a WebSocket route answers a plain GET with 400 not_websocket, an
    // unmatched path would be 404 not_found).
    for (method, path) in ROUTES {
        let url = format!("{base}{}", path.replace("{id}", "nosuch"));
        let r = c
            .request(method.parse().unwrap(), &url)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        let text = r.text().await.unwrap();
        assert_ne!(status, 405, "{method} {path}");
        assert!(
            !(status == 404 && text.contains("\"not_found\"") && !path.contains("frame.jpg")),
            "{method} {path}: {text}"
        );
    }

    let p = "/v1/streams";
    let created = check_http(&ck, &doc, p, "post", c.post(format!("{base}{p}")).json(&json!({"id": "a", "name": "clip", "detector": format!("replay:{}", dets.display())})).send().await.unwrap()).await;
    assert_eq!(created["id"], "a");
    // Each documented response, in order (frames 0, 1, then a gap, then bad bodies).
    let fp = "/v1/streams/{id}/frames";
    let cases = [
        (
            p,
            "post",
            c.post(format!("{base}{p}")).json(&json!({"bad": 1})),
        ),
        (p, "get", c.get(format!("{base}{p}"))),
        (
            "/v1/streams/{id}",
            "get",
            c.get(format!("{base}/v1/streams/a")),
        ),
        (
            "/v1/streams/{id}",
            "get",
            c.get(format!("{base}/v1/streams/zz")),
        ),
        (fp, "post", raw_frame(&c, &base, "a", 0, None, "")),
        (
            fp,
            "post",
            raw_frame(&c, &base, "a", 1, None, "?async=true"),
        ),
        (fp, "post", raw_frame(&c, &base, "a", 1, Some(9), "")),
        (
            fp,
            "post",
            c.post(format!("{base}/v1/streams/a/frames"))
                .header("content-type", "image/gif")
                .body("GIF89a"),
        ),
        (
            fp,
            "post",
            c.post(format!("{base}/v1/streams/a/frames"))
                .header("content-type", "image/jpeg")
                .body(vec![0xFF, 0xD8, 0xFF, 0]),
        ),
        ("/readyz", "get", c.get(format!("{base}/readyz"))),
        ("/healthz", "get", c.get(format!("{base}/healthz"))),
    ];
    for (path, method, request) in cases {
        check_http(&ck, &doc, path, method, request.send().await.unwrap()).await;
    }
    for (path, ct) in [
        ("/", "text/html"),
        ("/ui/app.js", "text/javascript"),
        ("/ui/style.css", "text/css"),
        ("/openapi.yaml", "application/yaml"),
        ("/metrics", "text/plain"),
    ] {
        let r = c.get(format!("{base}{path}")).send().await.unwrap();
        assert_eq!(r.status(), 200);
        let got = r.headers()["content-type"].to_str().unwrap().to_string();
        assert!(got.starts_with(ct), "{path}: {got}");
        assert!(
            doc["paths"][path]["get"]["responses"]["200"]["content"]
                .get(ct)
                .is_some(),
            "{path} documents {ct}"
        );
    }
    // The page's frame is a JPEG once a frame was processed.
    for _ in 0..100 {
        if server.app.stream("a").unwrap().is_idle() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let r = c
        .get(format!("{base}/v1/streams/a/frame.jpg"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["content-type"], "image/jpeg");
    assert_eq!(&r.bytes().await.unwrap()[..3], &[0xFF, 0xD8, 0xFF]);
    let r = c
        .delete(format!("{base}/v1/streams/a"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    check_http(
        &ck,
        &doc,
        "/v1/streams/{id}",
        "delete",
        c.delete(format!("{base}/v1/streams/a"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    server.shutdown().await.unwrap();
}

fn write_png_clip(dir: &Path, n: u32) {
    std::fs::create_dir_all(dir).unwrap();
    for t in 0..n {
        let img = image::GrayImage::from_raw(64, 48, frame_bytes(t)).unwrap();
        img.save(dir.join(format!("{t:03}.png"))).unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_websocket_messages_match_the_schema() {
    let server = start(&["server.replay_buffer=64"]).await;
    let base = server.url();
    let ws_base = base.replacen("http://", "ws://", 1);
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    // Detections on frames 0-3 and 6-7: present, absent (lost), present.
    let rows: String = [0, 1, 2, 3, 6, 7]
        .iter()
        .map(|t| format!("{},-1,{},20,12,10,0.9,0\n", t + 1, 10 + 2 * t))
        .collect();
    std::fs::write(tmp.path().join("clip.txt"), rows).unwrap();
    let clip = tmp.path().join("clip");
    write_png_clip(&clip, 10);
    // A source stream (image folder, as fast as processed): source running/ended, frames.
    let r = c
        .post(format!("{base}/v1/streams"))
        .json(&json!({"id": "src", "name": "clip", "detector": format!("replay:{}", tmp.path().display()), "source": clip.display().to_string(), "pace": "max"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let mut kinds = BTreeSet::new();
    let (mut sub, _) = connect_async(format!("{ws_base}/v1/streams/src/events?since=0"))
        .await
        .unwrap();
    let mut ended = false;
    while !ended {
        let m = tokio::time::timeout(Duration::from_secs(10), sub.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            check_message(&v);
            ended = v["type"] == "source" && v["status"] == "ended";
            kinds.insert(v["type"].as_str().unwrap().to_string());
        }
    }
    // Delete: absent (stream_deleted) is not due (the target was absent at the end), stream_end is.
    c.delete(format!("{base}/v1/streams/src"))
        .send()
        .await
        .unwrap();
    loop {
        match tokio::time::timeout(Duration::from_secs(10), sub.next())
            .await
            .unwrap()
        {
            Some(Ok(Message::Text(t))) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                check_message(&v);
                kinds.insert(v["type"].as_str().unwrap().to_string());
            }
            Some(Ok(Message::Close(_))) | None => break,
            _ => {}
        }
    }
    for k in [
        "hello",
        "source",
        "present",
        "absent",
        "frame",
        "stream_end",
    ] {
        assert!(kinds.contains(k), "{k} not seen: {kinds:?}");
    }

    // Ingest socket: header + raw frame, a JPEG without header, a bad header, a non-image.
    let dets = write_dets(&tmp.path().join("d2"), "clip", 10);
    create_stream(&c, &base, &dets, json!({"id": "ing"})).await;
    let (mut all, _) = connect_async(format!("{ws_base}/v1/events")).await.unwrap();
    let (mut ing, _) = connect_async(format!("{ws_base}/v1/streams/ing/ingest"))
        .await
        .unwrap();
    ing.send(Message::Text(
        r#"{"format":"gray8","width":64,"height":48,"frame_id":0,"timestamp":0.5}"#.into(),
    ))
    .await
    .unwrap();
    ing.send(Message::Binary(frame_bytes(0).into()))
        .await
        .unwrap();
    ing.send(Message::Binary(jpeg_bytes(1).into()))
        .await
        .unwrap();
    ing.send(Message::Text(r#"{"format":"bmp"}"#.into()))
        .await
        .unwrap();
    ing.send(Message::Binary(vec![1u8, 2, 3].into()))
        .await
        .unwrap();
    ing.send(Message::Text("{not json".into())).await.unwrap();
    let mut replies = Vec::new();
    while replies.len() < 4 {
        if let Message::Text(t) = tokio::time::timeout(Duration::from_secs(10), ing.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap()
        {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            check_message(&v);
            replies.push(v);
        }
    }
    assert_eq!(
        (replies[0]["type"].as_str(), replies[0]["frame_id"].as_u64()),
        (Some("frame"), Some(0))
    );
    assert_eq!(replies[0]["timestamp"], 0.5);
    assert_eq!(
        (replies[1]["type"].as_str(), replies[1]["frame_id"].as_u64()),
        (Some("frame"), Some(1))
    );
    assert_eq!(replies[2]["type"], "error");
    assert_eq!(replies[3]["error"]["code"], "bad_json");
    ing.close(None).await.unwrap();
    for _ in 0..3 {
        let m = tokio::time::timeout(Duration::from_secs(10), all.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            check_message(&serde_json::from_str(t.as_str()).unwrap());
        }
    }
    // Subscriber messages as the server writes them.
    for text in [
        Notice::gap("s", 2, 5),
        Notice::Lagged {
            stream: Some("s"),
            missed: 3,
        },
        Notice::Lagged {
            stream: None,
            missed: 1,
        },
        Notice::Hello {
            stream: None,
            next_seq: None,
        },
        Notice::Hello {
            stream: Some("s"),
            next_seq: Some(1),
        },
    ] {
        check_message(&serde_json::from_str(&text.to_json()).unwrap());
    }
    // Every kind of stream message, as a log numbers it, including the ones a short session
    // rarely sends (stopped reports, pipeline restarts).
    let (global, _) = tokio::sync::broadcast::channel(4);
    let log = EventLog::new("s", 64, 4, global, 1, None);
    for event in every_event() {
        let v = log.publish(&event).value();
        assert_eq!(v["type"], event.kind());
        check_message(&v);
    }
    // A wrong message is caught by the schema (the test can fail).
    let validator = jsonschema::draft202012::new(&events_schema()).unwrap();
    assert!(!validator.is_valid(&json!({"type": "frame", "seq": 0})));
    assert!(!validator.is_valid(&json!({"type": "gap", "stream": "s", "from": 1})));
    server.shutdown().await.unwrap();
}

/// One of each stream message (both modes, every reason type).
fn every_event() -> Vec<Event> {
    let track = |state| TrackJson {
        id: 1,
        class: Some("drone".into()),
        bbox: [1.0, 2.0, 3.0, 4.0],
        score: Some(0.5),
        state,
        ncc: Some(0.9),
    };
    let frame = |mode, state, tracks: Vec<TrackJson>| {
        Event::Frame(Box::new(FrameReport {
            frame_id: 3,
            timestamp: None,
            server_time: 1.5,
            width: 64,
            height: 48,
            tracks: FrameTracks {
                mode,
                state,
                ncc: None,
                absent: tracks.is_empty(),
                tracks,
            },
            detections: 2,
            input_size: [320, 256],
            latency_ms: LatencyMs {
                queue: 0.1,
                decode: 0.2,
                resize: 0.3,
                session_wait: 0.0,
                detect: 4.0,
                track: 0.01,
                total: 5.0,
            },
            fps: 30.0,
        }))
    };
    let (single, multi) = (
        TrackStatus::Single(TargetState::Verified),
        TrackStatus::Multi(TrackState::Lost),
    );
    let source = |status, retry_in_s, frames| {
        Event::Source(SourceReport {
            status,
            url: Some("rtsp://camera/1".into()),
            message: None,
            attempt: 2,
            retry_in_s,
            frames,
        })
    };
    vec![
        frame(
            Mode::Single,
            Some(TargetState::Verified),
            vec![track(single)],
        ),
        frame(Mode::Single, Some(TargetState::Absent), vec![]),
        frame(Mode::Multi, None, vec![track(multi), track(multi)]),
        Event::Present {
            frame_id: 3,
            timestamp: Some(0.1),
            track: track(single),
        },
        Event::Absent {
            frame_id: 3,
            timestamp: None,
            track_id: None,
            reason: AbsentReason::Start,
        },
        Event::Absent {
            frame_id: 3,
            timestamp: Some(0.1),
            track_id: Some(1),
            reason: AbsentReason::Stopped(StopReason::PipelineRestarted),
        },
        Event::New {
            frame_id: 3,
            timestamp: None,
            track: track(multi),
        },
        Event::Update {
            frame_id: 3,
            timestamp: None,
            track: track(multi),
            previous: Previous {
                state: TrackStatus::Multi(TrackState::Confirmed),
                class: None,
            },
        },
        Event::End {
            frame_id: 3,
            timestamp: None,
            track: track(TrackStatus::Multi(TrackState::Removed)),
            reason: EndCause::Tracker(EndReason::Expired),
        },
        Event::End {
            frame_id: 3,
            timestamp: None,
            track: track(multi),
            reason: EndCause::Stopped(StopReason::Shutdown),
        },
        source("running", None, None),
        source("retrying", Some(2.0), None),
        source("ended", None, Some(300)),
        Event::Dropped {
            frame_id: 3,
            reason: "queue_full_oldest",
        },
        Event::Error {
            frame_id: 3,
            error: ApiError::bad_request(ErrorCode::PipelinePanic, "restarted"),
        },
        Event::StreamEnd {
            reason: StopReason::StreamDeleted,
        },
    ]
}
