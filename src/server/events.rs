//! Stream messages: what they say (frame results, track lifecycle, source and drop reports),
//! their per-stream sequence numbers, and the bounded replay ring behind `?since=SEQ`.
//!
//! Every message a stream publishes gets the next sequence number of that stream (1, 2, ...), is
//! serialised once, kept in a ring of the last `server.replay_buffer` messages and sent to the
//! stream's subscribers and to `/v1/events` through `tokio::sync::broadcast` channels. A subscriber
//! that falls more than `server.subscriber_buffer` messages behind skips messages (the channel
//! tells it how many) and is sent a `lagged` message; a reconnect with `?since=` older than the ring
//! gets a `gap` message. Neither ever blocks ingest.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use axum::extract::ws::Utf8Bytes;
use serde::Serialize;
use serde_json::{Map, Value, json};
use tokio::sync::broadcast;

use super::state::Persisted;
use crate::core::BBox;
use crate::track::{TargetResult, TargetState, TrackerOutput};

/// One published message, serialised once and shared by every subscriber.
#[derive(Debug)]
pub struct Message {
    pub seq: u64,
    pub stream: String,
    pub kind: &'static str,
    pub json: Utf8Bytes,
}

impl Message {
    pub fn value(&self) -> Value {
        serde_json::from_str(self.json.as_str()).expect("published messages are JSON")
    }
}

/// The per-stream log: sequence numbers, replay ring, broadcast.
pub struct EventLog {
    stream: String,
    inner: Mutex<Ring>,
    /// Saves the stream's seq reservation (`server.state_dir`), so numbers continue after a restart.
    persisted: Option<Arc<Persisted>>,
    tx: broadcast::Sender<Arc<Message>>,
    global: broadcast::Sender<Arc<Message>>,
}

struct Ring {
    next_seq: u64,
    messages: VecDeque<Arc<Message>>,
    capacity: usize,
}

/// What a new subscriber gets: missed messages still in the ring, a gap if some are gone, and the
/// live channel (subscribed under the same lock, so nothing is lost or doubled in between).
pub struct Subscription {
    pub gap: Option<(u64, u64)>,
    pub backlog: Vec<Arc<Message>>,
    pub next_seq: u64,
    pub rx: broadcast::Receiver<Arc<Message>>,
}

impl EventLog {
    /// A log whose first message gets `first_seq` (1, or where a restarted stream continues).
    pub fn new(
        stream: &str,
        capacity: usize,
        subscriber_buffer: usize,
        global: broadcast::Sender<Arc<Message>>,
        first_seq: u64,
        persisted: Option<Arc<Persisted>>,
    ) -> Self {
        let (tx, _) = broadcast::channel(subscriber_buffer.max(1));
        Self {
            stream: stream.to_string(),
            persisted,
            inner: Mutex::new(Ring {
                next_seq: first_seq.max(1),
                messages: VecDeque::with_capacity(capacity.min(4096)),
                capacity: capacity.max(1),
            }),
            tx,
            global,
        }
    }

    /// Publishes `body` (an object with at least `type`): adds `seq` and `stream`, keeps it in the
    /// ring and sends it to subscribers. Returns the message.
    pub fn publish(&self, kind: &'static str, mut body: Map<String, Value>) -> Arc<Message> {
        let mut ring = self.inner.lock().expect("event ring lock");
        let seq = ring.next_seq;
        if let Some(p) = &self.persisted {
            p.reserve_seq(seq);
        }
        ring.next_seq += 1;
        let mut obj = Map::with_capacity(body.len() + 3);
        obj.insert("seq".into(), seq.into());
        obj.insert("type".into(), kind.into());
        obj.insert("stream".into(), self.stream.clone().into());
        obj.append(&mut body);
        let json = serde_json::to_string(&Value::Object(obj)).expect("message serialises");
        let msg = Arc::new(Message {
            seq,
            stream: self.stream.clone(),
            kind,
            json: Utf8Bytes::from(json),
        });
        if ring.messages.len() == ring.capacity {
            ring.messages.pop_front();
        }
        ring.messages.push_back(msg.clone());
        // No receivers is fine: the ring keeps the message for later subscribers.
        let _ = self.tx.send(msg.clone());
        let _ = self.global.send(msg.clone());
        msg
    }

    /// Subscribes; with `since = Some(s)` the messages after `s` still in the ring come first.
    pub fn subscribe(&self, since: Option<u64>) -> Subscription {
        let ring = self.inner.lock().expect("event ring lock");
        let rx = self.tx.subscribe();
        let mut gap = None;
        let mut backlog = Vec::new();
        if let Some(since) = since {
            let wanted = since.saturating_add(1);
            let oldest = ring.messages.front().map_or(ring.next_seq, |m| m.seq);
            if wanted < oldest {
                gap = Some((wanted, oldest - 1));
            }
            backlog.extend(ring.messages.iter().filter(|m| m.seq >= wanted).cloned());
        }
        Subscription {
            gap,
            backlog,
            next_seq: ring.next_seq,
            rx,
        }
    }

    pub fn next_seq(&self) -> u64 {
        self.inner.lock().expect("event ring lock").next_seq
    }
}

/// A track as messages show it (Frigate-like).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrackJson {
    pub id: u64,
    pub class: Option<String>,
    /// `[x, y, w, h]` in frame pixels.
    #[serde(rename = "box")]
    pub bbox: [f64; 4],
    pub score: Option<f32>,
    pub state: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ncc: Option<f64>,
}

/// Turns tracker outputs into per-frame results and lifecycle transitions, per stream.
pub struct EventState {
    class_names: Vec<String>,
    /// Added to the tracker's ids: ids continue past every id the stream published before a
    /// restart of its pipeline or of the service.
    id_base: u64,
    /// Highest track id published (`id_base` before the first).
    max_id: u64,
    next_track_id: u64,
    /// Single-target: the id of the present target; `None` = absent. `present` is `None` before
    /// the first frame.
    current: Option<u64>,
    present: Option<bool>,
    last_track: Option<TrackJson>,
    /// Multi-object: tracks announced with `new` and not yet ended, with their latest report
    /// (bounded: the tracker reports an end for every track it removes).
    announced: std::collections::BTreeMap<u64, TrackJson>,
}

/// What one frame produced: the frame's `tracks`/`absent` fields and the lifecycle messages.
pub struct Converted {
    pub fields: Map<String, Value>,
    pub transitions: Vec<(&'static str, Map<String, Value>)>,
    pub active_tracks: usize,
}

impl Converted {
    /// Adds the frame's reported `tracks` (none = `absent`) to its other fields.
    fn new(
        mut fields: Map<String, Value>,
        tracks: Vec<TrackJson>,
        transitions: Vec<(&'static str, Map<String, Value>)>,
    ) -> Self {
        fields.insert("absent".into(), tracks.is_empty().into());
        let active_tracks = tracks.len();
        fields.insert("tracks".into(), json!(tracks));
        Self {
            fields,
            transitions,
            active_tracks,
        }
    }
}

impl EventState {
    /// Track ids start after `id_base`.
    pub fn new(class_names: Vec<String>, id_base: u64) -> Self {
        Self {
            class_names,
            id_base,
            max_id: id_base,
            next_track_id: id_base + 1,
            current: None,
            present: None,
            last_track: None,
            announced: Default::default(),
        }
    }

    fn class_name(&self, class: Option<u32>) -> Option<String> {
        class.map(|c| {
            self.class_names
                .get(c as usize)
                .cloned()
                .unwrap_or_else(|| format!("class{c}"))
        })
    }

    /// The tracks and transitions of one tracker output.
    pub fn convert(&mut self, output: &TrackerOutput) -> Converted {
        let c = match output {
            TrackerOutput::Single(target) => self.single(target),
            TrackerOutput::Multi(out) => self.multi(out),
        };
        self.max_id = self.max_id.max(self.next_track_id - 1);
        c
    }

    /// The highest track id published so far (or the base).
    pub fn max_track_id(&self) -> u64 {
        self.max_id
    }

    /// Multi-object: `new` the first frame a track is reported, `update` when a reported track's
    /// state (tentative/confirmed/lost) or class changes, `end` when the tracker removes an
    /// announced track. Box moves are not lifecycle changes: per-frame results carry every track.
    fn multi(&mut self, out: &crate::track::MultiOutput) -> Converted {
        let mut transitions = Vec::new();
        let tracks: Vec<TrackJson> = out
            .tracks
            .iter()
            .map(|t| {
                let state = serde_json::to_value(t.state)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default();
                TrackJson {
                    id: self.id_base + t.id,
                    class: self.class_name(Some(t.class)),
                    bbox: xywh(&t.bbox),
                    score: Some(t.score),
                    state,
                    ncc: None,
                }
            })
            .collect();
        if let Some(m) = tracks.iter().map(|t| t.id).max() {
            self.max_id = self.max_id.max(m);
        }
        for t in &tracks {
            let kind = match self.announced.insert(t.id, t.clone()) {
                None => "new",
                Some(before) if before.state != t.state || before.class != t.class => {
                    let mut m = Map::new();
                    m.insert("track".into(), json!(t));
                    m.insert(
                        "previous".into(),
                        json!({"state": before.state, "class": before.class}),
                    );
                    transitions.push(("update", m));
                    continue;
                }
                Some(_) => continue,
            };
            let mut m = Map::new();
            m.insert("track".into(), json!(t));
            transitions.push((kind, m));
        }
        for e in &out.ended {
            if let Some(last) = self.announced.remove(&(self.id_base + e.id)) {
                let mut m = Map::new();
                let last = TrackJson {
                    bbox: xywh(&e.last_bbox),
                    state: "removed".into(),
                    ..last
                };
                m.insert("track".into(), json!(last));
                let reason = serde_json::to_value(e.reason)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default();
                m.insert("reason".into(), reason.into());
                transitions.push(("end", m));
            }
        }
        let mut fields = Map::new();
        fields.insert("mode".into(), "multi".into());
        Converted::new(fields, tracks, transitions)
    }

    fn single(&mut self, target: &TargetResult) -> Converted {
        let mut transitions = Vec::new();
        let mut fields = Map::new();
        fields.insert("mode".into(), "single".into());
        fields.insert("state".into(), state_name(target.state).into());
        let tracks = match target.bbox {
            Some(b) if target.state != TargetState::Absent => {
                let id = match self.current {
                    Some(id) => id,
                    None => {
                        let id = self.next_track_id;
                        self.next_track_id += 1;
                        self.current = Some(id);
                        id
                    }
                };
                let track = TrackJson {
                    id,
                    class: self.class_name(target.class),
                    bbox: xywh(&b),
                    score: target.score,
                    state: state_name(target.state).to_string(),
                    ncc: target.ncc,
                };
                if self.present != Some(true) {
                    let mut m = Map::new();
                    m.insert("track".into(), json!(track));
                    transitions.push(("present", m));
                }
                self.present = Some(true);
                self.last_track = Some(track.clone());
                vec![track]
            }
            _ => {
                if self.present != Some(false) {
                    let mut m = Map::new();
                    m.insert("track_id".into(), json!(self.current));
                    m.insert(
                        "reason".into(),
                        if self.present.is_none() {
                            "start"
                        } else {
                            "lost"
                        }
                        .into(),
                    );
                    transitions.push(("absent", m));
                }
                self.present = Some(false);
                self.current = None;
                Vec::new()
            }
        };
        if let Some(ncc) = target.ncc {
            fields.insert("ncc".into(), ncc.into());
        }
        Converted::new(fields, tracks, transitions)
    }

    /// Ends what is reported (stream deleted or server stopping): the transitions to publish.
    pub fn finish(&mut self, reason: &str) -> Vec<(&'static str, Map<String, Value>)> {
        let mut out = Vec::new();
        if self.present == Some(true) {
            let mut m = Map::new();
            m.insert("track_id".into(), json!(self.current));
            m.insert("reason".into(), reason.into());
            out.push(("absent", m));
        }
        self.present = Some(false);
        self.current = None;
        for (_, last) in std::mem::take(&mut self.announced) {
            let mut m = Map::new();
            m.insert("track".into(), json!(last));
            m.insert("reason".into(), reason.into());
            out.push(("end", m));
        }
        out
    }
}

fn xywh(b: &BBox) -> [f64; 4] {
    let r = |v: f64| (v * 100.0).round() / 100.0;
    [r(b.x), r(b.y), r(b.w), r(b.h)]
}

pub fn state_name(s: TargetState) -> &'static str {
    match s {
        TargetState::Confirmed => "confirmed",
        TargetState::Associated => "associated",
        TargetState::Verified => "verified",
        TargetState::Coasted => "coasted",
        TargetState::Absent => "absent",
    }
}

/// Subscriber-only messages (no sequence number: they are about the connection, not the stream).
pub fn hello(stream: Option<&str>, next_seq: Option<u64>) -> String {
    json!({"type": "hello", "stream": stream, "next_seq": next_seq}).to_string()
}

pub fn gap(stream: &str, from: u64, to: u64) -> String {
    json!({"type": "gap", "stream": stream, "from": from, "to": to, "missed": to - from + 1})
        .to_string()
}

pub fn lagged(stream: Option<&str>, missed: u64) -> String {
    json!({"type": "lagged", "stream": stream, "missed": missed}).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(cap: usize) -> EventLog {
        let (g, _) = broadcast::channel(8);
        EventLog::new("s", cap, 4, g, 1, None)
    }

    fn publish(log: &EventLog, n: usize) {
        for i in 0..n {
            let mut m = Map::new();
            m.insert("i".into(), i.into());
            log.publish("frame", m);
        }
    }

    #[test]
    fn sequence_numbers_ring_and_gaps() {
        let l = log(3);
        publish(&l, 5); // seqs 1..=5, ring holds 3..=5
        let s = l.subscribe(Some(3));
        assert_eq!(s.gap, None);
        assert_eq!(s.backlog.iter().map(|m| m.seq).collect::<Vec<_>>(), [4, 5]);
        let s = l.subscribe(Some(0));
        assert_eq!(s.gap, Some((1, 2)));
        assert_eq!(s.backlog.len(), 3);
        let s = l.subscribe(None);
        assert!(s.backlog.is_empty() && s.gap.is_none());
        assert_eq!(s.next_seq, 6);
        let s = l.subscribe(Some(99));
        assert!(s.backlog.is_empty() && s.gap.is_none());
        let v = l.subscribe(Some(4)).backlog[0].value();
        assert_eq!(
            (v["seq"].as_u64(), v["type"].as_str(), v["stream"].as_str()),
            (Some(5), Some("frame"), Some("s"))
        );
    }

    #[test]
    fn slow_receiver_lags_without_blocking() {
        let l = log(100);
        let mut s = l.subscribe(None);
        publish(&l, 10);
        match s.rx.try_recv() {
            Err(broadcast::error::TryRecvError::Lagged(n)) => assert_eq!(n, 6),
            other => panic!("expected a lag, got {other:?}"),
        }
        assert_eq!(s.rx.try_recv().unwrap().seq, 7);
    }

    #[test]
    fn single_target_transitions() {
        let mut st = EventState::new(vec!["drone".into()], 0);
        let absent = TrackerOutput::Single(TargetResult::absent());
        let seen = TrackerOutput::Single(TargetResult {
            bbox: Some(BBox::from_xywh(1.0, 2.0, 3.0, 4.0)),
            state: TargetState::Confirmed,
            score: Some(0.9),
            class: Some(0),
            ncc: None,
        });
        let c = st.convert(&absent);
        assert_eq!(
            c.transitions.iter().map(|t| t.0).collect::<Vec<_>>(),
            ["absent"]
        );
        assert!(st.convert(&absent).transitions.is_empty());
        let c = st.convert(&seen);
        assert_eq!(c.transitions[0].0, "present");
        assert_eq!(c.fields["tracks"][0]["id"], 1);
        assert_eq!(c.fields["tracks"][0]["class"], "drone");
        assert!(st.convert(&seen).transitions.is_empty());
        assert_eq!(st.convert(&absent).transitions[0].1["track_id"], 1);
        assert_eq!(
            st.convert(&seen).fields["tracks"][0]["id"],
            2,
            "a re-acquisition is a new track"
        );
        assert_eq!(st.finish("stream_deleted")[0].1["reason"], "stream_deleted");
    }

    #[test]
    fn multi_object_new_update_and_end() {
        use crate::track::{EndReason, EndedTrack, MultiOutput, Track, TrackState};
        let mut st = EventState::new(vec!["drone".into(), "bird".into()], 0);
        let track = |id, class| Track {
            id,
            bbox: BBox::from_xywh(id as f64, 0.0, 5.0, 5.0),
            score: 0.8,
            class,
            state: TrackState::Confirmed,
            hits: 3,
            age: 3,
            time_since_update: 0,
        };
        let frame = |tracks, ended| TrackerOutput::Multi(MultiOutput { tracks, ended });
        let c = st.convert(&frame(vec![track(1, 0), track(2, 1)], vec![]));
        let kinds: Vec<_> = c.transitions.iter().map(|t| t.0).collect();
        assert_eq!(kinds, ["new", "new"]);
        assert_eq!(c.fields["tracks"][1]["class"], "bird");
        assert_eq!(c.active_tracks, 2);
        // A moved box is no lifecycle change; a state or class change is an `update`.
        let mut moved = track(1, 0);
        moved.bbox = BBox::from_xywh(3.0, 1.0, 5.0, 5.0);
        assert!(
            st.convert(&frame(vec![moved, track(2, 1)], vec![]))
                .transitions
                .is_empty()
        );
        let mut lost = track(2, 1);
        lost.state = TrackState::Lost;
        let c = st.convert(&frame(vec![track(1, 0), lost], vec![]));
        assert_eq!(c.transitions.len(), 1);
        let (kind, update) = &c.transitions[0];
        assert_eq!(*kind, "update");
        assert_eq!(
            (&update["track"]["state"], &update["previous"]["state"]),
            (&json!("lost"), &json!("confirmed"))
        );
        let c = st.convert(&frame(vec![track(1, 1), track(2, 1)], vec![]));
        let kinds: Vec<_> = c
            .transitions
            .iter()
            .map(|t| (t.0, t.1["track"]["id"].clone()))
            .collect();
        assert_eq!(kinds, [("update", json!(1)), ("update", json!(2))]);
        assert_eq!(c.transitions[0].1["previous"]["class"], "drone");
        let ended = EndedTrack {
            id: 2,
            reason: EndReason::Expired,
            hits: 3,
            age: 9,
            last_bbox: BBox::from_xywh(7.0, 0.0, 5.0, 5.0),
        };
        let c = st.convert(&frame(vec![track(1, 1)], vec![ended]));
        assert_eq!(c.transitions.len(), 1);
        let (kind, end) = &c.transitions[0];
        assert_eq!((*kind, &end["reason"]), ("end", &json!("expired")));
        assert_eq!(
            (&end["track"]["class"], &end["track"]["box"][0]),
            (&json!("bird"), &json!(7.0))
        );
        // Ending the stream ends what is still announced.
        let fin = st.finish("stream_deleted");
        assert_eq!(
            fin.iter()
                .map(|t| (t.0, t.1["track"]["id"].clone()))
                .collect::<Vec<_>>(),
            [("end", json!(1))]
        );
    }
}
