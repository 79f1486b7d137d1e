//! Which `source` values a stream may name: live URL schemes and local paths. Kept apart from
//! [`super::sources`] (which runs sources) so that checking a stream definition does not
//! depend on the code that reads it.

use std::path::Path;

use super::error::ApiError;

/// URL schemes read as live streams (retried with backoff; ffmpeg reads them directly).
pub const LIVE_SCHEMES: &[&str] = &[
    "rtsp", "rtsps", "rtmp", "http", "https", "udp", "tcp", "srt",
];

fn scheme(url: &str) -> Option<&str> {
    url.split_once("://").map(|(s, _)| s)
}

pub fn is_live(url: &str) -> bool {
    scheme(url).is_some_and(|s| LIVE_SCHEMES.contains(&s.to_ascii_lowercase().as_str()))
}

/// Checks a `source` at stream creation: a known scheme, or a local path that exists.
pub fn check_url(url: &str) -> Result<(), ApiError> {
    if is_live(url) {
        return Ok(());
    }
    let path = url.strip_prefix("file://").unwrap_or(url);
    if let Some(s) = scheme(path) {
        return Err(ApiError::bad_request(
            "bad_source",
            format!(
                "source scheme `{s}` is not supported (use a file path or {})",
                LIVE_SCHEMES.join(", ")
            ),
        ));
    }
    if !Path::new(path).exists() {
        return Err(ApiError::bad_request(
            "bad_source",
            format!("source `{path}` does not exist on the server"),
        ));
    }
    Ok(())
}
