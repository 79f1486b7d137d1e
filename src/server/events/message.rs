//! What the service sends on WebSockets, as types: [`Event`], a stream's messages (numbered by
//! the stream's log, which adds `seq` and `stream`), and [`Notice`], about one connection
//! (unnumbered). `type` is the serde tag of both; `api/events.schema.json` documents the same
//! shapes and the schema tests hold the two together.

use serde::Serialize;

use crate::core::BBox;
use crate::server::error::ApiError;
use crate::track::{EndReason, TargetState, TrackState};

/// A stream's message. Field order is the JSON's.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// One frame's result (also the synchronous answer to a posted frame).
    Frame(Box<FrameReport>),
    /// Single-target: the target appeared (a new track id).
    Present {
        frame_id: u64,
        timestamp: Option<f64>,
        track: TrackJson,
    },
    /// Single-target: the target is gone, not seen yet, or its stream stopped.
    Absent {
        frame_id: u64,
        timestamp: Option<f64>,
        track_id: Option<u64>,
        reason: AbsentReason,
    },
    /// Multi-object: a track was reported for the first time.
    New {
        frame_id: u64,
        timestamp: Option<f64>,
        track: TrackJson,
    },
    /// Multi-object: a reported track changed state or class.
    Update {
        frame_id: u64,
        timestamp: Option<f64>,
        track: TrackJson,
        previous: Previous,
    },
    /// Multi-object: a reported track ended.
    End {
        frame_id: u64,
        timestamp: Option<f64>,
        track: TrackJson,
        reason: EndCause,
    },
    /// A server-side source started, ended, failed, is being retried, or stopped.
    Source(SourceReport),
    /// An accepted or offered frame that will not be processed.
    Dropped { frame_id: u64, reason: &'static str },
    /// The pipeline failed on a frame; the stream goes on.
    Error { frame_id: u64, error: ApiError },
    /// The stream's last message.
    StreamEnd { reason: StopReason },
}

impl Event {
    /// The `type` tag (metrics count messages by it).
    pub fn kind(&self) -> &'static str {
        match self {
            Event::Frame(_) => "frame",
            Event::Present { .. } => "present",
            Event::Absent { .. } => "absent",
            Event::New { .. } => "new",
            Event::Update { .. } => "update",
            Event::End { .. } => "end",
            Event::Source(_) => "source",
            Event::Dropped { .. } => "dropped",
            Event::Error { .. } => "error",
            Event::StreamEnd { .. } => "stream_end",
        }
    }
}

/// A message about one subscriber or ingest connection (no sequence number).
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Notice<'a> {
    /// First message of an events socket: the stream (`None` on `/v1/events`) and the seq its
    /// next message will have.
    Hello {
        stream: Option<&'a str>,
        next_seq: Option<u64>,
    },
    /// `?since=` asked for messages no longer kept: seq `from..=to` are lost to this subscriber.
    Gap {
        stream: &'a str,
        from: u64,
        to: u64,
        missed: u64,
    },
    /// The subscriber fell behind and skipped `missed` messages.
    Lagged {
        stream: Option<&'a str>,
        missed: u64,
    },
    /// Ingest WebSocket: a frame or header was refused (the socket stays open).
    Error {
        frame_id: Option<u64>,
        error: &'a ApiError,
    },
}

impl Notice<'_> {
    pub fn gap(stream: &str, from: u64, to: u64) -> Notice<'_> {
        Notice::Gap {
            stream,
            from,
            to,
            missed: to - from + 1,
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("notices serialise")
    }
}

/// A frame's result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameReport {
    pub frame_id: u64,
    pub timestamp: Option<f64>,
    /// Unix time (s) the result was published, to the millisecond.
    pub server_time: f64,
    pub width: u32,
    pub height: u32,
    #[serde(flatten)]
    pub tracks: FrameTracks,
    /// Detections the tracker was given.
    pub detections: usize,
    /// `[width, height]` the detector ran at.
    pub input_size: [u32; 2],
    pub latency_ms: LatencyMs,
    /// The stream's processing rate over the last ~2 s.
    pub fps: f64,
}

/// What the tracker reports on one frame.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameTracks {
    pub mode: Mode,
    /// Single-target: the target's state on this frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub state: Option<TargetState>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ncc: Option<f64>,
    /// No track reported on this frame.
    pub absent: bool,
    pub tracks: Vec<TrackJson>,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Single,
    Multi,
}

/// Per-stage latency of one frame, in milliseconds (to the microsecond).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct LatencyMs {
    pub queue: f64,
    pub decode: f64,
    pub resize: f64,
    pub session_wait: f64,
    pub detect: f64,
    pub track: f64,
    pub total: f64,
}

/// A track as messages show it (Frigate-like).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrackJson {
    pub id: u64,
    pub class: Option<String>,
    /// `[x, y, w, h]` in frame pixels, to 0.01 px.
    #[serde(rename = "box")]
    pub bbox: [f64; 4],
    pub score: Option<f32>,
    pub state: TrackStatus,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ncc: Option<f64>,
}

impl TrackJson {
    pub fn set_box(&mut self, b: &BBox) {
        let r = |v: f64| (v * 100.0).round() / 100.0;
        self.bbox = [r(b.x), r(b.y), r(b.w), r(b.h)];
    }
}

/// A track's state: a single-target state or a multi-object lifecycle state.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(untagged)]
pub enum TrackStatus {
    Single(TargetState),
    Multi(TrackState),
}

/// `update`: the track's state and class before the change.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Previous {
    pub state: TrackStatus,
    pub class: Option<String>,
}

/// Why reporting stopped: the stream was deleted, the service is stopping, or the pipeline
/// failed and was rebuilt (its tracks restart).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    StreamDeleted,
    Shutdown,
    PipelineRestarted,
}

/// Why a single target is reported absent.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AbsentReason {
    /// Not seen since the stream started.
    Start,
    Lost,
    #[serde(untagged)]
    Stopped(StopReason),
}

/// Why a multi-object track ended: its tracker removed it, or reporting stopped.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(untagged)]
pub enum EndCause {
    Tracker(EndReason),
    Stopped(StopReason),
}

/// A source's status report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SourceReport {
    /// running | ended | failed | retrying | stopped
    pub status: &'static str,
    pub url: Option<String>,
    pub message: Option<String>,
    pub attempt: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retry_in_s: Option<f64>,
    /// Frames of the pass that ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<u64>,
}

#[cfg(test)]
mod tests {
    use serde_json::{Value, json};

    use super::*;

    fn value<T: Serialize>(t: &T) -> Value {
        serde_json::to_value(t).unwrap()
    }

    #[test]
    fn the_tag_is_the_type_and_reasons_are_plain_strings() {
        let track = TrackJson {
            id: 3,
            class: Some("drone".into()),
            bbox: [1.0, 2.0, 3.0, 4.0],
            score: Some(0.5),
            state: TrackStatus::Multi(TrackState::Removed),
            ncc: None,
        };
        let end = Event::End {
            frame_id: 7,
            timestamp: None,
            track: track.clone(),
            reason: EndCause::Tracker(EndReason::Expired),
        };
        assert_eq!(end.kind(), "end");
        assert_eq!(
            value(&end),
            json!({"type": "end", "frame_id": 7, "timestamp": null, "reason": "expired",
                   "track": {"id": 3, "class": "drone", "box": [1.0, 2.0, 3.0, 4.0],
                             "score": 0.5, "state": "removed"}})
        );
        let absent = Event::Absent {
            frame_id: 1,
            timestamp: Some(0.5),
            track_id: None,
            reason: AbsentReason::Stopped(StopReason::PipelineRestarted),
        };
        assert_eq!(value(&absent)["reason"], "pipeline_restarted");
        let stop = Event::StreamEnd {
            reason: StopReason::StreamDeleted,
        };
        assert_eq!(
            value(&stop),
            json!({"type": "stream_end", "reason": "stream_deleted"})
        );
        assert_eq!(
            value(&TrackStatus::Single(TargetState::Coasted)),
            json!("coasted")
        );
    }

    #[test]
    fn a_frame_report_flattens_its_tracks() {
        let report = FrameReport {
            frame_id: 2,
            timestamp: Some(0.1),
            server_time: 1.0,
            width: 64,
            height: 48,
            tracks: FrameTracks {
                mode: Mode::Single,
                state: Some(TargetState::Absent),
                ncc: None,
                absent: true,
                tracks: vec![],
            },
            detections: 0,
            input_size: [64, 48],
            latency_ms: LatencyMs {
                queue: 0.0,
                decode: 0.0,
                resize: 0.0,
                session_wait: 0.0,
                detect: 0.0,
                track: 0.0,
                total: 0.0,
            },
            fps: 0.0,
        };
        let v = value(&Event::Frame(Box::new(report)));
        assert_eq!(
            (&v["type"], &v["mode"], &v["state"], &v["absent"]),
            (
                &json!("frame"),
                &json!("single"),
                &json!("absent"),
                &json!(true)
            )
        );
        assert!(v.get("ncc").is_none() && v.get("tracks").is_some());
    }

    #[test]
    fn notices() {
        assert_eq!(
            value(&Notice::gap("s", 3, 5)),
            json!({"type": "gap", "stream": "s", "from": 3, "to": 5, "missed": 3})
        );
        assert_eq!(
            Notice::Hello {
                stream: None,
                next_seq: None
            }
            .to_json(),
            r#"{"type":"hello","stream":null,"next_seq":null}"#
        );
    }
}
