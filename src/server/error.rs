//! JSON errors: every failure answers `{"error": {"code", "message"}}` with a fitting status.

use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde::ser::{SerializeStruct, Serializer};

/// Declares [`ErrorCode`]: each variant with its wire name, and the list of all of them (which
/// api/openapi.yaml must document).
macro_rules! error_codes {
    ($($(#[$doc:meta])* $variant:ident = $name:literal,)*) => {
        /// The stable, machine-readable `code` of an error.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum ErrorCode {
            $($(#[$doc])* $variant,)*
        }

        impl ErrorCode {
            pub const ALL: &[ErrorCode] = &[$(ErrorCode::$variant,)*];

            pub fn as_str(self) -> &'static str {
                match self {
                    $(ErrorCode::$variant => $name,)*
                }
            }
        }
    };
}

error_codes! {
    BadBody = "bad_body",
    BadConfig = "bad_config",
    BadDetector = "bad_detector",
    BadField = "bad_field",
    BadFrame = "bad_frame",
    BadFrameSize = "bad_frame_size",
    BadHeader = "bad_header",
    BadJson = "bad_json",
    BadQuery = "bad_query",
    /// Another 4xx answered by a layer of the router.
    BadRequest = "bad_request",
    BadSource = "bad_source",
    BadTracker = "bad_tracker",
    BodyTooLarge = "body_too_large",
    /// A queued frame was pushed out by a newer one (`overflow = "drop_oldest"`).
    Dropped = "dropped",
    EncodeFailed = "encode_failed",
    FrameIdConflict = "frame_id_conflict",
    FrameTooLarge = "frame_too_large",
    /// With auth off, a `Host` name the operator did not allow (DNS rebinding).
    HostNotAllowed = "host_not_allowed",
    Internal = "internal",
    MethodNotAllowed = "method_not_allowed",
    NotAllowed = "not_allowed",
    NotFound = "not_found",
    NotWebsocket = "not_websocket",
    OriginNotAllowed = "origin_not_allowed",
    PipelineError = "pipeline_error",
    PipelinePanic = "pipeline_panic",
    QueueFull = "queue_full",
    ShuttingDown = "shutting_down",
    StateUnavailable = "state_unavailable",
    StreamExists = "stream_exists",
    StreamFailed = "stream_failed",
    Timeout = "timeout",
    TooManyRequests = "too_many_requests",
    TooManyStreams = "too_many_streams",
    TooManySubscribers = "too_many_subscribers",
    Unauthorized = "unauthorized",
    Unavailable = "unavailable",
    UnknownKeys = "unknown_keys",
    UnknownStream = "unknown_stream",
    UnsupportedMediaType = "unsupported_media_type",
}

impl ErrorCode {
    /// The frame's body or description was refused (counted as a `decode_error` drop).
    pub fn refuses_the_frame(self) -> bool {
        use ErrorCode::*;
        matches!(
            self,
            BadFrame
                | BadFrameSize
                | FrameTooLarge
                | BadHeader
                | UnsupportedMediaType
                | BodyTooLarge
                | BadBody
        )
    }
}

impl Serialize for ErrorCode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An API error: HTTP status, a stable machine-readable code and a human message. Serialises
/// as `{"code", "message"}`.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: ErrorCode,
    pub message: String,
    /// Seconds for a `Retry-After` header (429/503).
    pub retry_after: Option<u64>,
}

impl Serialize for ApiError {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("Error", 2)?;
        st.serialize_field("code", &self.code)?;
        st.serialize_field("message", &self.message)?;
        st.end()
    }
}

#[derive(Serialize)]
struct Body<'a> {
    error: &'a ApiError,
}

impl ApiError {
    pub fn new(status: StatusCode, code: ErrorCode, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
            retry_after: None,
        }
    }

    pub fn bad_request(code: ErrorCode, message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, code, message)
    }

    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, message)
    }

    pub fn unknown_stream(id: &str) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            ErrorCode::UnknownStream,
            format!("no stream `{id}`"),
        )
    }

    pub fn unavailable(message: impl Into<String>) -> Self {
        let mut e = Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            ErrorCode::ShuttingDown,
            message,
        );
        e.retry_after = Some(5);
        e
    }

    pub fn with_retry_after(mut self, seconds: u64) -> Self {
        self.retry_after = Some(seconds);
        self
    }

    /// The JSON body, as sent.
    pub fn body(&self) -> String {
        serde_json::to_string(&Body { error: self }).expect("error body serialises")
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}: {}",
            self.status.as_u16(),
            self.code,
            self.message
        )
    }
}

impl std::error::Error for ApiError {}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut response = (
            self.status,
            [(header::CONTENT_TYPE, "application/json")],
            self.body(),
        )
            .into_response();
        if let Some(s) = self.retry_after {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if self.status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"uavtrack\""),
            );
        }
        response
    }
}

/// A code for a status that some layer (router, body limit, timeout) answered without a body of
/// ours; used to give those answers the same JSON shape.
pub fn code_for_status(status: StatusCode) -> ErrorCode {
    match status {
        StatusCode::NOT_FOUND => ErrorCode::NotFound,
        StatusCode::METHOD_NOT_ALLOWED => ErrorCode::MethodNotAllowed,
        StatusCode::PAYLOAD_TOO_LARGE => ErrorCode::BodyTooLarge,
        StatusCode::REQUEST_TIMEOUT => ErrorCode::Timeout,
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ErrorCode::UnsupportedMediaType,
        StatusCode::UNAUTHORIZED => ErrorCode::Unauthorized,
        StatusCode::TOO_MANY_REQUESTS => ErrorCode::TooManyRequests,
        StatusCode::SERVICE_UNAVAILABLE => ErrorCode::Unavailable,
        s if s.is_client_error() => ErrorCode::BadRequest,
        _ => ErrorCode::Internal,
    }
}

/// A body rejection (over the size limit, broken connection) as a JSON error.
pub fn body_error(r: BytesRejection) -> ApiError {
    let status = r.status();
    let code = if status == StatusCode::PAYLOAD_TOO_LARGE {
        ErrorCode::BodyTooLarge
    } else {
        ErrorCode::BadBody
    };
    ApiError::new(status, code, r.body_text())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_api_documents_every_error_code_and_no_other() {
        let schema: serde_json::Value =
            serde_json::from_str(include_str!("../../api/events.schema.json")).unwrap();
        let documented: Vec<&str> = schema["$defs"]["error_code"]["enum"]
            .as_array()
            .expect("an enum of codes")
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        let ours: Vec<&str> = ErrorCode::ALL.iter().map(|c| c.as_str()).collect();
        assert_eq!(documented, ours);
        assert_eq!(
            ApiError::bad_request(ErrorCode::BadJson, "no").body(),
            r#"{"error":{"code":"bad_json","message":"no"}}"#
        );
    }

    #[test]
    fn statuses_answered_by_layers_get_codes() {
        assert_eq!(
            code_for_status(StatusCode::PAYLOAD_TOO_LARGE),
            ErrorCode::BodyTooLarge
        );
        assert_eq!(
            code_for_status(StatusCode::IM_A_TEAPOT),
            ErrorCode::BadRequest
        );
        assert_eq!(
            code_for_status(StatusCode::BAD_GATEWAY),
            ErrorCode::Internal
        );
    }
}
