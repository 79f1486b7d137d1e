//! A stream's log: per-stream sequence numbers and the bounded replay ring behind `?since=SEQ`.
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
use serde_json::Value;
use tokio::sync::broadcast;

use super::message::Event;
use crate::server::state::Persisted;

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

/// An event as sent: `seq` and `stream` beside the event's own fields.
#[derive(Serialize)]
struct Numbered<'a> {
    seq: u64,
    stream: &'a str,
    #[serde(flatten)]
    event: &'a Event,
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

    /// Publishes `event` with the next `seq` and the stream's name, keeps it in the ring and
    /// sends it to subscribers. Returns the message.
    pub fn publish(&self, event: &Event) -> Arc<Message> {
        let mut ring = self.inner.lock().expect("event ring lock");
        let seq = ring.next_seq;
        if let Some(p) = &self.persisted {
            p.reserve_seq(seq);
        }
        ring.next_seq += 1;
        let json = serde_json::to_string(&Numbered {
            seq,
            stream: &self.stream,
            event,
        })
        .expect("message serialises");
        let msg = Arc::new(Message {
            seq,
            stream: self.stream.clone(),
            kind: event.kind(),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn log(cap: usize) -> EventLog {
        let (g, _) = broadcast::channel(8);
        EventLog::new("s", cap, 4, g, 1, None)
    }

    fn publish(log: &EventLog, n: usize) {
        for i in 0..n {
            log.publish(&Event::Dropped {
                frame_id: i as u64,
                reason: "queue_full",
            });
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
        assert_eq!(v["frame_id"], 4);
        assert_eq!(
            (v["seq"].as_u64(), v["type"].as_str(), v["stream"].as_str()),
            (Some(5), Some("dropped"), Some("s"))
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
}
