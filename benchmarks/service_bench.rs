//! Load generator for `uavtrack serve` (run by benchmarks/service_bench.sh; see benchmarks/service.md).
//!
//! service_bench --server URL --jpegs DIR[,DIR...] [--detector SPEC | --dets DIR]
//!               [--mode closed|open] [--rate FPS] [--seconds S] [--token T]
//!
//! One stream per JPEG folder (named after it, so replay detections `DIR/NAME.txt` line up).
//! `--detector` runs a model (e.g. uavdet_ir); `--dets DIR` = `--detector replay:DIR`.
//! closed mode reports the detector's own time per frame (resize + inference, as the server
//! measured it on that frame) beside the client's end-to-end latency, and the service overhead
//! (end-to-end less detector) as a ratio of the detector time.
//! closed: each stream posts its frames synchronously, one in flight, as fast as answered.
//! open:   each stream offers frames at --rate per second with ?async=true regardless of answers
//!         (overload), then the server's own counts are read back and reconciled.
//! Prints one JSON object.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

struct Args {
    server: String,
    jpegs: Vec<PathBuf>,
    detector: String,
    open: bool,
    rate: f64,
    seconds: f64,
    token: Option<String>,
}

fn args() -> Args {
    let mut a = Args {
        server: "http://127.0.0.1:8080".into(),
        jpegs: vec![],
        detector: String::new(),
        open: false,
        rate: 30.0,
        seconds: 20.0,
        token: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let v = it.next().unwrap_or_else(|| panic!("{k} needs a value"));
        match k.as_str() {
            "--server" => a.server = v,
            "--jpegs" => a.jpegs = v.split(',').map(PathBuf::from).collect(),
            "--dets" => a.detector = format!("replay:{v}"),
            "--detector" => a.detector = v,
            "--mode" => a.open = v == "open",
            "--rate" => a.rate = v.parse().expect("--rate FPS"),
            "--seconds" => a.seconds = v.parse().expect("--seconds S"),
            "--token" => a.token = Some(v),
            _ => panic!("unknown argument {k}"),
        }
    }
    assert!(!a.jpegs.is_empty(), "--jpegs DIR[,DIR...]");
    assert!(!a.detector.is_empty(), "--detector SPEC or --dets DIR");
    a
}

fn load(dir: &Path) -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    files.sort();
    files.iter().map(|f| std::fs::read(f).unwrap()).collect()
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

#[derive(Default)]
struct Closed {
    frames: u64,
    client_ms: Vec<f64>,
    server_total: Vec<f64>,
    /// The detector's call: resize + inference.
    detector: Vec<f64>,
    /// Client end-to-end less the detector's call, per frame.
    overhead: Vec<f64>,
    resize: Vec<f64>,
    detect: Vec<f64>,
    decode: Vec<f64>,
    queue: Vec<f64>,
    track: Vec<f64>,
    errors: u64,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let a = Arc::new(args());
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(64)
        .build()
        .unwrap();
    let auth = |r: reqwest::RequestBuilder| match &a.token {
        Some(t) => r.bearer_auth(t),
        None => r,
    };
    let mut ids = Vec::new();
    for (i, dir) in a.jpegs.iter().enumerate() {
        let name = dir.file_name().unwrap().to_string_lossy().to_string();
        let id = format!("bench{i}");
        let _ = auth(client.delete(format!("{}/v1/streams/{id}", a.server)))
            .send()
            .await;
        let r = auth(client.post(format!("{}/v1/streams", a.server)))
            .json(&json!({"id": id, "name": name, "detector": a.detector}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
        ids.push((id, Arc::new(load(dir))));
    }
    let start = Instant::now();
    let deadline = start + Duration::from_secs_f64(a.seconds);
    let mut tasks = Vec::new();
    for (id, frames) in ids.clone() {
        let (client, a) = (client.clone(), a.clone());
        tasks.push(tokio::spawn(async move {
            let url = if a.open {
                format!("{}/v1/streams/{id}/frames?async=true", a.server)
            } else {
                format!("{}/v1/streams/{id}/frames", a.server)
            };
            let mut out = Closed::default();
            let (mut accepted, mut refused, mut other) = (0u64, 0u64, 0u64);
            let mut n = 0usize;
            let mut inflight = tokio::task::JoinSet::new();
            while Instant::now() < deadline {
                let body = frames[n % frames.len()].clone();
                let mut req = client
                    .post(&url)
                    .header("content-type", "image/jpeg")
                    .body(body);
                if let Some(t) = &a.token {
                    req = req.bearer_auth(t);
                }
                if a.open {
                    let due = start + Duration::from_secs_f64(n as f64 / a.rate);
                    tokio::time::sleep_until(due.into()).await;
                    inflight.spawn(async move {
                        let r = req.send().await;
                        r.map(|r| r.status().as_u16()).unwrap_or(0)
                    });
                    while let Some(Ok(s)) = inflight.try_join_next() {
                        match s {
                            202 => accepted += 1,
                            429 => refused += 1,
                            _ => other += 1,
                        }
                    }
                } else {
                    let t = Instant::now();
                    match req.send().await {
                        Ok(r) if r.status() == 200 => {
                            let v: Value = r.json().await.unwrap();
                            let client = t.elapsed().as_secs_f64() * 1e3;
                            out.client_ms.push(client);
                            let l = &v["latency_ms"];
                            out.server_total.push(l["total"].as_f64().unwrap());
                            let (resize, detect) =
                                (l["resize"].as_f64().unwrap(), l["detect"].as_f64().unwrap());
                            out.resize.push(resize);
                            out.detect.push(detect);
                            out.detector.push(resize + detect);
                            out.overhead.push(client - resize - detect);
                            out.decode.push(l["decode"].as_f64().unwrap());
                            out.queue.push(l["queue"].as_f64().unwrap());
                            out.track.push(l["track"].as_f64().unwrap());
                            out.frames += 1;
                        }
                        _ => out.errors += 1,
                    }
                }
                n += 1;
            }
            while let Some(Ok(s)) = inflight.join_next().await {
                match s {
                    202 => accepted += 1,
                    429 => refused += 1,
                    _ => other += 1,
                }
            }
            (id, out, n as u64, accepted, refused, other)
        }));
    }
    let mut results = Vec::new();
    for t in tasks {
        results.push(t.await.unwrap());
    }
    let elapsed = start.elapsed().as_secs_f64();
    if a.open {
        // Let the queues drain, then reconcile with the server's counts.
        tokio::time::sleep(Duration::from_secs(2)).await;
        let mut per = Vec::new();
        let (mut offered_all, mut processed_all) = (0, 0);
        for (id, _, offered, accepted, refused, other) in &results {
            let v: Value = auth(client.get(format!("{}/v1/streams/{id}", a.server)))
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            let st = &v["stats"];
            let processed = st["processed"].as_u64().unwrap();
            offered_all += offered;
            processed_all += processed;
            per.push(json!({
                "stream": id, "offered": offered, "accepted_202": accepted, "refused_429": refused, "other": other,
                "server_received": st["received"], "server_processed": processed, "server_dropped": st["dropped"],
                "accepted_and_not_processed": accepted.saturating_sub(processed),
            }));
        }
        println!(
            "{}",
            json!({
                "mode": "open", "streams": results.len(), "rate_per_stream": a.rate, "seconds": elapsed,
                "offered_fps": offered_all as f64 / elapsed, "processed_fps": processed_all as f64 / elapsed, "per_stream": per,
            })
        );
    } else {
        let mut all = Closed::default();
        for (_, r, ..) in results.iter_mut() {
            all.frames += r.frames;
            all.errors += r.errors;
            all.client_ms.append(&mut r.client_ms);
            all.server_total.append(&mut r.server_total);
            all.detector.append(&mut r.detector);
            all.overhead.append(&mut r.overhead);
            all.resize.append(&mut r.resize);
            all.detect.append(&mut r.detect);
            all.decode.append(&mut r.decode);
            all.queue.append(&mut r.queue);
            all.track.append(&mut r.track);
        }
        let stats =
            |v: &mut Vec<f64>| json!({"mean": mean(v), "p50": pct(v, 0.5), "p99": pct(v, 0.99)});
        let (detector_mean, overhead_mean) = (mean(&all.detector), mean(&all.overhead));
        let (detector_p50, overhead_p50) =
            (pct(&mut all.detector, 0.5), pct(&mut all.overhead, 0.5));
        println!(
            "{}",
            json!({
                "mode": "closed", "detector": a.detector, "streams": results.len(), "seconds": elapsed,
                "frames": all.frames, "errors": all.errors, "fps": all.frames as f64 / elapsed,
                "client_ms": stats(&mut all.client_ms),
                "server_total_ms": stats(&mut all.server_total),
                "detector_ms": stats(&mut all.detector),
                "overhead_ms": stats(&mut all.overhead),
                "overhead_ratio_mean": overhead_mean / detector_mean,
                // With the server saturated (4 streams on its one core), each frame costs 1/fps of
                // the core; what is not the detector's call is the service's.
                "service_ms_per_frame": 1e3 * elapsed / all.frames as f64,
                "throughput_overhead_ratio": (1e3 * elapsed / all.frames as f64 - detector_mean) / detector_mean,
                "overhead_ratio_p50": overhead_p50 / detector_p50,
                "resize_ms_mean": mean(&all.resize), "detect_ms_mean": mean(&all.detect),
                "decode_ms_mean": mean(&all.decode), "queue_ms_mean": mean(&all.queue), "track_ms_mean": mean(&all.track),
            })
        );
    }
    for (id, _) in &ids {
        let _ = auth(client.delete(format!("{}/v1/streams/{id}", a.server)))
            .send()
            .await;
    }
}
