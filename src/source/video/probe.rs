//! ffprobe: a video's size, frame rate and frame count (or a duration estimate of it).

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::Deserialize;

use super::Expected;
use super::ffmpeg::{
    KillHandle, drain_tail, looks_timed_out, looks_truncated, spawn_err, stalled, stopped_err,
    video_err,
};
use crate::source::SourceError;

/// Says why ffprobe failed when its message is cryptic: the usual cause of "moov atom not found"
/// is an mp4 cut short (its index is written last), but any non-mp4 file named `.mp4` says it too,
/// so the file's own `ftyp` header decides.
fn probe_hint(path: &Path, stderr: &str) -> &'static str {
    if stderr.contains("moov atom not found") {
        let mut head = [0u8; 8];
        let is_mp4 = std::fs::File::open(path)
            .and_then(|mut f| f.read_exact(&mut head))
            .is_ok_and(|()| &head[4..8] == b"ftyp");
        if is_mp4 {
            " (an mp4 without its index: the file is truncated, or still being written)"
        } else {
            " (not an mp4 file)"
        }
    } else if looks_truncated(stderr) {
        " (the file is incomplete: truncated, or still being written)"
    } else {
        ""
    }
}

#[derive(Debug, PartialEq)]
pub(super) struct Probe {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) fps: Option<f64>,
    pub(super) expected: Option<Expected>,
}

#[derive(Deserialize)]
struct ProbeJson {
    #[serde(default)]
    streams: Vec<ProbeStream>,
    format: Option<ProbeFormat>,
}

// ffprobe writes counts, rates and durations as strings ("303", "30/1", "10.1").
#[derive(Deserialize)]
struct ProbeStream {
    width: Option<u32>,
    height: Option<u32>,
    nb_frames: Option<String>,
    r_frame_rate: Option<String>,
    avg_frame_rate: Option<String>,
    duration: Option<String>,
}

#[derive(Deserialize)]
struct ProbeFormat {
    duration: Option<String>,
}

pub(super) fn probe(
    path: &Path,
    input: &std::ffi::OsStr,
    ffprobe: &str,
    input_opts: &[String],
    timeout: Option<Duration>,
    kill: &KillHandle,
) -> Result<Probe, SourceError> {
    let started = Instant::now();
    let mut child = Command::new(ffprobe)
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        // Durations too: containers without nb_frames (mkv, webm) still state one, so a cut
        // file can be told from a short one.
        .arg("stream=width,height,nb_frames,r_frame_rate,avg_frame_rate,duration:format=duration")
        .args(["-of", "json"])
        .args(input_opts)
        .arg(input)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| spawn_err(ffprobe, path, e))?;
    let (stdout, stderr) = (child.stdout.take(), child.stderr.take());
    if !kill.hold(child) {
        return Err(stopped_err(path, "before ffprobe started"));
    }
    // Both pipes are read at once so neither can fill and block ffprobe; `kill` ends both.
    let (out, stderr) = std::thread::scope(|scope| {
        let err = stderr.map(|s| {
            std::thread::Builder::new()
                .name("ffprobe-stderr".into())
                .spawn_scoped(scope, move || drain_tail(s))
        });
        let mut out = Vec::new();
        let read = stdout.map_or(Ok(0), |mut s| s.read_to_end(&mut out));
        let stderr = match err {
            Some(Ok(h)) => h.join().unwrap_or_default(),
            Some(Err(e)) => format!("cannot start stderr reader: {e}"),
            None => String::new(),
        };
        (read.map(|_| out), stderr)
    });
    let status = kill.take().map(|mut child| {
        if out.is_err() {
            let _ = child.kill();
        }
        child.wait()
    });
    if kill.is_killed() {
        return Err(stopped_err(path, "while probing"));
    }
    let out = out.map_err(|e| video_err(path, format!("cannot read ffprobe's output: {e}")))?;
    let status = match status {
        Some(Ok(s)) => s,
        Some(Err(e)) => return Err(video_err(path, format!("cannot wait for ffprobe: {e}"))),
        None => return Err(video_err(path, "ffprobe's process went missing".into())),
    };
    if !status.success() {
        // ffprobe prefixes its messages with the URL we gave it; the error names the file already.
        let prefix = format!("{}: ", input.to_string_lossy());
        let last = stderr
            .lines()
            .map(|l| l.trim().trim_start_matches(prefix.as_str()))
            .rfind(|l| !l.is_empty())
            .unwrap_or("no message");
        // A stalled rtsp server makes ffprobe say "Invalid data found", so the wait counts too.
        if let Some(t) = timeout
            && (started.elapsed() >= t || looks_timed_out(&stderr))
        {
            return Err(video_err(
                path,
                stalled(t, &format!("ffprobe gave up: {last}")),
            ));
        }
        return Err(video_err(
            path,
            format!(
                "not a readable video (ffprobe: {last}){}",
                probe_hint(path, &stderr)
            ),
        ));
    }
    parse_probe(&String::from_utf8_lossy(&out)).map_err(|m| video_err(path, m))
}

fn parse_probe(json: &str) -> Result<Probe, String> {
    let parsed: ProbeJson =
        serde_json::from_str(json).map_err(|e| format!("unexpected ffprobe output: {e}"))?;
    let stream = parsed
        .streams
        .into_iter()
        .next()
        .ok_or("no video stream (ffprobe found none)")?;
    let (width, height) = match (stream.width, stream.height) {
        (Some(w), Some(h)) if w > 0 && h > 0 => (w, h),
        _ => return Err("video stream has no frame size".into()),
    };
    // avg_frame_rate is the true mean rate; r_frame_rate is a fallback (it can be a timebase).
    let fps = [&stream.avg_frame_rate, &stream.r_frame_rate]
        .into_iter()
        .find_map(|r| r.as_deref().and_then(parse_rate));
    let nb_frames = stream
        .nb_frames
        .as_deref()
        .and_then(|n| n.parse::<u64>().ok())
        .filter(|&n| n > 0);
    let duration = [
        stream.duration.as_deref(),
        parsed.format.as_ref().and_then(|f| f.duration.as_deref()),
    ]
    .into_iter()
    .flatten()
    .find_map(|d| d.parse::<f64>().ok().filter(|d| d.is_finite() && *d > 0.0));
    let expected = match (nb_frames, duration, fps) {
        (Some(frames), _, _) => Some(Expected {
            frames,
            estimated: false,
        }),
        (None, Some(d), Some(f)) => Some(Expected {
            frames: (d * f).round() as u64,
            estimated: true,
        }),
        _ => None,
    };
    Ok(Probe {
        width,
        height,
        fps,
        expected,
    })
}

/// `"30000/1001"` -> 29.97; `"0/0"` and other non-rates -> `None`.
fn parse_rate(rate: &str) -> Option<f64> {
    let (n, d) = rate.split_once('/').unwrap_or((rate, "1"));
    let value = n.trim().parse::<f64>().ok()? / d.trim().parse::<f64>().ok()?;
    (value.is_finite() && value > 0.0).then_some(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_rates() {
        assert_eq!(parse_rate("30/1"), Some(30.0));
        assert!((parse_rate("30000/1001").unwrap() - 29.97).abs() < 1e-3);
        assert_eq!(parse_rate("25"), Some(25.0));
        assert_eq!(parse_rate("0/0"), None);
        assert_eq!(parse_rate("1/0"), None);
        assert_eq!(parse_rate("x"), None);
    }

    #[test]
    fn parses_probe_with_and_without_frame_count() {
        let mp4 = r#"{"programs":[],"streams":[{"width":320,"height":256,"r_frame_rate":"30/1",
            "avg_frame_rate":"30/1","nb_frames":"303"}]}"#;
        assert_eq!(
            parse_probe(mp4).unwrap(),
            Probe {
                width: 320,
                height: 256,
                fps: Some(30.0),
                expected: Some(Expected {
                    frames: 303,
                    estimated: false
                }),
            }
        );
        let mkv = r#"{"streams":[{"width":64,"height":48,"r_frame_rate":"10/1",
            "avg_frame_rate":"0/0"}],"format":{"duration":"12.000000"}}"#;
        let p = parse_probe(mkv).unwrap();
        assert_eq!(p.fps, Some(10.0));
        assert_eq!(
            p.expected,
            Some(Expected {
                frames: 120,
                estimated: true
            })
        );
        assert!(
            parse_probe(r#"{"streams":[]}"#)
                .unwrap_err()
                .contains("no video stream")
        );
        assert!(parse_probe(r#"{"streams":[{"width":0,"height":4}]}"#).is_err());
        assert!(parse_probe("garbage").is_err());
    }
}
