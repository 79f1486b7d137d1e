//! What a client may make the server open, deny by default: a stream's `source` (files under
//! `server.sources.allowed_roots`, live URLs matching `server.sources.allowed_urls`), its
//! `detector` (models of the models folders by NAME, `server.default_detector`,
//! `server.allowed_detectors`, `replay:DIR` under the roots) and the browser origins that may
//! call the API (`server.allowed_origins`, besides the service's own page). A refused path gets
//! one answer whether it exists or not, so clients cannot probe the filesystem.
//!
//! Kept apart from [`super::sources`] (which runs sources) so that checking a stream definition
//! does not depend on the code that reads it.

use std::path::{Path, PathBuf};

use axum::http::StatusCode;

use super::error::{ApiError, ErrorCode};
use crate::config::Config;
use crate::detect::DetectorSpec;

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

/// Whether a `source` is of a kind the server reads at all: a live URL or a file path.
pub fn check_scheme(url: &str) -> Result<(), ApiError> {
    let path = url.strip_prefix("file://").unwrap_or(url);
    match scheme(path) {
        Some(s) if !is_live(url) => Err(ApiError::bad_request(
            ErrorCode::BadSource,
            format!(
                "source scheme `{s}` is not supported (use a file path or {})",
                LIVE_SCHEMES.join(", ")
            ),
        )),
        _ => Ok(()),
    }
}

/// A `server.sources.allowed_urls` entry: `scheme://host[:port]`.
#[derive(Debug, Clone, PartialEq)]
struct UrlPattern {
    scheme: String,
    /// Lower case; `*` any host, `*.example.com` its subdomains.
    host: String,
    /// `None`: any port.
    port: Option<u16>,
}

impl UrlPattern {
    fn parse(s: &str) -> Result<Self, String> {
        let bad = |why: &str| format!("`{s}` is not a scheme://host[:port] pattern: {why}");
        let (scheme, rest) = s.split_once("://").ok_or_else(|| bad("no scheme://"))?;
        let scheme = scheme.to_ascii_lowercase();
        if !LIVE_SCHEMES.contains(&scheme.as_str()) {
            return Err(bad(&format!(
                "scheme is one of {}",
                LIVE_SCHEMES.join(", ")
            )));
        }
        let authority = rest.strip_suffix('/').unwrap_or(rest);
        if authority.is_empty() || authority.contains(['/', '@', '?', '#', '\\']) {
            return Err(bad("only a host and an optional port"));
        }
        let (host, port) = split_host_port(authority).ok_or_else(|| bad("bad port"))?;
        if host.is_empty() || (host.contains('*') && host != "*" && !is_subdomain_wildcard(host)) {
            return Err(bad("host is a name, an address, `*` or `*.domain`"));
        }
        Ok(Self {
            scheme,
            host: host.to_ascii_lowercase(),
            port,
        })
    }

    fn matches(&self, scheme: &str, host: &str, port: Option<u16>) -> bool {
        let host_ok = match self.host.as_str() {
            "*" => true,
            h if is_subdomain_wildcard(h) => {
                host.len() > h.len() - 1 && host.ends_with(&h[1..]) // "*.x.org": ends with ".x.org"
            }
            h => h == host,
        };
        self.scheme == scheme && host_ok && self.port.is_none_or(|p| Some(p) == port)
    }
}

fn is_subdomain_wildcard(host: &str) -> bool {
    host.strip_prefix("*.")
        .is_some_and(|rest| !rest.is_empty() && !rest.contains('*'))
}

/// `host[:port]` (IPv6 in brackets) -> (host, port); `None` for a port that is not a number.
fn split_host_port(authority: &str) -> Option<(&str, Option<u16>)> {
    let (host, port) = if let Some(rest) = authority.strip_prefix('[') {
        let (h, after) = rest.split_once(']')?;
        match after {
            "" => (h, None),
            p => (h, Some(p.strip_prefix(':')?)),
        }
    } else {
        match authority.rsplit_once(':') {
            Some((h, p)) => (h, Some(p)),
            None => (authority, None),
        }
    };
    let port = match port {
        None => None,
        Some(p) => Some(p.parse::<u16>().ok()?),
    };
    Some((host, port))
}

/// Scheme, lower-case host and port of a client's live URL, as the URL standard parses it;
/// `None` when it is not a plain URL. Backslashes, spaces and control characters are refused
/// outright: ffmpeg's own URL splitting may read such a URL's host differently.
fn url_parts(url: &str) -> Option<(String, String, Option<u16>)> {
    if url
        .chars()
        .any(|c| c == '\\' || c.is_whitespace() || c.is_control())
    {
        return None;
    }
    let parsed = url::Url::parse(url).ok()?;
    let host = match parsed.host()? {
        url::Host::Ipv6(a) => a.to_string(),
        h => h.to_string().to_ascii_lowercase(),
    };
    Some((
        parsed.scheme().to_string(),
        host,
        parsed.port_or_known_default(),
    ))
}

/// The checks, built once from the config at start.
#[derive(Debug)]
pub struct Policy {
    /// Canonical (symlink-free, absolute) roots.
    roots: Vec<PathBuf>,
    urls: Vec<UrlPattern>,
    detectors: Vec<String>,
    origins: Vec<String>,
    /// Host names answered without auth: `server.allowed_hosts` and the allowed origins' hosts.
    hosts: Vec<String>,
}

/// The one answer to a source or detector the operator did not allow (or that does not exist).
fn not_allowed(what: &str, keys: &str) -> ApiError {
    ApiError::new(
        StatusCode::FORBIDDEN,
        ErrorCode::NotAllowed,
        format!(
            "this server does not allow that {what}, or it does not exist (the operator allows them with {keys})"
        ),
    )
}

/// A model NAME of the models folders: one file stem, no path and no dot (a name with an
/// extension, `Cargo.toml` or `x.ONNX`, would be opened as a file of the working directory).
fn is_model_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_'))
}

impl Policy {
    /// `Err` names the config key of a pattern that does not parse. Roots that do not exist
    /// are left out with a warning (a missing mount must not open anything else).
    pub fn from_config(config: &Config) -> Result<Self, String> {
        let s = &config.server;
        let mut roots = Vec::new();
        for r in &s.sources.allowed_roots {
            match std::fs::canonicalize(r) {
                Ok(p) => roots.push(p),
                Err(e) => {
                    tracing::warn!(root = %r, error = %e, "server.sources.allowed_roots entry cannot be resolved; it allows nothing")
                }
            }
        }
        let urls = s
            .sources
            .allowed_urls
            .iter()
            .map(|p| UrlPattern::parse(p))
            .collect::<Result<_, _>>()
            .map_err(|e| format!("server.sources.allowed_urls: {e}"))?;
        for o in &s.allowed_origins {
            let ok = url::Url::parse(o).is_ok_and(|u| {
                u.host().is_some() && u.path() == "/" && u.query().is_none() && !o.ends_with('/')
            });
            if !ok {
                return Err(format!(
                    "server.allowed_origins: `{o}` is not an origin (scheme://host[:port], no path)"
                ));
            }
        }
        let mut detectors = s.allowed_detectors.clone();
        if !s.default_detector.is_empty() {
            detectors.push(s.default_detector.clone());
        }
        let origin_hosts = s.allowed_origins.iter().filter_map(|o| {
            url::Url::parse(o)
                .ok()
                .and_then(|u| u.host_str().map(str::to_string))
        });
        let hosts = s
            .allowed_hosts
            .iter()
            .cloned()
            .chain(origin_hosts)
            .collect();
        Ok(Self {
            roots,
            urls,
            detectors,
            origins: s.allowed_origins.clone(),
            hosts,
        })
    }

    /// A path under one of the roots, resolved (symlinks followed, `..` gone), or `None`.
    fn path_under_roots(&self, path: &str) -> Option<PathBuf> {
        if path.is_empty() || path.contains('\0') {
            return None;
        }
        let p = std::fs::canonicalize(Path::new(path)).ok()?;
        self.roots.iter().any(|r| p.starts_with(r)).then_some(p)
    }

    /// Checks a stream's `source`; gives what to open: the URL itself, or the resolved path.
    pub fn source(&self, url: &str) -> Result<String, ApiError> {
        if is_live(url) {
            let allowed = url_parts(url).is_some_and(|(scheme, host, port)| {
                self.urls.iter().any(|p| p.matches(&scheme, &host, port))
            });
            return if allowed {
                Ok(url.to_string())
            } else {
                Err(not_allowed("source", "server.sources.allowed_urls"))
            };
        }
        check_scheme(url)?;
        let path = url.strip_prefix("file://").unwrap_or(url);
        self.path_under_roots(path)
            .map(|p| p.display().to_string())
            .ok_or_else(|| not_allowed("source", "server.sources.allowed_roots"))
    }

    /// Checks a stream's `detector` spec (already parsed as `spec`).
    pub fn detector(&self, raw: &str, spec: &DetectorSpec) -> Result<(), ApiError> {
        if self.detectors.iter().any(|d| d == raw) {
            return Ok(());
        }
        match spec {
            // only the operator's onnx.model / onnx.colour_model
            DetectorSpec::Auto => Ok(()),
            DetectorSpec::Onnx(name) if is_model_name(name) => Ok(()),
            DetectorSpec::Onnx(_) => Err(not_allowed(
                "detector",
                "server.allowed_detectors; clients name the models of onnx.models_dir by NAME",
            )),
            DetectorSpec::Replay(dir) => self
                .path_under_roots(&dir.to_string_lossy())
                .map(|_| ())
                .ok_or_else(|| not_allowed("detector", "server.sources.allowed_roots")),
        }
    }

    /// Whether a request with this `Origin` header may pass: its host is the request's own
    /// `Host` (the service's page), or it is one of `server.allowed_origins`.
    pub fn origin_allowed(&self, origin: &str, host: Option<&str>) -> bool {
        if self.origins.iter().any(|o| o.eq_ignore_ascii_case(origin)) {
            return true;
        }
        let Some(host) = host else { return false };
        url::Url::parse(origin).is_ok_and(|u| {
            let authority = match (u.host_str(), u.port()) {
                (Some(h), Some(p)) => format!("{h}:{p}"),
                (Some(h), None) => h.to_string(),
                _ => return false,
            };
            matches!(u.scheme(), "http" | "https") && authority.eq_ignore_ascii_case(host)
        })
    }

    /// Whether a request for this `Host` header (`name[:port]`) may be answered while auth is
    /// off: an IP address, `localhost`, or a name of `server.allowed_hosts` or of an allowed
    /// origin. Any other name is a page that made its own name resolve here (DNS rebinding).
    pub fn host_allowed(&self, host: &str) -> bool {
        if host.starts_with('[') {
            return true; // an IPv6 literal
        }
        let name = match host.rsplit_once(':') {
            Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
            _ => host,
        };
        name.parse::<std::net::Ipv4Addr>().is_ok()
            || name.eq_ignore_ascii_case("localhost")
            || self.hosts.iter().any(|h| h.eq_ignore_ascii_case(name))
    }

    /// `server.allowed_origins`, for the CORS answers.
    pub fn cross_origins(&self) -> &[String] {
        &self.origins
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(sets: &[String]) -> Policy {
        let config = Config::load(None, sets).unwrap();
        Policy::from_config(&config).unwrap()
    }

    #[test]
    fn host_names_answered_without_auth_are_ips_localhost_and_the_listed_ones() {
        let p = policy(&[
            "server.allowed_hosts=[\"Cam.Example\"]".into(),
            "server.allowed_origins=[\"https://ops.example.com:8443\"]".into(),
        ]);
        for ok in [
            "127.0.0.1:8080",
            "10.1.2.3",
            "[::1]:8080",
            "localhost",
            "LOCALHOST:80",
            "cam.example:8080",
            "ops.example.com",
        ] {
            assert!(p.host_allowed(ok), "{ok}");
        }
        for refused in [
            "evil.example",
            "evil.example:8080",
            "localhost.evil.example",
            "127.0.0.1.evil.example",
            "cam.example.evil:80",
        ] {
            assert!(!p.host_allowed(refused), "{refused}");
        }
    }

    #[test]
    fn url_patterns_parse_and_match() {
        let p = UrlPattern::parse("rtsp://192.168.10.21:554").unwrap();
        assert!(p.matches("rtsp", "192.168.10.21", Some(554)));
        assert!(!p.matches("rtsp", "192.168.10.21", Some(8554)));
        assert!(!p.matches("rtmp", "192.168.10.21", Some(554)));
        let any_port = UrlPattern::parse("http://CAM.local/").unwrap();
        assert!(any_port.matches("http", "cam.local", Some(80)));
        assert!(any_port.matches("http", "cam.local", Some(8080)));
        let sub = UrlPattern::parse("rtsp://*.cams.example").unwrap();
        assert!(sub.matches("rtsp", "a.cams.example", None));
        assert!(!sub.matches("rtsp", "cams.example", None));
        assert!(!sub.matches("rtsp", "evilcams.example", None));
        let v6 = UrlPattern::parse("rtsp://[::1]:554").unwrap();
        assert!(v6.matches("rtsp", "::1", Some(554)));
        for bad in [
            "192.168.1.1",
            "file:///etc",
            "rtsp://",
            "rtsp://a:b:c",
            "rtsp://h/path",
            "rtsp://u@h",
            "rtsp://192.168.*.1",
            "rtsp://h:99999",
        ] {
            assert!(UrlPattern::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn client_urls_are_read_as_the_url_standard_does() {
        // The host is after the userinfo; decimal and hex IPv4 forms are normalised.
        let (_, host, port) = url_parts("http://cam.local@127.0.0.1:9/x").unwrap();
        assert_eq!((host.as_str(), port), ("127.0.0.1", Some(9)));
        assert_eq!(url_parts("http://2130706433/").unwrap().1, "127.0.0.1");
        assert_eq!(url_parts("https://CAM.Example/").unwrap().2, Some(443));
        assert!(url_parts("http://evil\\@cam.local/").is_none());
        assert!(url_parts("rtsp://cam local/").is_none());
    }

    #[test]
    fn nothing_is_allowed_by_default() {
        let p = policy(&[]);
        for src in [
            "/etc/passwd",
            "/",
            ".",
            "http://127.0.0.1:9/x",
            "rtsp://cam/x",
        ] {
            let e = p.source(src).unwrap_err();
            assert_eq!(e.code, ErrorCode::NotAllowed, "{src}");
        }
        let onnx = |s: &str| DetectorSpec::Onnx(s.into());
        assert!(p.detector("uavdet_ir", &onnx("uavdet_ir")).is_ok());
        assert!(p.detector("yolox_nano", &onnx("yolox_nano")).is_ok());
        for path in ["/tmp/x.onnx", "models/uavdet_ir.onnx", "../x", ".hidden"] {
            assert!(p.detector(path, &onnx(path)).is_err(), "{path}");
        }
        let replay = DetectorSpec::Replay("/tmp".into());
        assert!(p.detector("replay:/tmp", &replay).is_err());
    }

    #[test]
    fn roots_allow_what_is_under_them_after_resolving_links() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("videos");
        let outside = tmp.path().join("private");
        std::fs::create_dir_all(&root).unwrap();
        std::fs::create_dir_all(&outside).unwrap();
        std::fs::write(root.join("a.mp4"), b"x").unwrap();
        std::fs::write(outside.join("secret.mp4"), b"x").unwrap();
        #[cfg(unix)]
        std::os::unix::fs::symlink(&outside, root.join("escape")).unwrap();
        let p = policy(&[format!(
            "server.sources.allowed_roots=[\"{}\"]",
            root.display()
        )]);
        let inside = p.source(&root.join("a.mp4").display().to_string()).unwrap();
        assert!(inside.ends_with("a.mp4"));
        assert!(
            p.source(&format!("file://{}/a.mp4", root.display()))
                .is_ok()
        );
        let refused = [
            outside.join("secret.mp4"),
            root.join("../private/secret.mp4"),
            root.join("escape/secret.mp4"),
            root.join("missing.mp4"),
        ];
        for path in refused {
            let e = p.source(&path.display().to_string()).unwrap_err();
            // Missing and forbidden read alike.
            assert_eq!(e.body(), p.source("/no/such/file").unwrap_err().body());
        }
        let replay = DetectorSpec::Replay(root.clone());
        assert!(p.detector("replay:x", &replay).is_ok());
        assert!(
            p.detector("replay:y", &DetectorSpec::Replay(outside))
                .is_err()
        );
    }

    #[test]
    fn origins_same_host_or_listed() {
        let p = policy(&["server.allowed_origins=[\"https://ops.example.com\"]".into()]);
        assert!(p.origin_allowed("http://127.0.0.1:8080", Some("127.0.0.1:8080")));
        assert!(p.origin_allowed("https://ops.example.com", Some("127.0.0.1:8080")));
        assert!(!p.origin_allowed("https://evil.example", Some("127.0.0.1:8080")));
        assert!(!p.origin_allowed("http://127.0.0.1:8081", Some("127.0.0.1:8080")));
        assert!(!p.origin_allowed("null", Some("127.0.0.1:8080")));
        assert!(!p.origin_allowed("http://127.0.0.1:8080", None));
        for bad in ["https://x.org/", "https://x.org/path", "x.org"] {
            let config =
                Config::load(None, &[format!("server.allowed_origins=[\"{bad}\"]")]).unwrap();
            assert!(Policy::from_config(&config).is_err(), "{bad}");
        }
    }
}
