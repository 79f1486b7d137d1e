//! Video files decoded by an ffmpeg child process writing raw frames to a pipe.
//!
//! `ffprobe` gives the size, frame rate and frame count; `ffmpeg` then writes exactly
//! width x height (x 3 for RGB) bytes per frame to stdout, read here frame by frame. Every way
//! this can go wrong ends the iteration with one error naming the file: ffmpeg exiting non-zero
//! (with the tail of its stderr), output ending mid-frame, or far fewer frames than the
//! container claims (a truncated file often decodes "successfully" up to the cut).
//!
//! A live URL ([`VideoSource::open_url`]) gets `source.network_timeout_s` as ffmpeg's I/O
//! timeout, so a source that stops sending without closing the connection ends the iteration
//! with a "stalled" error instead of blocking forever; a [`KillHandle`] stops ffprobe or ffmpeg
//! from another thread (the reader then sees the output end, and reaps the child).

use std::collections::VecDeque;
use std::io::{self, BufReader, ErrorKind, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::Deserialize;

use super::{FrameSource, SourceError, SourceInfo, shown};
use crate::config::{SourceConfig, VideoPixelFormat};
use crate::core::{Frame, Pixels};

/// Frames a decode may fall short of the container's `nb_frames` (the dataset's labelled
/// frames and container counts differ by 1-2); a larger shortfall is a truncated file.
const NB_FRAMES_SLACK: u64 = 2;

/// The same for a count estimated from duration x fps, which is coarser: 2 frames or 5%.
fn estimate_slack(expected: u64) -> u64 {
    NB_FRAMES_SLACK.max(expected / 20)
}

/// Bytes of ffmpeg's stderr kept for error messages (it is drained continuously so the pipe
/// never fills and blocks ffmpeg; only the tail matters).
const STDERR_KEEP: usize = 8 * 1024;
/// Lines of that tail quoted in an error.
const STDERR_LINES: usize = 6;

/// ffmpeg/ffprobe messages that mean the file ends early rather than being of the wrong kind.
const TRUNCATION_MARKERS: &[&str] = &[
    "partial file",
    "ended prematurely",
    "moov atom not found",
    "truncat",
    "unexpected end",
];

/// What ffmpeg says when a read or connect timed out (`ETIMEDOUT`: "Connection timed out", also
/// "Operation timed out"). Not "timeout": ffmpeg quotes URLs like `tcp://h:p?timeout=N`.
const TIMEOUT_MARKERS: &[&str] = &["timed out"];

/// Stops a source's ffprobe or ffmpeg child from another thread: [`kill`](Self::kill) kills the
/// child running now and any started through this handle afterwards. The reader blocked on the
/// child's output then sees it end, reaps the child and ends with an error saying it was stopped.
#[derive(Clone, Default)]
pub struct KillHandle(Arc<Mutex<Killable>>);

#[derive(Default)]
struct Killable {
    killed: bool,
    child: Option<Child>,
}

impl KillHandle {
    pub fn new() -> Self {
        Self::default()
    }

    /// Kills the child (without waiting: its reader reaps it); later children die at start.
    pub fn kill(&self) {
        let mut k = self.lock();
        k.killed = true;
        if let Some(child) = k.child.as_mut() {
            let _ = child.kill();
        }
    }

    pub fn is_killed(&self) -> bool {
        self.lock().killed
    }

    fn lock(&self) -> MutexGuard<'_, Killable> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Keeps `child` where [`kill`](Self::kill) reaches it; false (the child killed and reaped)
    /// when the handle was killed already.
    fn hold(&self, mut child: Child) -> bool {
        let mut k = self.lock();
        if k.killed {
            drop(k);
            let _ = child.kill();
            let _ = child.wait();
            return false;
        }
        k.child = Some(child);
        true
    }

    /// Takes the child back (to wait for it outside the lock).
    fn take(&self) -> Option<Child> {
        self.lock().child.take()
    }
}

/// A video decoded by an ffmpeg child; the child is killed and reaped when this is dropped.
pub struct VideoSource {
    path: PathBuf,
    info: SourceInfo,
    expected: Option<Expected>,
    format: VideoPixelFormat,
    frame_bytes: usize,
    /// The network I/O timeout given to ffmpeg (live URLs only).
    timeout: Option<Duration>,
    /// Holds the ffmpeg child.
    child: KillHandle,
    stdout: Option<BufReader<ChildStdout>>,
    stderr: Option<JoinHandle<String>>,
    decoded: u64,
    done: bool,
}

/// The frame count the container claims, and whether it is a count or a duration estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Expected {
    frames: u64,
    estimated: bool,
}

impl VideoSource {
    /// Probes `path` with ffprobe and starts ffmpeg decoding it in `config`'s pixel format.
    pub fn open(path: &Path, config: &SourceConfig) -> Result<Self, SourceError> {
        // A plain I/O error says more than ffprobe's version of it.
        std::fs::File::open(path).map_err(|e| SourceError::Io {
            path: shown(path),
            message: format!("cannot open video: {e}"),
        })?;
        Self::start(path, ffmpeg_url(path), config, None, KillHandle::new())
    }

    /// Opens a live URL ffmpeg reads itself (`rtsp://`, `http://`, ...); errors name the URL.
    /// ffprobe and ffmpeg give up after `config.network_timeout_s` without data (0: never), and
    /// `kill` stops either of them from another thread.
    pub fn open_url(
        url: &str,
        config: &SourceConfig,
        kill: KillHandle,
    ) -> Result<Self, SourceError> {
        let timeout = network_timeout(config.network_timeout_s);
        Self::start(Path::new(url), url.into(), config, timeout, kill)
    }

    fn start(
        path: &Path,
        input: std::ffi::OsString,
        config: &SourceConfig,
        timeout: Option<Duration>,
        kill: KillHandle,
    ) -> Result<Self, SourceError> {
        let input_opts = timeout_options(&input.to_string_lossy(), timeout);
        let probe = probe(path, &input, &config.ffprobe, &input_opts, timeout, &kill)?;
        let channels = match config.video_pixel_format {
            VideoPixelFormat::Gray => 1,
            VideoPixelFormat::Rgb | VideoPixelFormat::Auto => 3,
        };
        let frame_bytes = (probe.width as usize)
            .checked_mul(probe.height as usize)
            .and_then(|n| n.checked_mul(channels))
            .ok_or_else(|| video_err(path, "frame size overflows memory".into()))?;
        let pix_fmt = match config.video_pixel_format {
            VideoPixelFormat::Gray => "gray",
            VideoPixelFormat::Rgb => "rgb24",
            // planar, full range: its Y plane is exactly what "gray" gives
            VideoPixelFormat::Auto => "yuvj444p",
        };
        let mut child = Command::new(&config.ffmpeg)
            .args(["-v", "error", "-nostdin"])
            // Rotation metadata would make ffmpeg's frames differ from the probed size.
            .arg("-noautorotate")
            .args(&input_opts)
            .arg("-i")
            .arg(&input)
            // The probed stream; every decoded frame once, none duplicated or dropped to a fixed
            // rate, so frame index = decode order = label index.
            .args(["-map", "0:v:0", "-vsync", "passthrough"])
            .args(["-f", "rawvideo", "-pix_fmt", pix_fmt, "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_err(&config.ffmpeg, path, e))?;
        let stdout = child.stdout.take().map(|s| {
            // Room for a few frames so reads from the pipe are large.
            BufReader::with_capacity(frame_bytes.clamp(64 * 1024, 4 * 1024 * 1024), s)
        });
        let stderr = match child.stderr.take() {
            Some(s) => match std::thread::Builder::new()
                .name("ffmpeg-stderr".into())
                .spawn(move || drain_tail(s))
            {
                Ok(handle) => Some(handle),
                Err(e) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(video_err(path, format!("cannot start stderr reader: {e}")));
                }
            },
            None => None,
        };
        if !kill.hold(child) {
            return Err(stopped_err(path, "before ffmpeg started"));
        }
        Ok(Self {
            path: path.to_path_buf(),
            info: SourceInfo {
                width: probe.width,
                height: probe.height,
                frames: probe.expected.map(|e| e.frames),
                fps: probe.fps,
                stills: false,
            },
            expected: probe.expected,
            format: config.video_pixel_format,
            frame_bytes,
            timeout,
            child: kill,
            stdout,
            stderr,
            decoded: 0,
            done: false,
        })
    }

    /// Ends decoding: closes the pipe, reaps ffmpeg and collects its stderr tail.
    fn finish(&mut self, kill: bool) -> (Option<io::Result<ExitStatus>>, String) {
        self.stdout = None;
        let status = self.child.take().map(|mut child| {
            if kill {
                let _ = child.kill();
            }
            child.wait()
        });
        let tail = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        (status, tail)
    }

    /// The outcome once ffmpeg's output has ended after `partial` bytes of a frame, the last
    /// read having waited `waited`.
    fn end_of_output(&mut self, partial: usize, waited: Duration) -> Option<SourceError> {
        let (status, tail) = self.finish(false);
        let decoded = self.decoded;
        let quoted = quote_tail(&tail);
        if self.child.is_killed() {
            return Some(stopped_err(&self.path, &format!("after {decoded} frames")));
        }
        // ffmpeg ends a timed-out read like the end of the input (status 0) or with an error;
        // either way it was the source going quiet.
        if let Some(t) = self.timeout
            && (waited >= t || looks_timed_out(&tail))
        {
            return Some(video_err(
                &self.path,
                format!(
                    "{} after {decoded} frames{quoted}",
                    stalled(t, "ffmpeg gave up")
                ),
            ));
        }
        match status {
            Some(Err(e)) => {
                return Some(video_err(
                    &self.path,
                    format!("cannot wait for ffmpeg: {e}"),
                ));
            }
            Some(Ok(s)) if !s.success() => {
                let message = format!("ffmpeg failed ({s}) after {decoded} frames{quoted}");
                return Some(if looks_truncated(&tail) {
                    truncated_err(&self.path, message)
                } else {
                    video_err(&self.path, message)
                });
            }
            _ => {}
        }
        if partial > 0 {
            return Some(truncated_err(
                &self.path,
                format!(
                    "ffmpeg's output ended {partial} bytes into frame {decoded} ({} bytes per frame){quoted}",
                    self.frame_bytes
                ),
            ));
        }
        if decoded == 0 {
            let message = format!("ffmpeg decoded no frames{quoted}");
            return Some(if looks_truncated(&tail) {
                truncated_err(&self.path, message)
            } else {
                video_err(&self.path, message)
            });
        }
        if let Some(exp) = self.expected {
            let slack = if exp.estimated {
                estimate_slack(exp.frames)
            } else {
                NB_FRAMES_SLACK
            };
            if decoded + slack < exp.frames {
                let claim = if exp.estimated {
                    "its duration implies about"
                } else {
                    "the container claims"
                };
                return Some(truncated_err(
                    &self.path,
                    format!(
                        "decoded {decoded} frames but {claim} {}{quoted}",
                        exp.frames
                    ),
                ));
            }
        }
        None
    }

    fn frame(&self, bytes: Vec<u8>) -> Result<Frame, SourceError> {
        let pixels = match self.format {
            VideoPixelFormat::Gray => Pixels::Gray8(bytes),
            VideoPixelFormat::Rgb => Pixels::Rgb8(bytes),
            VideoPixelFormat::Auto => Pixels::from_ycbcr(bytes),
        };
        let frame = Frame::new(self.decoded, self.info.width, self.info.height, pixels)
            .map_err(|e| video_err(&self.path, e.to_string()))?;
        Ok(match self.info.fps {
            Some(fps) => frame.with_timestamp(self.decoded as f64 / fps),
            None => frame,
        })
    }
}

impl FrameSource for VideoSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }
}

impl Iterator for VideoSource {
    type Item = Result<Frame, SourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let Some(stdout) = self.stdout.as_mut() else {
            self.done = true;
            return None;
        };
        let mut bytes = vec![0u8; self.frame_bytes];
        let started = Instant::now();
        match read_full(stdout, &mut bytes) {
            Ok(n) if n == self.frame_bytes => {
                let frame = self.frame(bytes);
                self.decoded += 1;
                if frame.is_err() {
                    self.done = true;
                    self.finish(true);
                }
                Some(frame)
            }
            Ok(n) => {
                self.done = true;
                self.end_of_output(n, started.elapsed()).map(Err)
            }
            Err(e) => {
                self.done = true;
                let (_, tail) = self.finish(true);
                Some(Err(video_err(
                    &self.path,
                    format!("cannot read ffmpeg's output: {e}{}", quote_tail(&tail)),
                )))
            }
        }
    }
}

impl Drop for VideoSource {
    fn drop(&mut self) {
        // Stopping early (or after an error) must not leave ffmpeg running or a zombie behind.
        // The stderr thread is not joined: it ends when the pipe closes, and a wrapper script's
        // orphaned children could hold the pipe open and block the drop.
        self.stderr = None;
        self.finish(true);
    }
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Reads a pipe to its end, keeping only the last [`STDERR_KEEP`] bytes.
fn drain_tail(mut r: impl Read) -> String {
    let mut tail: VecDeque<u8> = VecDeque::with_capacity(STDERR_KEEP);
    let mut chunk = [0u8; 4096];
    loop {
        match r.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => {
                tail.extend(&chunk[..n]);
                let excess = tail.len().saturating_sub(STDERR_KEEP);
                tail.drain(..excess);
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => break,
        }
    }
    String::from_utf8_lossy(tail.make_contiguous()).into_owned()
}

/// The last non-empty lines of a tool's stderr, as `: line; line` (empty when there are none).
fn quote_tail(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let start = lines.len().saturating_sub(STDERR_LINES);
    if lines.is_empty() {
        String::new()
    } else {
        format!(": {}", lines[start..].join("; "))
    }
}

fn looks_truncated(stderr: &str) -> bool {
    let lower = stderr.to_ascii_lowercase();
    TRUNCATION_MARKERS.iter().any(|m| lower.contains(m))
}

fn looks_timed_out(stderr: &str) -> bool {
    let lower = stderr.to_ascii_lowercase();
    TIMEOUT_MARKERS.iter().any(|m| lower.contains(m))
}

/// `source.network_timeout_s` as a duration; `None` for 0 (no timeout).
fn network_timeout(seconds: f64) -> Option<Duration> {
    (seconds > 0.0).then(|| Duration::try_from_secs_f64(seconds).unwrap_or(Duration::MAX))
}

/// ffmpeg/ffprobe input options (before the input) for a network I/O timeout on `url`. The rtsp
/// demuxer opens its own connections, which the generic protocol option `-rw_timeout` does not
/// reach; it has its own `-timeout` (socket I/O, microseconds; ffmpeg >= 5: before that `-timeout`
/// meant listening for a connection, and `-stimeout` was the socket timeout).
fn timeout_options(url: &str, timeout: Option<Duration>) -> Vec<String> {
    let Some(t) = timeout else {
        return Vec::new();
    };
    // Whole microseconds, at least 1 (0 would mean no timeout to ffmpeg).
    let micros = t.as_micros().clamp(1, i64::MAX as u128).to_string();
    let scheme = url
        .split_once("://")
        .map(|(s, _)| s.to_ascii_lowercase())
        .unwrap_or_default();
    let option = match scheme.as_str() {
        "rtsp" | "rtsps" => "-timeout",
        _ => "-rw_timeout",
    };
    vec![option.to_string(), micros]
}

/// "the source stalled: no data for T s (source.network_timeout_s), WHAT".
fn stalled(t: Duration, what: &str) -> String {
    format!(
        "the source stalled: no data for {} s (source.network_timeout_s), {what}",
        t.as_secs_f64()
    )
}

fn stopped_err(path: &Path, when: &str) -> SourceError {
    video_err(path, format!("stopped {when} (ffmpeg was killed)"))
}

fn video_err(path: &Path, message: String) -> SourceError {
    SourceError::Video {
        path: shown(path),
        message,
    }
}

fn truncated_err(path: &Path, message: String) -> SourceError {
    SourceError::Truncated {
        path: shown(path),
        message,
    }
}

fn spawn_err(program: &str, path: &Path, e: io::Error) -> SourceError {
    if e.kind() == ErrorKind::NotFound {
        SourceError::FfmpegMissing {
            program: program.to_string(),
        }
    } else {
        video_err(path, format!("cannot run `{program}`: {e}"))
    }
}

/// The `file:` protocol prefix keeps ffmpeg from reading a name with a colon (`a:b.mp4`) as a
/// protocol, or one starting with `-` as an option.
fn ffmpeg_url(path: &Path) -> std::ffi::OsString {
    let mut url = std::ffi::OsString::from("file:");
    url.push(path.as_os_str());
    url
}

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
struct Probe {
    width: u32,
    height: u32,
    fps: Option<f64>,
    expected: Option<Expected>,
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

fn probe(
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

    #[test]
    fn stderr_tail_is_bounded_and_quoted() {
        let big = "noise line\n".repeat(10_000) + "last: partial file\n";
        let tail = drain_tail(big.as_bytes());
        assert!(tail.len() <= STDERR_KEEP);
        assert!(tail.ends_with("last: partial file\n"));
        assert!(looks_truncated(&tail));
        let quoted = quote_tail("a\n\n b \nc\n");
        assert_eq!(quoted, ": a; b; c");
        assert_eq!(quote_tail("\n"), "");
    }

    #[test]
    fn timeout_options_per_scheme() {
        let t = Some(Duration::from_millis(1500));
        assert_eq!(
            timeout_options("rtsp://cam/live", t),
            ["-timeout", "1500000"]
        );
        assert_eq!(
            timeout_options("RTSPS://cam/live", t),
            ["-timeout", "1500000"]
        );
        for url in [
            "http://cam/x.ts",
            "tcp://1.2.3.4:5",
            "udp://@:1234",
            "rtmp://h/app",
        ] {
            assert_eq!(timeout_options(url, t), ["-rw_timeout", "1500000"], "{url}");
        }
        assert!(timeout_options("http://cam/x.ts", None).is_empty());
        assert_eq!(
            timeout_options("http://x", Some(Duration::from_nanos(10))),
            ["-rw_timeout", "1"]
        );
        assert_eq!(network_timeout(0.0), None);
        assert_eq!(network_timeout(2.5), Some(Duration::from_millis(2500)));
        assert_eq!(network_timeout(1e300), Some(Duration::MAX));
        assert!(looks_timed_out("http://x/y.ts: Connection timed out\n"));
        assert!(!looks_timed_out("Invalid data found when processing input"));
        assert!(!looks_timed_out(
            "Connection to tcp://127.0.0.1:1?timeout=1000000 failed: Connection refused"
        ));
        assert!(stalled(Duration::from_secs(10), "x").contains("no data for 10 s"));
    }

    #[test]
    fn kill_handle_kills_held_and_later_children() {
        let Ok(child) = Command::new("sleep").arg("30").spawn() else {
            return; // no `sleep` here
        };
        let kill = KillHandle::new();
        assert!(kill.hold(child));
        let started = Instant::now();
        kill.kill();
        let status = kill.take().unwrap().wait().unwrap();
        assert!(!status.success());
        assert!(started.elapsed() < Duration::from_secs(10));
        assert!(kill.is_killed());
        let later = Command::new("sleep").arg("30").spawn().unwrap();
        assert!(!kill.hold(later), "a child started after kill dies at once");
        assert!(kill.take().is_none());
    }

    #[test]
    fn read_full_reports_short_reads() {
        let mut src: &[u8] = &[1, 2, 3, 4, 5];
        let mut buf = [0u8; 3];
        assert_eq!(read_full(&mut src, &mut buf).unwrap(), 3);
        assert_eq!(read_full(&mut src, &mut buf).unwrap(), 2);
        assert_eq!(read_full(&mut src, &mut buf).unwrap(), 0);
    }
}
