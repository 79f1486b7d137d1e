//! Tracker outputs as messages: per-frame tracks and lifecycle transitions, per stream.

use std::collections::BTreeMap;

use super::message::{
    AbsentReason, EndCause, Event, FrameTracks, Mode, Previous, StopReason, TrackJson, TrackStatus,
};
use crate::track::{MultiOutput, TargetResult, TargetState, TrackerOutput};

/// The frame the transitions belong to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct At {
    pub frame_id: u64,
    pub timestamp: Option<f64>,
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
    /// Multi-object: tracks announced with `new` and not yet ended, with their latest report
    /// (bounded: the tracker reports an end for every track it removes).
    announced: BTreeMap<u64, TrackJson>,
}

/// What one frame produced: its reported tracks and the lifecycle messages.
pub struct Converted {
    pub tracks: FrameTracks,
    pub transitions: Vec<Event>,
}

impl Converted {
    pub fn active_tracks(&self) -> usize {
        self.tracks.tracks.len()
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
            announced: BTreeMap::new(),
        }
    }

    /// The detector's class names the events use.
    pub fn class_names(&self) -> &[String] {
        &self.class_names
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
    pub fn convert(&mut self, output: &TrackerOutput, at: At) -> Converted {
        let c = match output {
            TrackerOutput::Single(target) => self.single(target, at),
            TrackerOutput::Multi(out) => self.multi(out, at),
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
    fn multi(&mut self, out: &MultiOutput, at: At) -> Converted {
        let At {
            frame_id,
            timestamp,
        } = at;
        let mut transitions = Vec::new();
        let tracks: Vec<TrackJson> = out
            .tracks
            .iter()
            .map(|t| {
                let mut json = TrackJson {
                    id: self.id_base + t.id,
                    class: self.class_name(Some(t.class)),
                    bbox: [0.0; 4],
                    score: Some(t.score),
                    state: TrackStatus::Multi(t.state),
                    ncc: None,
                };
                json.set_box(&t.bbox);
                json
            })
            .collect();
        if let Some(m) = tracks.iter().map(|t| t.id).max() {
            self.max_id = self.max_id.max(m);
        }
        for t in &tracks {
            match self.announced.insert(t.id, t.clone()) {
                None => transitions.push(Event::New {
                    frame_id,
                    timestamp,
                    track: t.clone(),
                }),
                Some(before) if before.state != t.state || before.class != t.class => transitions
                    .push(Event::Update {
                        frame_id,
                        timestamp,
                        track: t.clone(),
                        previous: Previous {
                            state: before.state,
                            class: before.class,
                        },
                    }),
                Some(_) => {}
            }
        }
        for e in &out.ended {
            if let Some(mut track) = self.announced.remove(&(self.id_base + e.id)) {
                track.set_box(&e.last_bbox);
                track.state = TrackStatus::Multi(crate::track::TrackState::Removed);
                transitions.push(Event::End {
                    frame_id,
                    timestamp,
                    track,
                    reason: EndCause::Tracker(e.reason),
                });
            }
        }
        Converted {
            tracks: FrameTracks {
                mode: Mode::Multi,
                state: None,
                ncc: None,
                absent: tracks.is_empty(),
                tracks,
            },
            transitions,
        }
    }

    fn single(&mut self, target: &TargetResult, at: At) -> Converted {
        let At {
            frame_id,
            timestamp,
        } = at;
        let mut transitions = Vec::new();
        let tracks = match target.bbox {
            Some(b) if target.state != TargetState::Absent => {
                let id = *self.current.get_or_insert_with(|| {
                    self.next_track_id += 1;
                    self.next_track_id - 1
                });
                let mut track = TrackJson {
                    id,
                    class: self.class_name(target.class),
                    bbox: [0.0; 4],
                    score: target.score,
                    state: TrackStatus::Single(target.state),
                    ncc: target.ncc,
                };
                track.set_box(&b);
                if self.present != Some(true) {
                    transitions.push(Event::Present {
                        frame_id,
                        timestamp,
                        track: track.clone(),
                    });
                }
                self.present = Some(true);
                vec![track]
            }
            _ => {
                if self.present != Some(false) {
                    transitions.push(Event::Absent {
                        frame_id,
                        timestamp,
                        track_id: self.current,
                        reason: if self.present.is_none() {
                            AbsentReason::Start
                        } else {
                            AbsentReason::Lost
                        },
                    });
                }
                self.present = Some(false);
                self.current = None;
                Vec::new()
            }
        };
        Converted {
            tracks: FrameTracks {
                mode: Mode::Single,
                state: Some(target.state),
                ncc: target.ncc,
                absent: tracks.is_empty(),
                tracks,
            },
            transitions,
        }
    }

    /// Ends what is reported (stream deleted, server stopping, pipeline rebuilt): the
    /// transitions to publish, dated `at` (the stream's last frame).
    pub fn finish(&mut self, reason: StopReason, at: At) -> Vec<Event> {
        let At {
            frame_id,
            timestamp,
        } = at;
        let mut out = Vec::new();
        if self.present == Some(true) {
            out.push(Event::Absent {
                frame_id,
                timestamp,
                track_id: self.current,
                reason: AbsentReason::Stopped(reason),
            });
        }
        self.present = Some(false);
        self.current = None;
        for (_, track) in std::mem::take(&mut self.announced) {
            out.push(Event::End {
                frame_id,
                timestamp,
                track,
                reason: EndCause::Stopped(reason),
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use serde_json::{Value, json};

    use super::*;
    use crate::core::BBox;
    use crate::track::{EndReason, EndedTrack, Track, TrackState};

    const AT: At = At {
        frame_id: 4,
        timestamp: Some(0.25),
    };

    fn kinds(events: &[Event]) -> Vec<&'static str> {
        events.iter().map(Event::kind).collect()
    }

    fn value(e: &Event) -> Value {
        serde_json::to_value(e).unwrap()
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
        let c = st.convert(&absent, AT);
        assert_eq!(kinds(&c.transitions), ["absent"]);
        assert_eq!(value(&c.transitions[0])["reason"], "start");
        assert_eq!(value(&c.transitions[0])["frame_id"], 4);
        assert!(st.convert(&absent, AT).transitions.is_empty());
        let c = st.convert(&seen, AT);
        assert_eq!(kinds(&c.transitions), ["present"]);
        assert_eq!(c.tracks.tracks[0].id, 1);
        assert_eq!(c.tracks.tracks[0].class.as_deref(), Some("drone"));
        assert_eq!(c.active_tracks(), 1);
        assert!(st.convert(&seen, AT).transitions.is_empty());
        let lost = st.convert(&absent, AT);
        assert_eq!(
            (
                value(&lost.transitions[0])["track_id"].clone(),
                value(&lost.transitions[0])["reason"].clone()
            ),
            (json!(1), json!("lost"))
        );
        assert_eq!(
            st.convert(&seen, AT).tracks.tracks[0].id,
            2,
            "a re-acquisition is a new track"
        );
        let fin = st.finish(StopReason::StreamDeleted, AT);
        assert_eq!(value(&fin[0])["reason"], "stream_deleted");
        assert!(st.finish(StopReason::Shutdown, AT).is_empty());
    }

    #[test]
    fn multi_object_new_update_and_end() {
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
        let c = st.convert(&frame(vec![track(1, 0), track(2, 1)], vec![]), AT);
        assert_eq!(kinds(&c.transitions), ["new", "new"]);
        assert_eq!(c.tracks.tracks[1].class.as_deref(), Some("bird"));
        assert_eq!(c.active_tracks(), 2);
        // A moved box is no lifecycle change; a state or class change is an `update`.
        let mut moved = track(1, 0);
        moved.bbox = BBox::from_xywh(3.0, 1.0, 5.0, 5.0);
        assert!(
            st.convert(&frame(vec![moved, track(2, 1)], vec![]), AT)
                .transitions
                .is_empty()
        );
        let mut lost = track(2, 1);
        lost.state = TrackState::Lost;
        let c = st.convert(&frame(vec![track(1, 0), lost], vec![]), AT);
        assert_eq!(kinds(&c.transitions), ["update"]);
        let update = value(&c.transitions[0]);
        assert_eq!(
            (&update["track"]["state"], &update["previous"]["state"]),
            (&json!("lost"), &json!("confirmed"))
        );
        let c = st.convert(&frame(vec![track(1, 1), track(2, 1)], vec![]), AT);
        let ids: Vec<_> = c
            .transitions
            .iter()
            .map(|e| (e.kind(), value(e)["track"]["id"].clone()))
            .collect();
        assert_eq!(ids, [("update", json!(1)), ("update", json!(2))]);
        assert_eq!(value(&c.transitions[0])["previous"]["class"], "drone");
        let ended = EndedTrack {
            id: 2,
            reason: EndReason::Expired,
            hits: 3,
            age: 9,
            last_bbox: BBox::from_xywh(7.0, 0.0, 5.0, 5.0),
        };
        let c = st.convert(&frame(vec![track(1, 1)], vec![ended]), AT);
        assert_eq!(kinds(&c.transitions), ["end"]);
        let end = value(&c.transitions[0]);
        assert_eq!(
            (&end["reason"], &end["track"]["state"]),
            (&json!("expired"), &json!("removed"))
        );
        assert_eq!(
            (&end["track"]["class"], &end["track"]["box"][0]),
            (&json!("bird"), &json!(7.0))
        );
        // Ending the stream ends what is still announced.
        let fin = st.finish(StopReason::Shutdown, AT);
        let ended: Vec<_> = fin
            .iter()
            .map(|e| {
                (
                    e.kind(),
                    value(e)["track"]["id"].clone(),
                    value(e)["reason"].clone(),
                )
            })
            .collect();
        assert_eq!(ended, [("end", json!(1), json!("shutdown"))]);
    }
}
