//! The parameters of BYTE association and the config sections of the three trackers that use
//! it (ByteTrack, BoT-SORT, OADA): one macro declares their ten shared keys.

use crate::track::cost::Similarity;
use crate::track::kalman::{BoxModel, Nsa};
use crate::track::unit;

/// Everything that distinguishes ByteTrack, BoT-SORT and OADA within BYTE association.
#[derive(Debug, Clone, PartialEq)]
pub struct ByteParams {
    pub track_high_thresh: f32,
    pub track_low_thresh: f32,
    pub new_track_thresh: f32,
    pub match_thresh: f64,
    pub second_match_thresh: f64,
    pub unconfirmed_match_thresh: f64,
    pub duplicate_iou_dist: f64,
    /// Frames a lost track is kept (`buffer_size`, see [`buffer_size`]).
    pub max_time_lost: u32,
    pub fuse_score: bool,
    /// Overlap measure of every association stage (IoU; OADA uses DIoU).
    pub similarity: Similarity,
    pub model: BoxModel,
    /// NSA Kalman (OADA: the paper's `1 - score` on the measurement noise).
    pub nsa: Nsa,
    /// Report unconfirmed tracks too (BoT-SORT's reference returns all tracked tracks).
    pub output_unconfirmed: bool,
    /// Appearance in the high-score and unconfirmed associations (BoT-SORT's `with_reid`).
    pub appearance: Option<AppearanceGate>,
}

/// BoT-SORT's fusion of appearance with IoU: the cosine distance (halved, as the reference's
/// `embedding_distance / 2`) counts only below `appearance_thresh` and where the IoU distance
/// is within `proximity_thresh`; the cost is the smaller of the two distances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppearanceGate {
    pub proximity_thresh: f64,
    pub appearance_thresh: f64,
}

/// What a BYTE tracker sets beyond the keys all three share.
#[derive(Debug, Clone, Copy)]
pub struct ByteVariant {
    pub similarity: Similarity,
    pub model: BoxModel,
    pub nsa: Nsa,
    pub output_unconfirmed: bool,
    pub appearance: Option<AppearanceGate>,
}

/// Declares a BYTE tracker's config section: the ten keys ByteTrack, BoT-SORT and OADA share
/// (Ultralytics/reference names), then the tracker's own fields. Written out as plain fields,
/// not `#[serde(flatten)]`, which would disable `deny_unknown_fields` and lose the key path in
/// type errors. Generates `params` (given the tracker's [`ByteVariant`]) and `validate`.
macro_rules! byte_config {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $($(#[$fmeta:meta])* pub $field:ident: $ty:ty,)*
        }
        variant(|$this:ident| $variant:expr)
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            pub track_high_thresh: f32,
            pub track_low_thresh: f32,
            pub new_track_thresh: f32,
            pub match_thresh: f64,
            pub second_match_thresh: f64,
            pub unconfirmed_match_thresh: f64,
            pub duplicate_iou_dist: f64,
            pub track_buffer: u32,
            pub frame_rate: f64,
            pub fuse_score: bool,
            $($(#[$fmeta])* pub $field: $ty,)*
        }

        impl $name {
            /// The association parameters for a stream of `frame_rate` (the config's when
            /// `None`).
            pub fn params(&self, frame_rate: Option<f64>) -> $crate::track::byte::ByteParams {
                let $this = self;
                let v: $crate::track::byte::ByteVariant = $variant;
                $crate::track::byte::ByteParams {
                    track_high_thresh: self.track_high_thresh,
                    track_low_thresh: self.track_low_thresh,
                    new_track_thresh: self.new_track_thresh,
                    match_thresh: self.match_thresh,
                    second_match_thresh: self.second_match_thresh,
                    unconfirmed_match_thresh: self.unconfirmed_match_thresh,
                    duplicate_iou_dist: self.duplicate_iou_dist,
                    max_time_lost: $crate::track::byte::buffer_size(
                        frame_rate.unwrap_or(self.frame_rate),
                        self.track_buffer,
                    ),
                    fuse_score: self.fuse_score,
                    similarity: v.similarity,
                    model: v.model,
                    nsa: v.nsa,
                    output_unconfirmed: v.output_unconfirmed,
                    appearance: v.appearance,
                }
            }

            pub fn validate(&self) -> Result<(), (&'static str, String)> {
                $crate::track::byte::validate(&self.params(None), self.frame_rate)
            }
        }
    };
}
pub(crate) use byte_config;

/// Checks the ranges shared by the BYTE trackers' config sections; the error names the key.
pub fn validate(p: &ByteParams, frame_rate: f64) -> Result<(), (&'static str, String)> {
    unit("track_high_thresh", p.track_high_thresh as f64)?;
    unit("track_low_thresh", p.track_low_thresh as f64)?;
    unit("new_track_thresh", p.new_track_thresh as f64)?;
    unit("duplicate_iou_dist", p.duplicate_iou_dist)?;
    if p.track_low_thresh > p.track_high_thresh {
        return Err((
            "track_low_thresh",
            format!(
                "{} is above track_high_thresh ({})",
                p.track_low_thresh, p.track_high_thresh
            ),
        ));
    }
    // Distances are 1 - similarity: in [0, 1] for IoU, [0, 2] for GIoU/DIoU.
    for (key, v) in [
        ("match_thresh", p.match_thresh),
        ("second_match_thresh", p.second_match_thresh),
        ("unconfirmed_match_thresh", p.unconfirmed_match_thresh),
    ] {
        if !(0.0..=2.0).contains(&v) {
            return Err((key, format!("{v} is not a distance limit in [0, 2]")));
        }
    }
    if !(frame_rate.is_finite() && frame_rate > 0.0) {
        return Err(("frame_rate", format!("{frame_rate} is not a positive rate")));
    }
    if let Some(g) = &p.appearance {
        unit("proximity_thresh", g.proximity_thresh)?;
        unit("appearance_thresh", g.appearance_thresh)?;
    }
    Ok(())
}

/// ByteTrack's `buffer_size = int(frame_rate / 30 * track_buffer)`: frames a lost track is kept.
pub fn buffer_size(frame_rate: f64, track_buffer: u32) -> u32 {
    (frame_rate / 30.0 * track_buffer as f64).max(0.0) as u32
}
