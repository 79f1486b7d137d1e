//! The `[server]` section of the config: listener, worker pool, limits, auth, sources.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    pub bind: String,
    pub metrics_bind: String,
    pub workers: usize,
    pub replay_buffer: usize,
    pub subscriber_buffer: usize,
    pub request_timeout_s: f64,
    pub shutdown_grace_s: f64,
    pub default_detector: String,
    pub allowed_detectors: Vec<String>,
    pub allowed_origins: Vec<String>,
    pub allowed_hosts: Vec<String>,
    pub state_dir: String,
    pub tls: TlsConfig,
    pub auth: AuthConfig,
    pub limits: LimitsConfig,
    pub sources: SourcesConfig,
}

/// HTTPS on `bind` (both paths set) or plain HTTP (both empty).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    pub cert_path: String,
    pub key_path: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthConfig {
    pub tokens: Vec<String>,
    pub tokens_env: String,
    pub open_health: bool,
    pub open_metrics: bool,
    pub allow_public_bind_without_tokens: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    pub body_bytes: usize,
    pub frame_width: u32,
    pub frame_height: u32,
    pub frame_pixels: u64,
    pub streams: usize,
    pub subscribers_per_stream: usize,
    pub detections_per_frame: usize,
    pub queue_depth: usize,
    pub overflow: Overflow,
}

/// What a live source does with a new frame when its stream's queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Overflow {
    /// Drop the oldest waiting frame (counted) and queue the new one: latency stays low.
    DropOldest,
    /// Drop the new frame (counted).
    Reject,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourcesConfig {
    pub allowed_roots: Vec<String>,
    pub allowed_urls: Vec<String>,
    pub backoff_initial_s: f64,
    pub backoff_max_s: f64,
    pub max_retries: u32,
}

impl ServerConfig {
    /// Checks ranges; `Err((key, message))` names the key below `server.`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((
                    key.to_string(),
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        if self.tls.cert_path.is_empty() != self.tls.key_path.is_empty() {
            return Err((
                "tls".to_string(),
                "set both cert_path and key_path (HTTPS) or neither (HTTP)".to_string(),
            ));
        }
        positive("request_timeout_s", self.request_timeout_s)?;
        positive("shutdown_grace_s", self.shutdown_grace_s)?;
        positive("sources.backoff_initial_s", self.sources.backoff_initial_s)?;
        positive("sources.backoff_max_s", self.sources.backoff_max_s)?;
        let at_least_one = |key: &str, v: u64| {
            if v >= 1 {
                Ok(())
            } else {
                Err((key.to_string(), "must be at least 1".to_string()))
            }
        };
        let l = &self.limits;
        at_least_one("replay_buffer", self.replay_buffer as u64)?;
        at_least_one("subscriber_buffer", self.subscriber_buffer as u64)?;
        at_least_one("limits.body_bytes", l.body_bytes as u64)?;
        at_least_one("limits.frame_width", l.frame_width as u64)?;
        at_least_one("limits.frame_height", l.frame_height as u64)?;
        at_least_one("limits.frame_pixels", l.frame_pixels)?;
        at_least_one("limits.streams", l.streams as u64)?;
        at_least_one(
            "limits.subscribers_per_stream",
            l.subscribers_per_stream as u64,
        )?;
        at_least_one("limits.detections_per_frame", l.detections_per_frame as u64)?;
        at_least_one("limits.queue_depth", l.queue_depth as u64)?;
        Ok(())
    }

    /// Worker pool size: `workers`, or the number of CPU cores when 0.
    pub fn worker_count(&self) -> usize {
        if self.workers > 0 {
            self.workers
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        }
    }

    /// Tokens from the config and from the `tokens_env` variable (comma-separated), blanks dropped.
    pub fn tokens(&self) -> Vec<String> {
        let mut tokens: Vec<String> = self.auth.tokens.clone();
        if !self.auth.tokens_env.is_empty()
            && let Ok(v) = std::env::var(&self.auth.tokens_env)
        {
            tokens.extend(v.split(',').map(|t| t.trim().to_string()));
        }
        tokens.retain(|t| !t.is_empty());
        tokens
    }
}
