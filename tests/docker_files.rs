//! What can be checked of `docker/` without a Docker engine: the Prometheus config passes
//! `promtool check config`, the Grafana dashboard parses and every metric it queries exists in a
//! real scrape, and a real Prometheus server (Debian `prometheus`) scrapes a running uavtrack and
//! answers queries for its series; the Dockerfile's build stage holds every file cargo needs to
//! read the manifest, its ONNX Runtime is the tested version and the image finds its models.
//! Everything listens on 127.0.0.1 and is stopped.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::server::*;
use serde_json::{Value, json};

fn docker(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docker")
        .join(file)
}

fn tool(name: &str) -> bool {
    let found = Command::new(name)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        let message = format!(
            "{name} not found (Debian package prometheus; bash scripts/setup.sh installs it)"
        );
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{message}, and CI=true forbids skipping");
        }
        eprintln!("SKIPPED: {message}");
    }
    found
}

/// Metric names in a PromQL expression: identifiers followed by `{`, `[`, `)` or the end, that
/// are not PromQL functions or keywords.
fn metric_names(expr: &str) -> Vec<String> {
    const WORDS: &[&str] = &[
        "sum",
        "by",
        "rate",
        "histogram_quantile",
        "le",
        "stream",
        "stage",
        "reason",
        "route",
        "status",
        "dim",
        "type",
        "without",
        "avg",
        "max",
        "min",
        "irate",
        "increase",
    ];
    let mut out = Vec::new();
    let mut word = String::new();
    for ch in expr.chars().chain(std::iter::once(' ')) {
        if ch.is_ascii_alphanumeric() || ch == '_' || ch == ':' {
            word.push(ch);
        } else {
            if !word.is_empty()
                && !WORDS.contains(&word.as_str())
                && word.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
                && word.contains('_')
            {
                out.push(word.clone());
            }
            word.clear();
        }
    }
    out
}

#[test]
fn promtool_accepts_the_prometheus_config() {
    if !tool("promtool") {
        return;
    }
    let o = Command::new("promtool")
        .args(["check", "config"])
        .arg(docker("prometheus.yml"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn compose_and_dockerfile_name_what_they_use() {
    let compose = std::fs::read_to_string(docker("compose.yaml")).unwrap();
    let c: serde_yaml::Value = serde_yaml::from_str(&compose).unwrap();
    for svc in ["uavtrack", "prometheus", "grafana"] {
        assert!(c["services"][svc].is_mapping(), "{svc}");
    }
    let dockerfile = std::fs::read_to_string(docker("Dockerfile")).unwrap();
    assert!(dockerfile.contains("ffmpeg") && dockerfile.contains("libonnxruntime"));
    assert!(dockerfile.matches("FROM ").count() >= 2, "multi-stage");
    for f in [
        "grafana/provisioning/datasources/prometheus.yml",
        "grafana/provisioning/dashboards/uavtrack.yml",
    ] {
        let _: serde_yaml::Value =
            serde_yaml::from_str(&std::fs::read_to_string(docker(f)).unwrap()).unwrap();
    }
}

/// Prometheus scrapes the service by its compose name: with auth off (the compose files' opt-in)
/// that host must be one the service answers (DNS-rebinding guard, `server.allowed_hosts`).
#[test]
fn the_compose_services_answer_the_host_prometheus_scrapes() {
    let prom: serde_yaml::Value =
        serde_yaml::from_str(&std::fs::read_to_string(docker("prometheus.yml")).unwrap()).unwrap();
    let target = prom["scrape_configs"][0]["static_configs"][0]["targets"][0]
        .as_str()
        .unwrap()
        .to_string();
    for file in ["compose.yaml", "compose.offline.yaml"] {
        let c: serde_yaml::Value =
            serde_yaml::from_str(&std::fs::read_to_string(docker(file)).unwrap()).unwrap();
        let command: Vec<&str> = c["services"]["uavtrack"]["command"]
            .as_sequence()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        let sets: Vec<String> = command
            .windows(2)
            .filter(|w| w[0] == "--set")
            .map(|w| w[1].to_string())
            .collect();
        let config = uavtrack::config::Config::load(None, &sets).unwrap();
        let policy = uavtrack::server::policy::Policy::from_config(&config).unwrap();
        assert!(policy.host_allowed(&target), "{file} refuses {target}");
    }
}

/// The `COPY SRC DEST` sources of the Dockerfile stage that starts with `FROM {image}`.
fn stage_copies(dockerfile: &str, image: &str) -> Vec<String> {
    let stage = dockerfile
        .split("\nFROM ")
        .find(|s| s.starts_with(image) || s.starts_with(&format!("FROM {image}")))
        .unwrap_or_else(|| panic!("no stage FROM {image}"));
    stage
        .lines()
        .filter_map(|l| l.strip_prefix("COPY "))
        .filter(|l| !l.starts_with("--from"))
        .flat_map(|l| {
            let parts: Vec<&str> = l.split_whitespace().collect();
            parts[..parts.len() - 1]
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Cargo reads every target the manifest declares (benches, examples) before building: the
/// build stage must copy them all. Checked by giving cargo exactly that context.
#[test]
fn dockerfile_build_stage_has_what_cargo_needs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dockerfile = std::fs::read_to_string(docker("Dockerfile")).unwrap();
    let ctx = tempfile::tempdir().unwrap();
    for src in stage_copies(&dockerfile, "${RUST_IMAGE}") {
        let (from, to) = (root.join(&src), ctx.path().join(&src));
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        let ok = Command::new("cp")
            .arg("-r")
            .arg(&from)
            .arg(&to)
            .status()
            .unwrap();
        assert!(ok.success(), "COPY {src}: not in the repository");
    }
    // A bin that does not exist: cargo parses the manifest (and every target path), then stops
    // before compiling anything.
    let out = Command::new(env!("CARGO"))
        .args(["check", "--offline", "--locked", "--bin", "no-such-bin"])
        .current_dir(ctx.path())
        .env("CARGO_TARGET_DIR", ctx.path().join("target"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no bin target named"),
        "cargo could not read the manifest from the build stage's files:\n{err}"
    );
    // The ONNX Runtime the image fetches is the one scripts/setup.sh installs (and tests use).
    let setup = std::fs::read_to_string(root.join("scripts/setup.sh")).unwrap();
    let version = |text: &str, key: &str| {
        text.lines()
            .find_map(|l| {
                l.split_once(key)
                    .map(|(_, v)| v.trim_matches(['"', ' ']).to_string())
            })
            .unwrap_or_else(|| panic!("{key} not found"))
    };
    assert_eq!(
        version(&dockerfile, "ARG ORT_VERSION="),
        version(&setup, "ORT_WHEEL=\"onnxruntime==")
    );
    // The default detector's folder: copied where the default onnx.models_dir ("models",
    // relative to the working directory) finds it, whatever command a compose file runs.
    assert!(dockerfile.contains("COPY models /opt/uavtrack/models"));
    assert!(dockerfile.contains("WORKDIR /opt/uavtrack\n"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_metrics_exist_and_a_real_prometheus_scrapes_them() {
    let dash: Value = serde_json::from_str(
        &std::fs::read_to_string(docker("grafana/dashboards/uavtrack.json")).unwrap(),
    )
    .unwrap();
    let mut wanted = BTreeSet::new();
    for panel in dash["panels"].as_array().unwrap() {
        for target in panel["targets"].as_array().unwrap() {
            wanted.extend(metric_names(target["expr"].as_str().unwrap()));
        }
    }
    assert!(wanted.len() >= 15, "{wanted:?}");

    let server = start(&[]).await;
    let base = server.url();
    let c = reqwest::Client::new();
    let tmp = tempfile::tempdir().unwrap();
    let dets = write_dets(tmp.path(), "clip", 10);
    let id = create_stream(&c, &base, &dets, json!({"id": "dash"})).await;
    for t in 0..3 {
        raw_frame(&c, &base, &id, t, None, "").send().await.unwrap();
    }
    let scrape = get_text(&c, format!("{base}/metrics")).await;
    let present: BTreeSet<String> = scrape
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| l.split(['{', ' ']).next().unwrap().to_string())
        .collect();
    let missing: Vec<&String> = wanted.iter().filter(|m| !present.contains(*m)).collect();
    assert!(
        missing.is_empty(),
        "dashboard metrics missing from a real scrape: {missing:?}"
    );

    // A real Prometheus scrapes this server.
    if tool("prometheus") {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let target = server.addr.to_string();
        let cfg = tmp.path().join("prometheus.yml");
        std::fs::write(
            &cfg,
            format!("global:\n  scrape_interval: 1s\nscrape_configs:\n  - job_name: uavtrack\n    static_configs:\n      - targets: [\"{target}\"]\n"),
        )
        .unwrap();
        let mut prom = Command::new("prometheus")
            .arg(format!("--config.file={}", cfg.display()))
            .arg(format!(
                "--storage.tsdb.path={}",
                tmp.path().join("tsdb").display()
            ))
            .arg(format!("--web.listen-address=127.0.0.1:{port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start prometheus");
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut found = Value::Null;
        while Instant::now() < deadline {
            let q = format!(
                "http://127.0.0.1:{port}/api/v1/query?query=uavtrack_frames_processed_total"
            );
            if let Ok(r) = c.get(&q).send().await
                && let Ok(v) = r.json::<Value>().await
                && v["data"]["result"]
                    .as_array()
                    .is_some_and(|a| !a.is_empty())
            {
                found = v;
                break;
            }
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        let _ = prom.kill();
        let _ = prom.wait();
        let series = &found["data"]["result"][0];
        assert_eq!(
            series["metric"]["stream"], "dash",
            "Prometheus has the series: {found}"
        );
        assert_eq!(series["value"][1], "3");
    }
    server.shutdown().await.unwrap();
}

/// The image is built and run for real (podman, offline: `docker/build_image.sh --smoke
/// --compose`: /readyz and one frame from the host, then the offline compose file with Prometheus
/// scraping the service). It needs root, podman, runc and debootstrap and takes 1-3 minutes, so it
/// runs when `UAVTRACK_IMAGE_TEST=1`; otherwise it says so.
#[test]
fn container_image_builds_and_serves() {
    if std::env::var("UAVTRACK_IMAGE_TEST").as_deref() != Ok("1") {
        eprintln!(
            "SKIPPED: the container image test runs with UAVTRACK_IMAGE_TEST=1 (root, podman, runc, debootstrap)"
        );
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new("bash")
        .args(["docker/build_image.sh", "--smoke", "--compose"])
        .current_dir(root)
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("\"ready\":true"), "{stdout}");
    assert!(stdout.contains("\"type\":\"frame\""), "{stdout}");
    assert!(
        stdout.contains("uavtrack_frames_processed_total"),
        "{stdout}"
    );
}
