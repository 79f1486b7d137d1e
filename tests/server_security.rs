//! The security boundary, tried as an attacker would against the shipped allow-lists: no local
//! path, internal URL, model file or replay folder of the client's choosing is opened; refusals
//! do not say whether a path exists; per-stream config cannot name programs or model folders;
//! other sites' pages are refused (HTTP and WebSocket); a public bind without tokens does not
//! start; tokens never come back in answers or metrics.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use common::server::*;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use uavtrack::config::Config;
use uavtrack::server::Server;

async fn post_stream(c: &reqwest::Client, base: &str, body: Value) -> reqwest::Response {
    c.post(format!("{base}/v1/streams"))
        .json(&body)
        .send()
        .await
        .unwrap()
}

/// A TCP listener that counts the connections made to it (an "internal service").
async fn counting_listener() -> (String, Arc<AtomicUsize>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let hits = Arc::new(AtomicUsize::new(0));
    let h = hits.clone();
    tokio::spawn(async move {
        while let Ok((sock, _)) = listener.accept().await {
            h.fetch_add(1, Ordering::SeqCst);
            drop(sock);
        }
    });
    (format!("http://{addr}/admin/video.mp4"), hits)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sources_and_detectors_the_operator_did_not_allow_are_refused_alike() {
    let server = start_strict(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let replay = format!("replay:{}", dets.display());

    // Local files: one answer whether the path exists or not.
    let exists = post_stream(
        &c,
        &base,
        json!({"detector": replay, "source": "/etc/passwd"}),
    )
    .await;
    let exists = expect_error(exists, 403, "not_allowed").await;
    let missing = post_stream(
        &c,
        &base,
        json!({"detector": replay, "source": "/etc/no-such-file"}),
    )
    .await;
    assert_eq!(expect_error(missing, 403, "not_allowed").await, exists);
    assert!(!exists.contains("/etc"), "{exists}");
    // ... also through file:// and ..
    let dotdot = format!("file://{}/../../../etc/passwd", dets.display());
    let r = post_stream(&c, &base, json!({"detector": replay, "source": dotdot})).await;
    assert_eq!(expect_error(r, 403, "not_allowed").await, exists);

    // Internal URLs: refused, and never connected to.
    let (url, hits) = counting_listener().await;
    let r = post_stream(&c, &base, json!({"detector": replay, "source": url})).await;
    expect_error(r, 403, "not_allowed").await;
    for sneaky in [
        url.replace("127.0.0.1", "2130706433"),
        url.replace("http://", "http://cam.local@"),
    ] {
        let r = post_stream(&c, &base, json!({"detector": replay, "source": sneaky})).await;
        expect_error(r, 403, "not_allowed").await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(hits.load(Ordering::SeqCst), 0, "the server connected");

    // Model files and replay folders of the client's choosing.
    let model = tmp.path().join("model.onnx");
    std::fs::write(&model, b"not a model").unwrap();
    for detector in [
        model.display().to_string(),
        "models/uavdet_ir.onnx".into(),
        "../models/uavdet_ir".into(),
        // Names with an extension would be files of the server's working directory.
        "Cargo.toml".into(),
        "README.md".into(),
        "x.ONNX".into(),
        replay.clone(),
    ] {
        let r = post_stream(&c, &base, json!({"detector": detector})).await;
        expect_error(r, 403, "not_allowed").await;
    }
    assert!(
        get_json(&c, format!("{base}/v1/streams")).await["streams"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn allowed_roots_open_what_is_under_them_and_nothing_else() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("allowed");
    let dets = write_dets(&root, "clip", 10);
    let private = write_dets(&tmp.path().join("private"), "clip", 10);
    #[cfg(unix)]
    std::os::unix::fs::symlink(&private, root.join("link")).unwrap();
    let set = format!(
        "server.sources.allowed_roots=[{:?}]",
        root.display().to_string()
    );
    let server = start_strict(&[&set]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let ok = post_stream(
        &c,
        &base,
        json!({"id": "ok", "name": "clip", "detector": format!("replay:{}", dets.display())}),
    )
    .await;
    assert_eq!(ok.status(), 201);
    for dir in [private.clone(), root.join("link"), root.join("../private")] {
        let r = post_stream(
            &c,
            &base,
            json!({"name": "clip", "detector": format!("replay:{}", dir.display())}),
        )
        .await;
        expect_error(r, 403, "not_allowed").await;
    }
    // The stream name is a file stem of the replay folder, never a path out of it.
    let r = post_stream(
        &c,
        &base,
        json!({"name": "../private/clip", "detector": format!("replay:{}", dets.display())}),
    )
    .await;
    expect_error(r, 400, "bad_field").await;
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn per_stream_config_cannot_name_programs_models_or_the_service() {
    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let replay = format!("replay:{}", dets.display());
    for config in [
        json!({"source": {"ffmpeg": "/bin/sh"}}),
        json!({"source.ffprobe": "/bin/sh"}),
        json!({"onnx": {"models_dir": "/"}}),
        json!({"onnx.model": "/tmp/x.onnx"}),
        json!({"server": {"workers": 1}}),
    ] {
        let r = post_stream(&c, &base, json!({"detector": replay, "config": config})).await;
        let m = expect_error(r, 400, "bad_field").await;
        assert!(m.contains("operator"), "{m}");
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn other_sites_pages_are_refused_on_http_and_websockets() {
    let server = start(&["server.allowed_origins=[\"https://ops.example.com\"]"]).await;
    let base = server.url();
    let own = base.clone();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({"id": "o"})).await;
    let ws = base.replacen("http://", "ws://", 1);

    let subscribe = |origin: &str| {
        let mut req = format!("{ws}/v1/streams/{id}/events")
            .into_client_request()
            .unwrap();
        req.headers_mut().insert("origin", origin.parse().unwrap());
        tokio_tungstenite::connect_async(req)
    };
    assert!(subscribe("https://evil.example").await.is_err());
    assert!(subscribe("null").await.is_err());
    assert!(subscribe(&own).await.is_ok(), "the service's own page");
    assert!(subscribe("https://ops.example.com").await.is_ok());

    let r = c
        .get(format!("{base}/v1/streams"))
        .header("origin", "https://evil.example")
        .send()
        .await
        .unwrap();
    expect_error(r, 403, "origin_not_allowed").await;
    let r = raw_frame(&c, &base, &id, 0, None, "")
        .header("origin", "https://evil.example")
        .send()
        .await
        .unwrap();
    expect_error(r, 403, "origin_not_allowed").await;
    // An allowed origin gets CORS answers, its preflight included.
    let r = c
        .get(format!("{base}/v1/streams"))
        .header("origin", "https://ops.example.com")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(
        r.headers()["access-control-allow-origin"],
        "https://ops.example.com"
    );
    let r = c
        .request(reqwest::Method::OPTIONS, format!("{base}/v1/streams"))
        .header("origin", "https://ops.example.com")
        .header("access-control-request-method", "POST")
        .header("access-control-request-headers", "content-type")
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    assert_eq!(
        r.headers()["access-control-allow-origin"],
        "https://ops.example.com"
    );
    // Clients that are not browsers send no Origin.
    assert_eq!(
        raw_frame(&c, &base, &id, 0, None, "")
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    server.shutdown().await.unwrap();
}

fn config(sets: &[&str]) -> Config {
    let mut all = vec![
        "server.default_detector=\"\"",
        "server.auth.tokens_env=\"\"",
    ];
    all.extend_from_slice(sets);
    Config::load(None, &all.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_public_bind_without_tokens_does_not_start_unless_the_operator_opts_in() {
    let public = "server.bind=\"0.0.0.0:0\"";
    let err = Server::start(config(&[public]))
        .await
        .err()
        .expect("refused");
    let m = format!("{err:#}");
    assert!(
        m.contains("server.auth.allow_public_bind_without_tokens"),
        "{m}"
    );
    let with_tokens = Server::start(config(&[public, "server.auth.tokens=[\"t0k\"]"]))
        .await
        .unwrap();
    with_tokens.shutdown().await.unwrap();
    let opted_in = Server::start(config(&[
        public,
        "server.auth.allow_public_bind_without_tokens=true",
    ]))
    .await
    .unwrap();
    opted_in.shutdown().await.unwrap();
    let loopback = Server::start(config(&["server.bind=\"127.0.0.1:0\""]))
        .await
        .unwrap();
    loopback.shutdown().await.unwrap();
    // A bad allow-list is a start error naming its key.
    let err = Server::start(config(&["server.sources.allowed_urls=[\"10.0.0.1\"]"]))
        .await
        .err()
        .expect("refused");
    assert!(format!("{err:#}").contains("server.sources.allowed_urls"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_never_come_back_in_answers_or_metrics() {
    let server = start(&["server.auth.tokens=[\"good-token\"]"]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let secret = "SECRET-tok-7731";
    let mut answers = Vec::new();
    for path in [
        format!("/v1/streams?access_token={secret}"),
        format!("/v1/streams/x/events?access_token={secret}"),
        format!("/nowhere?access_token={secret}"),
        format!("/v1/streams/nope?access_token=good-token&x={secret}"),
    ] {
        let r = c.get(format!("{base}{path}")).send().await.unwrap();
        answers.push(r.text().await.unwrap());
    }
    let r = c
        .get(format!("{base}/v1/streams"))
        .bearer_auth(secret)
        .send()
        .await
        .unwrap();
    answers.push(r.text().await.unwrap());
    answers.push(get_text(&c, format!("{base}/metrics")).await);
    for a in &answers {
        assert!(!a.contains(secret) && !a.contains("good-token"), "{a}");
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_serves_https_to_a_real_client_and_plain_http_gets_nothing() {
    if !common::have_tools(
        &[("openssl", "version"), ("curl", "--version")],
        "openssl/curl not found (bash scripts/setup.sh installs them)",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (cert, key) = (tmp.path().join("cert.pem"), tmp.path().join("key.pem"));
    let made = std::process::Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
        ])
        .args(["-nodes", "-days", "1", "-subj", "/CN=127.0.0.1"])
        .args(["-addext", "subjectAltName=IP:127.0.0.1"])
        .arg("-keyout")
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let sets = [
        format!("server.tls.cert_path={:?}", cert.display().to_string()),
        format!("server.tls.key_path={:?}", key.display().to_string()),
    ];
    let server = start(&sets.iter().map(String::as_str).collect::<Vec<_>>()).await;
    let base = server.url();
    assert!(base.starts_with("https://"), "{base}");
    let curl = |args: Vec<String>| {
        std::process::Command::new("curl")
            .args(["-s", "--max-time", "10"])
            .args(args)
            .output()
            .unwrap()
    };
    let (cert_s, base_s) = (cert.display().to_string(), base.clone());
    let ok = tokio::task::spawn_blocking(move || {
        curl(vec!["--cacert".into(), cert_s, format!("{base_s}/healthz")])
    })
    .await
    .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(
        serde_json::from_slice::<Value>(&ok.stdout).unwrap()["status"],
        "ok"
    );
    // The certificate is checked: without it, curl refuses; plain HTTP gets no answer.
    let base_s = base.clone();
    let untrusted = tokio::task::spawn_blocking(move || curl(vec![format!("{base_s}/healthz")]))
        .await
        .unwrap();
    assert!(!untrusted.status.success());
    let plain = base.replacen("https://", "http://", 1);
    let r = reqwest::Client::new()
        .get(format!("{plain}/healthz"))
        .timeout(Duration::from_secs(5))
        .send()
        .await;
    assert!(r.is_err() || !r.unwrap().status().is_success());
    server.shutdown().await.unwrap();
    // Half a TLS config is a config error.
    let half = Config::load(
        None,
        &[format!(
            "server.tls.cert_path={:?}",
            cert.display().to_string()
        )],
    );
    assert!(half.is_err());
}

/// `serve --demo` widens nothing: its stream is the operator's own, and its clip, detections and
/// folder stay out of what a client may open.
#[test]
fn the_demo_stream_runs_but_clients_cannot_open_its_files() {
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    let dets = write_dets(&tmp.path().join("dets"), "clip", 5);
    let args: Vec<String> = [
        "--demo",
        "--demo-dir",
        &demo.display().to_string(),
        "--set",
        // The generated clip (no model, no shared video needed).
        "server.default_detector=\"\"",
        "--set",
        &format!(
            "server.sources.allowed_roots=[{:?}]",
            dets.display().to_string()
        ),
    ]
    .map(String::from)
    .to_vec();
    let server = ServeProcess::start(&args, &[("UAVTRACK_TOKENS", "")]);
    let base = server.base.clone();
    tokio::runtime::Runtime::new().unwrap().block_on(async {
        let c = reqwest::Client::new();
        // The generated clip (150 PNG frames) takes a few seconds to write in a debug build.
        let mut running = false;
        for _ in 0..1200 {
            let v = get_json(&c, format!("{base}/v1/streams")).await;
            if v["streams"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s["id"] == "demo")
            {
                running = true;
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert!(running, "the demo stream never started");
        let replay = format!("replay:{}", dets.display());
        for source in [demo.join("clip"), demo.join("detections"), demo.clone()] {
            let r = c
                .post(format!("{base}/v1/streams"))
                .json(&json!({"detector": replay, "source": source.display().to_string()}))
                .send()
                .await
                .unwrap();
            expect_error(r, 403, "not_allowed").await;
        }
        let r = c
            .post(format!("{base}/v1/streams"))
            .json(&json!({"detector": format!("replay:{}", demo.join("detections").display())}))
            .send()
            .await
            .unwrap();
        expect_error(r, 403, "not_allowed").await;
    });
}

/// DNS rebinding: a page of `evil.example` whose name was made to resolve to 127.0.0.1 is
/// same-origin with the service, so with auth off the service answers only to its IP addresses,
/// `localhost` and the host names the operator lists; with tokens, auth guards every route.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_auth_off_only_allowed_host_names_are_answered() {
    let server = start_strict(&[
        "server.allowed_hosts=[\"cam.example\"]",
        "server.allowed_origins=[\"https://ops.example.com\"]",
    ])
    .await;
    let base = server.url();
    let port = base.rsplit(':').next().unwrap().to_string();
    let c = reqwest::Client::new();
    let get = |host: String| {
        c.get(format!("{base}/v1/streams"))
            .header("host", host)
            .send()
    };
    for host in [
        format!("evil.example:{port}"),
        "evil.example".into(),
        "localhost.evil.example".into(),
    ] {
        expect_error(get(host).await.unwrap(), 403, "host_not_allowed").await;
    }
    // The web page too.
    let r = c
        .get(format!("{base}/"))
        .header("host", format!("evil.example:{port}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    for host in [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("[::1]:{port}"),
        format!("cam.example:{port}"),
        format!("ops.example.com:{port}"),
    ] {
        let r = get(host.clone()).await.unwrap();
        assert_eq!(r.status(), 200, "{host}");
    }
    server.shutdown().await.unwrap();

    // With tokens, the token decides, whatever the host.
    let server = start_strict(&["server.auth.tokens=[\"t0k\"]"]).await;
    let base = server.url();
    let r = c
        .get(format!("{base}/v1/streams"))
        .header("host", "evil.example")
        .bearer_auth("t0k")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    server.shutdown().await.unwrap();
}
