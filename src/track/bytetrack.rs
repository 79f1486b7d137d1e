//! ByteTrack (Zhang et al., ECCV 2022), reference `ifzhang/ByteTrack` `BYTETracker`: BYTE
//! association (see [`super::byte`]) with the xyah Kalman filter and IoU costs.

use super::byte::{ByteTracker, ByteVariant, byte_config};
use super::cost::Similarity;
use super::kalman::{BoxModel, Nsa};

byte_config! {
    /// `[bytetrack]` in the config; defaults are the reference's (`track_thresh` 0.5, new tracks
    /// at `track_thresh + 0.1`, low 0.1, `match_thresh` 0.8, `track_buffer` 30, score fusion on).
    pub struct ByteTrackConfig {}
    variant(|_c| ByteVariant {
        similarity: Similarity::Iou,
        model: BoxModel::Xyah,
        nsa: Nsa::Off,
        output_unconfirmed: false,
        appearance: None,
    })
}

/// ByteTrack for one stream of `frame_rate` fps (the config's `frame_rate` when unknown).
pub fn new(config: &ByteTrackConfig, frame_rate: Option<f64>) -> ByteTracker {
    ByteTracker::new(config.params(frame_rate))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::core::{BBox, Detection};
    use crate::track::sort::tests::{CTX, crossing, det, id_near};
    use crate::track::{EndReason, MultiOutput, TrackState};

    fn tracker(sets: &[&str]) -> ByteTracker {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        new(&Config::load(None, &sets).unwrap().bytetrack, None)
    }

    fn step(t: &mut ByteTracker, dets: &[Detection]) -> MultiOutput {
        t.step(&CTX, dets)
    }

    #[test]
    fn buffer_scales_with_frame_rate() {
        let c = Config::defaults().bytetrack;
        assert_eq!(c.params(None).max_time_lost, 30);
        assert_eq!(c.params(Some(14.0)).max_time_lost, 14);
        assert_eq!(c.params(Some(60.0)).max_time_lost, 60);
        assert_eq!(crate::track::byte::buffer_size(25.0, 30), 25);
    }

    #[test]
    fn first_frame_tracks_are_confirmed_later_ones_need_a_second_match() {
        let mut t = tracker(&[]);
        let out = step(&mut t, &[det(0.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(
            (out.tracks[0].id, out.tracks[0].state),
            (1, TrackState::Confirmed)
        );
        // A new object on frame 2 is unconfirmed (not reported) until matched on frame 3.
        let out = step(&mut t, &[det(1.0, 0.0, 0.9), det(300.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
        let out = step(&mut t, &[det(2.0, 0.0, 0.9), det(300.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.iter().map(|t| t.id).collect::<Vec<_>>(), [1, 2]);
        // An unconfirmed track that is not matched again is removed as unconfirmed.
        let out = step(
            &mut t,
            &[
                det(3.0, 0.0, 0.9),
                det(300.0, 0.0, 0.9),
                det(500.0, 0.0, 0.9),
            ],
        );
        assert_eq!(out.tracks.len(), 2);
        let out = step(&mut t, &[det(4.0, 0.0, 0.9), det(300.0, 0.0, 0.9)]);
        assert_eq!(out.ended.len(), 1);
        assert_eq!(
            (out.ended[0].id, out.ended[0].reason),
            (3, EndReason::Unconfirmed)
        );
    }

    #[test]
    fn low_score_detection_is_rescued_by_the_second_stage() {
        let mut t = tracker(&[]);
        for f in 0..5 {
            step(&mut t, &[det(4.0 * f as f64, 0.0, 0.9)]);
        }
        // Score 0.3: below track_high_thresh (0.5), above track_low_thresh (0.1).
        let out = step(&mut t, &[det(20.0, 0.0, 0.3)]);
        assert_eq!(out.tracks.len(), 1, "kept by the low-score stage");
        assert_eq!((out.tracks[0].id, out.tracks[0].score), (1, 0.3));
        assert_eq!(out.tracks[0].time_since_update, 0);
        // Without the second stage (low threshold above the score) the track is lost.
        let mut t = tracker(&["bytetrack.track_low_thresh=0.35"]);
        for f in 0..5 {
            step(&mut t, &[det(4.0 * f as f64, 0.0, 0.9)]);
        }
        assert!(step(&mut t, &[det(20.0, 0.0, 0.3)]).tracks.is_empty());
        // A low-score detection never starts a track.
        let mut t = tracker(&[]);
        for _ in 0..3 {
            assert!(step(&mut t, &[det(0.0, 0.0, 0.4)]).tracks.is_empty());
        }
        assert!(t.is_empty());
    }

    #[test]
    fn lost_track_is_recovered_within_the_buffer_and_expires_after() {
        let mut t = tracker(&["bytetrack.track_buffer=10"]);
        for f in 0..10 {
            step(&mut t, &[det(3.0 * f as f64, 0.0, 0.9)]);
        }
        for _ in 10..16 {
            assert!(
                step(&mut t, &[]).tracks.is_empty(),
                "lost tracks are not reported"
            );
        }
        let out = step(&mut t, &[det(48.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(out.tracks[0].id, 1, "refound by the prediction");
        assert_eq!(out.tracks[0].state, TrackState::Confirmed);
        let mut ended = Vec::new();
        for _ in 0..12 {
            ended.extend(step(&mut t, &[]).ended);
        }
        assert_eq!(ended.len(), 1);
        assert_eq!((ended[0].id, ended[0].reason), (1, EndReason::Expired));
        assert!(t.is_empty());
    }

    #[test]
    fn crossing_objects_keep_their_ids() {
        let mut t = tracker(&[]);
        for f in 0..40 {
            let out = step(&mut t, &crossing(f));
            let a = id_near(&out, 10.0 + 6.0 * f as f64, 100.0);
            let b = id_near(&out, 250.0 - 6.0 * f as f64, 115.0);
            assert_eq!((a, b), (Some(1), Some(2)), "frame {f}");
        }
    }

    #[test]
    fn empty_frames_and_bounded_state_over_a_long_stream() {
        let mut t = tracker(&[]);
        for _ in 0..3 {
            assert_eq!(step(&mut t, &[]), MultiOutput::default());
        }
        let mut ended = 0;
        for f in 0..3000u32 {
            // Objects appear for a while at a new place, then vanish for good.
            let k = (f / 50) as f64;
            let dets: Vec<Detection> = if f % 50 < 30 {
                (0..3)
                    .map(|j| det(30.0 * j as f64 + 200.0 * (k % 3.0), 50.0 * (k % 7.0), 0.9))
                    .collect()
            } else {
                vec![]
            };
            ended += step(&mut t, &dets).ended.len();
            assert!(t.len() <= 12, "{} live tracks at frame {f}", t.len());
        }
        assert!(ended > 100);
    }

    #[test]
    fn duplicate_of_a_lost_track_is_removed() {
        // Two near-identical boxes on frame 1 start two confirmed tracks; on frame 2 one box
        // remains, one track takes it and the other is lost on top of it: the lost one, tracked
        // for fewer frames, is removed as a duplicate.
        let mut t = tracker(&[]);
        let b = |x: f64| Detection::new(BBox::from_xywh(x, 0.0, 20.0, 40.0), 0.9, 0);
        assert_eq!(step(&mut t, &[b(0.0), b(1.0)]).tracks.len(), 2);
        let out = step(&mut t, &[b(0.5)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(out.ended.len(), 1);
        assert_eq!(out.ended[0].reason, EndReason::Duplicate);
        assert_ne!(out.ended[0].id, out.tracks[0].id);
        assert_eq!(t.len(), 1);
    }
}
