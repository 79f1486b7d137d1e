//! Request parsing: frame headers (Content-Type, X-Frame-*), stream definitions (JSON with config
//! overrides, and the policy's checks of their sources and detectors), source URLs and browser
//! origins against allow-lists, the ingest WebSocket's JSON header, and bearer tokens in headers
//! and query strings. Input: up to five parts separated by 0xFF bytes.
#![no_main]

use std::sync::{Arc, OnceLock};

use libfuzzer_sys::fuzz_target;
use uavtrack::config::Config;
use uavtrack::server::{App, auth, decode, ingest::WsFrameHeader, streams};

fn app() -> &'static Arc<App> {
    static APP: OnceLock<Arc<App>> = OnceLock::new();
    APP.get_or_init(|| {
        // Allow-lists with entries, so the checks get past "nothing is allowed".
        let sets = [
            format!("server.sources.allowed_roots=[{:?}]", std::env::temp_dir().display().to_string()),
            "server.sources.allowed_urls=[\"rtsp://*.cams.example\", \"http://10.0.0.7:8554\"]".to_string(),
            "server.allowed_origins=[\"https://ops.example.com\"]".to_string(),
        ];
        App::new(Config::load(None, &sets).expect("fuzz config")).expect("fuzz app")
    })
}

fuzz_target!(|data: &[u8]| {
    let parts: Vec<&[u8]> = data.splitn(5, |b| *b == 0xFF).collect();
    let text = |i: usize| parts.get(i).and_then(|p| std::str::from_utf8(p).ok());
    let _ = decode::describe(text(0), text(1), text(2), text(3));
    if let Some(uri) = text(0) {
        let mut req = axum::http::Request::builder().uri(format!("/v1/streams?{uri}"));
        if let Some(h) = parts.get(1) {
            req = req.header("authorization", *h);
        }
        if let Ok(req) = req.body(axum::body::Body::empty()) {
            let _ = auth::presented(&req);
            let _ = auth::allowed(app(), &req);
        }
    }
    if let Some(url) = text(3) {
        let _ = app().policy.source(url);
        let _ = app().policy.origin_allowed(url, text(2));
    }
    if let Some(json) = parts.get(4) {
        if let Ok(v) = serde_json::from_slice::<serde_json::Value>(json) {
            let _ = streams::parse_spec(app(), &v, false);
        }
        let _ = serde_json::from_slice::<WsFrameHeader>(json);
    }
});
