//! The ffmpeg/ffprobe child processes: stopping them from another thread, reading their
//! output, and turning their stderr into errors that name the file.

use std::collections::VecDeque;
use std::io::{self, ErrorKind, Read};
use std::path::Path;
use std::process::Child;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use crate::source::{SourceError, shown};

/// Bytes of ffmpeg's stderr kept for error messages (it is drained continuously so the pipe
/// never fills and blocks ffmpeg; only the tail matters).
pub(super) const STDERR_KEEP: usize = 8 * 1024;
/// Lines of that tail quoted in an error.
pub(super) const STDERR_LINES: usize = 6;

/// ffmpeg/ffprobe messages that mean the file ends early rather than being of the wrong kind.
pub(super) const TRUNCATION_MARKERS: &[&str] = &[
    "partial file",
    "ended prematurely",
    "moov atom not found",
    "truncat",
    "unexpected end",
];

/// What ffmpeg says when a read or connect timed out (`ETIMEDOUT`: "Connection timed out", also
/// "Operation timed out"). Not "timeout": ffmpeg quotes URLs like `tcp://h:p?timeout=N`.
pub(super) const TIMEOUT_MARKERS: &[&str] = &["timed out"];

/// Stops a source's ffprobe or ffmpeg child from another thread: [`kill`](Self::kill) kills the
/// child running now and any started through this handle afterwards. The reader blocked on the
/// child's output then sees it end, reaps the child and ends with an error saying it was stopped.
#[derive(Clone, Default)]
pub struct KillHandle(Arc<Mutex<Killable>>);

#[derive(Default)]
pub(super) struct Killable {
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
    pub(super) fn hold(&self, mut child: Child) -> bool {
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
    pub(super) fn take(&self) -> Option<Child> {
        self.lock().child.take()
    }
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
pub(super) fn read_full(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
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
pub(super) fn drain_tail(mut r: impl Read) -> String {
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
pub(super) fn quote_tail(text: &str) -> String {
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

pub(super) fn looks_truncated(stderr: &str) -> bool {
    let lower = stderr.to_ascii_lowercase();
    TRUNCATION_MARKERS.iter().any(|m| lower.contains(m))
}

pub(super) fn looks_timed_out(stderr: &str) -> bool {
    let lower = stderr.to_ascii_lowercase();
    TIMEOUT_MARKERS.iter().any(|m| lower.contains(m))
}

/// `source.network_timeout_s` as a duration; `None` for 0 (no timeout).
pub(super) fn network_timeout(seconds: f64) -> Option<Duration> {
    (seconds > 0.0).then(|| Duration::try_from_secs_f64(seconds).unwrap_or(Duration::MAX))
}

/// ffmpeg/ffprobe input options (before the input) for a network I/O timeout on `url`. The rtsp
/// demuxer opens its own connections, which the generic protocol option `-rw_timeout` does not
/// reach; it has its own `-timeout` (socket I/O, microseconds; ffmpeg >= 5: before that `-timeout`
/// meant listening for a connection, and `-stimeout` was the socket timeout).
pub(super) fn timeout_options(url: &str, timeout: Option<Duration>) -> Vec<String> {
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
pub(super) fn stalled(t: Duration, what: &str) -> String {
    format!(
        "the source stalled: no data for {} s (source.network_timeout_s), {what}",
        t.as_secs_f64()
    )
}

pub(super) fn stopped_err(path: &Path, when: &str) -> SourceError {
    video_err(path, format!("stopped {when} (ffmpeg was killed)"))
}

pub(super) fn video_err(path: &Path, message: String) -> SourceError {
    SourceError::Video {
        path: shown(path),
        message,
    }
}

pub(super) fn truncated_err(path: &Path, message: String) -> SourceError {
    SourceError::Truncated {
        path: shown(path),
        message,
    }
}

pub(super) fn spawn_err(program: &str, path: &Path, e: io::Error) -> SourceError {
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
pub(super) fn ffmpeg_url(path: &Path) -> std::ffi::OsString {
    let mut url = std::ffi::OsString::from("file:");
    url.push(path.as_os_str());
    url
}

#[cfg(test)]
mod tests {
    use std::process::Command;
    use std::time::Instant;

    use super::*;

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
