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

use std::io::{self, BufReader};
use std::path::{Path, PathBuf};
use std::process::{ChildStdout, Command, ExitStatus, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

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

mod ffmpeg;
mod probe;

pub use self::ffmpeg::KillHandle;
use self::ffmpeg::{
    drain_tail, ffmpeg_url, looks_timed_out, looks_truncated, network_timeout, quote_tail,
    read_full, spawn_err, stalled, stopped_err, timeout_options, truncated_err, video_err,
};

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
        let probe = probe::probe(path, &input, &config.ffprobe, &input_opts, timeout, &kill)?;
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
