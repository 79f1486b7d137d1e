//! The JSON view of a stream (`GET /v1/streams/{id}`).

use std::sync::atomic::Ordering;

use serde_json::{Map, Value, json};

use super::{Pace, Stream};
use crate::server::App;

impl Stream {
    /// The stream as `GET /v1/streams/{id}` shows it.
    pub fn describe(&self, app: &App) -> Value {
        let id = self.id();
        let m = &app.metrics;
        let dropped: Map<String, Value> = crate::server::metrics::DROP_REASONS
            .iter()
            .map(|r| {
                (
                    r.to_string(),
                    m.frames_dropped.with_label_values(&[id, r]).get().into(),
                )
            })
            .collect();
        let source = self.spec.source.as_ref().map(|s| {
            let st = self
                .source_status
                .lock()
                .expect("source lock")
                .clone()
                .unwrap_or_default();
            json!({
                "url": s.url,
                "pace": if s.pace == Pace::Max { "max" } else { "realtime" },
                "loop": s.looped,
                "status": if st.status.is_empty() { "starting" } else { st.status },
                "message": st.message,
                "attempts": st.attempts,
                "frames": st.frames,
                "frame_rate": self.frame_rate(),
            })
        });
        let state = if self.failed.lock().expect("failed lock").is_some() {
            "failed"
        } else if self.is_closed() {
            "closing"
        } else {
            "running"
        };
        let target = match *self.target_present.lock().expect("target lock") {
            Some(true) => "present",
            Some(false) => "absent",
            None => "unknown",
        };
        let c = &self.spec.config;
        let last = self.last_frame_id.load(Ordering::SeqCst);
        json!({
            "id": id,
            "name": self.spec.name,
            "tracker": self.spec.tracker,
            "detector": self.spec.detector,
            "input_size": c.detector.input_size,
            "target_classes": c.mdtc.target_classes,
            "created_at": self.created_at,
            "state": state,
            "error": self.failed.lock().expect("failed lock").clone(),
            "target": target,
            "source": source,
            // Only what a stream may set: the operator's programs and folders stay private.
            "config": {"pipeline": c.pipeline, "detector": c.detector, "mdtc": c.mdtc},
            "stats": {
                "received": m.frames_received.with_label_values(&[id]).get(),
                "processed": m.frames_processed.with_label_values(&[id]).get(),
                "dropped": dropped,
                "queued": self.queue_len(),
                "fps": (self.fps() * 100.0).round() / 100.0,
                "last_frame_id": if last == u64::MAX { Value::Null } else { last.into() },
                "subscribers": self.subscribers.load(Ordering::SeqCst),
                "next_seq": self.events.next_seq(),
            },
        })
    }
}
