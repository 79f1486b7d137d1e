//! Helpers for tests of the service: an in-process server on 127.0.0.1 with a port chosen by
//! the OS, the real binary as a child process, replay detections, and small frames.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use uavtrack::config::Config;
use uavtrack::server::Server;

/// Starts a server on 127.0.0.1:0 with the defaults and `sets` (`--set` syntax). Sources and
/// replay folders are allowed under the temp folder (the tests' fixtures) and the shared data,
/// and live URLs on 127.0.0.1 (the tests' fake cameras); `start_strict` allows none.
pub async fn start(sets: &[&str]) -> Server {
    let roots = [std::env::temp_dir(), uavtrack::config::shared_dir()]
        .iter()
        .map(|p| format!("{:?}", p.display().to_string()))
        .collect::<Vec<_>>()
        .join(", ");
    let mut all: Vec<String> = vec![
        format!("server.sources.allowed_roots=[{roots}]"),
        "server.sources.allowed_urls=[\"http://127.0.0.1\", \"tcp://127.0.0.1\"]".into(),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    start_strict(&all.iter().map(String::as_str).collect::<Vec<_>>()).await
}

/// Starts a server on 127.0.0.1:0 with the shipped allow-lists (nothing allowed) and `sets`.
pub async fn start_strict(sets: &[&str]) -> Server {
    let mut all: Vec<String> = vec![
        "server.bind=\"127.0.0.1:0\"".into(),
        "server.auth.tokens_env=\"\"".into(),
        // Streams in these tests name their detector; tests of the default model set it.
        "server.default_detector=\"\"".into(),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    let config = Config::load(None, &all).expect("test config");
    Server::start(config).await.expect("server starts")
}

/// `uavtrack serve --bind 127.0.0.1:0 ARGS` as a child process, killed when dropped (also when
/// an assertion fails mid-test). Its stderr is read to the end, so it never blocks on a full pipe.
pub struct ServeProcess {
    pub child: Child,
    /// Where it listens, from its "serving on URL" line.
    pub base: String,
    log: Option<std::thread::JoinHandle<String>>,
}

impl ServeProcess {
    /// Starts it with `env` set and waits until it says where it listens.
    pub fn start(args: &[String], env: &[(&str, &str)]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_uavtrack"));
        cmd.args(["serve", "--bind", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().expect("start uavtrack serve");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let log = std::thread::spawn(move || {
            let mut all = String::new();
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line.clone()); // no receiver once the URL is known
                all.push_str(&line);
                all.push('\n');
            }
            all
        });
        let base = loop {
            let line = rx
                .recv_timeout(Duration::from_secs(60))
                .expect("the server says where it listens");
            if let Some(rest) = line.split("serving on ").nth(1) {
                break rest.split_whitespace().next().unwrap().to_string();
            }
        };
        Self {
            child,
            base,
            log: Some(log),
        }
    }

    /// SIGKILL: no shutdown code runs.
    pub fn kill(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// Everything it wrote to stderr (call once it has exited).
    pub fn log(&mut self) -> String {
        self.log
            .take()
            .map(|h| h.join().unwrap())
            .unwrap_or_default()
    }
}

impl Drop for ServeProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// GETs `url` and parses the JSON body (any status).
pub async fn get_json(client: &reqwest::Client, url: impl reqwest::IntoUrl) -> serde_json::Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

/// GETs `url` and returns the body text (any status), e.g. a metrics scrape.
pub async fn get_text(client: &reqwest::Client, url: impl reqwest::IntoUrl) -> String {
    client.get(url).send().await.unwrap().text().await.unwrap()
}

/// `request.send_json().await`: sends, expects an answer, parses its JSON body (any status).
pub trait SendJson {
    fn send_json(self) -> impl std::future::Future<Output = serde_json::Value> + Send;
}

impl SendJson for reqwest::RequestBuilder {
    async fn send_json(self) -> serde_json::Value {
        self.send().await.unwrap().json().await.unwrap()
    }
}

/// Writes `DIR/NAME.txt` with one confident detection per frame for `frames` frames: a 12x10
/// box moving right by 2 px per frame from (10, 20), like [`frame_bytes`] draws.
pub fn write_dets(dir: &Path, name: &str, frames: u32) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let rows: String = (0..frames)
        .map(|t| format!("{},-1,{},20,12,10,0.9,0\n", t + 1, 10 + 2 * t))
        .collect();
    std::fs::write(dir.join(format!("{name}.txt")), rows).unwrap();
    dir.to_path_buf()
}

/// A 64x48 grey frame with a bright 12x10 square at (10 + 2t, 20).
pub fn frame_bytes(t: u32) -> Vec<u8> {
    let mut v = vec![0u8; 64 * 48];
    for y in 0..48u32 {
        for x in 0..64u32 {
            let inside = (10 + 2 * t..22 + 2 * t).contains(&x) && (20..30).contains(&y);
            v[(y * 64 + x) as usize] = if inside { 200 } else { 30 + (x as u8 % 7) };
        }
    }
    v
}

pub fn jpeg_bytes(t: u32) -> Vec<u8> {
    let img = image::GrayImage::from_raw(64, 48, frame_bytes(t)).unwrap();
    let mut out = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut out),
        image::ImageFormat::Jpeg,
    )
    .unwrap();
    out
}

/// POSTs a raw gray8 64x48 frame.
pub fn raw_frame(
    client: &reqwest::Client,
    base: &str,
    stream: &str,
    t: u32,
    id: Option<u64>,
    query: &str,
) -> reqwest::RequestBuilder {
    let mut r = client
        .post(format!("{base}/v1/streams/{stream}/frames{query}"))
        .header("content-type", "application/octet-stream")
        .header("x-frame-format", "gray8")
        .header("x-frame-width", "64")
        .header("x-frame-height", "48")
        .body(frame_bytes(t));
    if let Some(id) = id {
        r = r.header("x-frame-id", id.to_string());
    }
    r
}

/// Creates a stream with replay detections for `frames` frames; returns its id.
pub async fn create_stream(
    client: &reqwest::Client,
    base: &str,
    dets: &Path,
    extra: serde_json::Value,
) -> String {
    let mut body = serde_json::json!({
        "name": "clip",
        "detector": format!("replay:{}", dets.display()),
    });
    if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
        for (k, v) in e {
            b.insert(k.clone(), v.clone());
        }
    }
    let r = client
        .post(format!("{base}/v1/streams"))
        .json(&body)
        .send()
        .await
        .unwrap();
    let status = r.status();
    let v: serde_json::Value = r.json().await.unwrap();
    assert_eq!(status, 201, "{v}");
    v["id"].as_str().unwrap().to_string()
}

/// Sends `request` and checks its JSON error, as [`expect_error`].
pub async fn expect_error_for(request: reqwest::RequestBuilder, status: u16, code: &str) -> String {
    expect_error(request.send().await.unwrap(), status, code).await
}

/// Asserts a JSON error answer: status, `error.code`, and returns the message.
pub async fn expect_error(resp: reqwest::Response, status: u16, code: &str) -> String {
    let got = resp.status().as_u16();
    let ct = resp
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let text = resp.text().await.unwrap();
    assert_eq!(got, status, "{text}");
    assert!(
        ct.starts_with("application/json"),
        "content type {ct}: {text}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|_| panic!("not JSON: {text}"));
    assert_eq!(v["error"]["code"], code, "{text}");
    v["error"]["message"].as_str().unwrap().to_string()
}

const VIDEO: &str = "data/ir-drone/val/IR_DRONE_054";

/// A real thermal video (`IR_DRONE_054`, 320x256, 301 frames) and replay detections simulated
/// from its labels in `tmp/dets`, with its labelled frame count; `None` (SKIPPED) without the
/// shared data or ffmpeg.
pub fn real_video(tmp: &Path) -> Option<(PathBuf, PathBuf, u64)> {
    if !super::have_ffmpeg() {
        return None;
    }
    let video = super::shared_path(&format!("{VIDEO}.mp4"))?;
    let labels = super::shared_path(&format!("{VIDEO}.json"))?;
    let ldir = tmp.join("labels");
    std::fs::create_dir_all(&ldir).unwrap();
    std::fs::copy(&labels, ldir.join("IR_DRONE_054.json")).unwrap();
    let dets = tmp.join("dets");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .args(["simulate-detections", "--labels"])
        .arg(&ldir)
        .arg("--out")
        .arg(&dets)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&labels).unwrap()).unwrap();
    let frames = v["exist"].as_array().unwrap().len() as u64;
    Some((video, dets, frames))
}
