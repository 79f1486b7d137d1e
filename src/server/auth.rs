//! Bearer-token authentication. Tokens come from `server.auth.tokens` and the environment
//! variable named by `server.auth.tokens_env`; with none, auth is off. A token is read from
//! `Authorization: Bearer TOKEN` or, for browsers' WebSockets (which cannot set headers), the
//! `access_token` query parameter. Tokens are compared in constant time and never logged (the
//! request log records paths without queries, and no headers).

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::App;
use super::error::{ApiError, ErrorCode};

/// The token a request presents, if any.
pub fn presented(req: &Request) -> Option<String> {
    if let Some(v) = req.headers().get(header::AUTHORIZATION) {
        let v = v.to_str().ok()?;
        let (scheme, token) = v.split_once(' ')?;
        return scheme
            .eq_ignore_ascii_case("bearer")
            .then(|| token.trim().to_string());
    }
    req.uri().query().and_then(|q| {
        q.split('&').find_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            (k == "access_token").then(|| percent_decode(v))
        })
    })
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |j: usize| (b[j] as char).to_digit(16);
        match b[i] {
            b'%' if i + 2 < b.len() => match (hex(i + 1), hex(i + 2)) {
                (Some(h), Some(l)) => {
                    out.push((h * 16 + l) as u8);
                    i += 3;
                    continue;
                }
                _ => out.push(b'%'),
            },
            b'+' => out.push(b' '),
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Whether `req` may pass (auth off, or a configured token presented).
pub fn allowed(app: &App, req: &Request) -> bool {
    if app.tokens.is_empty() {
        return true;
    }
    presented(req).is_some_and(|t| {
        app.tokens.iter().fold(false, |ok, known| {
            ok | constant_time_eq(known.as_bytes(), t.as_bytes())
        })
    })
}

/// Middleware: 401 with a JSON error unless the request carries a valid token.
pub async fn require(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    if allowed(&app, &req) {
        next.run(req).await
    } else {
        let message = if presented(&req).is_some() {
            "the bearer token is not valid"
        } else {
            "a bearer token is required (Authorization: Bearer TOKEN)"
        };
        ApiError::new(StatusCode::UNAUTHORIZED, ErrorCode::Unauthorized, message).into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_query_tokens() {
        assert_eq!(percent_decode("a%2Fb%3d"), "a/b=");
        assert_eq!(percent_decode("x%2"), "x%2");
        assert_eq!(percent_decode("%"), "%");
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"ab"));
    }
}
