//! The per-stream worker loop.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use axum::http::StatusCode;

use super::pipeline::{build_pipeline, build_tracker};
use super::{Job, Stream, now_unix};
use crate::pipeline::Pipeline;
use crate::server::App;
use crate::server::error::{ApiError, ErrorCode};
use crate::server::events::message::{FrameReport, LatencyMs, StopReason};
use crate::server::events::{At, Event, EventState};

/// The per-stream worker: frames in order, each on a pooled worker; then the stream's end.
pub(super) async fn run_worker(
    app: Arc<App>,
    stream: Arc<Stream>,
    pipeline: Pipeline,
    mut conv: EventState,
) {
    let id = stream.id().to_string();
    let mut pipeline = Some(pipeline);
    // The rate the tracker was built for; a server-side source reports its own when it opens,
    // before its first frame, and the tracker is rebuilt for it.
    let mut tracker_rate = stream.spec.declared_frame_rate();
    while let Some(job) = stream.pop().await {
        let rate = stream.frame_rate();
        if rate != tracker_rate
            && let Some(p) = pipeline.as_mut()
        {
            match build_tracker(&stream.spec, conv.class_names(), rate) {
                Ok(tracker) => p.replace_tracker(tracker),
                // Built before with the same definition: cannot fail; keep the old tracker if so.
                Err(e) => tracing::warn!(stream = %id, "tracker for {rate:?} fps: {}", e.message),
            }
            tracker_rate = rate;
        }
        app.metrics
            .queue_depth
            .with_label_values(&[&id])
            .set(stream.queue_len() as i64);
        let Ok(permit) = app.pool.clone().acquire_owned().await else {
            break;
        };
        // Receipt to worker start, less the decode (which happens before the frame is queued).
        let queued = job.received.elapsed().saturating_sub(job.decode);
        app.metrics.workers_busy.inc();
        let Job {
            frame,
            frame_id,
            received,
            decode,
            done,
        } = job;
        let frame = Arc::new(frame);
        let p = pipeline.take();
        let f2 = frame.clone();
        let joined = tokio::task::spawn_blocking(move || {
            let mut p = p?;
            let r = p.process(&f2);
            Some((p, r))
        })
        .await;
        app.metrics.workers_busy.dec();
        drop(permit);
        let outcome = match joined {
            Ok(Some((p, Ok(result)))) => {
                pipeline = Some(p);
                let t0 = Instant::now();
                let at = At {
                    frame_id,
                    timestamp: frame.timestamp,
                };
                let conv_out = conv.convert(&result.output, at);
                let active_tracks = conv_out.active_tracks();
                if let Some(p) = &stream.persisted {
                    p.reserve_track_id(conv.max_track_id());
                }
                *stream.target_present.lock().expect("target lock") = Some(active_tracks > 0);
                for event in &conv_out.transitions {
                    app.publish(&stream, event);
                }
                let now = Instant::now();
                let fps = stream.fps_tick(now);
                // The size the detector used; a detector that does not resize (replay) sees the
                // frame as it is.
                let (iw, ih) = result
                    .input_size
                    .map_or((frame.width(), frame.height()), |s| (s.width, s.height));
                let m = &app.metrics;
                if let Some(g) = result.gflops {
                    m.detector_gflops.with_label_values(&[&id]).inc_by(g);
                    if let Some(saved) =
                        crate::soar::gflops_saved(&stream.spec.config.soar, g, (iw, ih))
                    {
                        m.detector_gflops_saved
                            .with_label_values(&[&id])
                            .inc_by(saved);
                    }
                }
                m.detector_input_pixels
                    .with_label_values(&[&id, "width"])
                    .set(i64::from(iw));
                m.detector_input_pixels
                    .with_label_values(&[&id, "height"])
                    .set(i64::from(ih));
                m.active_tracks
                    .with_label_values(&[&id])
                    .set(active_tracks as i64);
                m.stream_fps.with_label_values(&[&id]).set(fps);
                let total = received.elapsed();
                let ms = |d: Duration| (d.as_secs_f64() * 1e6).round() / 1000.0;
                let report = FrameReport {
                    frame_id,
                    timestamp: frame.timestamp,
                    server_time: (now_unix() * 1000.0).round() / 1000.0,
                    width: frame.width(),
                    height: frame.height(),
                    tracks: conv_out.tracks,
                    detections: result.detections,
                    input_size: [iw, ih],
                    latency_ms: LatencyMs {
                        queue: ms(queued),
                        decode: ms(decode),
                        resize: ms(result.resize_time),
                        session_wait: ms(result.session_wait),
                        detect: ms(result.detect_time),
                        track: ms(result.track_time),
                        total: ms(total),
                    },
                    fps: (fps * 100.0).round() / 100.0,
                };
                let msg = app.publish(&stream, &Event::Frame(Box::new(report)));
                let events_time = t0.elapsed();
                for (stage, d) in [
                    ("queue", queued),
                    ("decode", decode),
                    ("resize", result.resize_time),
                    ("session_wait", result.session_wait),
                    ("detect", result.detect_time),
                    ("track", result.track_time),
                    ("events", events_time),
                    ("total", received.elapsed()),
                ] {
                    m.stage_seconds
                        .with_label_values(&[stage])
                        .observe(d.as_secs_f64());
                }
                m.frames_processed.with_label_values(&[&id]).inc();
                stream.last_frame_id.store(frame_id, Ordering::SeqCst);
                *stream.latest.lock().expect("latest lock") = Some(frame);
                Ok(msg)
            }
            Ok(Some((p, Err(e)))) => {
                pipeline = Some(p);
                app.metrics.dropped(&id, "pipeline_error", 1);
                let err = ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    ErrorCode::PipelineError,
                    e.to_string(),
                );
                app.publish(
                    &stream,
                    &Event::Error {
                        frame_id,
                        error: err.clone(),
                    },
                );
                Err(err)
            }
            Ok(None) => {
                // No pipeline: an earlier rebuild failed and the stream is marked failed (frames
                // queued before that are answered, not retried).
                app.metrics.dropped(&id, "pipeline_error", 1);
                Err(stream.failed_error().unwrap_or_else(|| {
                    ApiError::new(
                        StatusCode::SERVICE_UNAVAILABLE,
                        ErrorCode::StreamFailed,
                        "the stream has no pipeline",
                    )
                }))
            }
            Err(_) => {
                // The detector or tracker panicked: this frame is lost (counted); the pipeline is
                // rebuilt from the stream's definition so the stream keeps working.
                app.metrics.dropped(&id, "pipeline_error", 1);
                let err = ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    ErrorCode::PipelinePanic,
                    "the pipeline failed on this frame and was restarted (tracks restart too)",
                );
                app.publish(
                    &stream,
                    &Event::Error {
                        frame_id,
                        error: err.clone(),
                    },
                );
                let at = At {
                    frame_id,
                    timestamp: frame.timestamp,
                };
                for event in conv.finish(StopReason::PipelineRestarted, at) {
                    app.publish(&stream, &event);
                }
                let (app2, spec2) = (app.clone(), stream.spec.clone());
                tracker_rate = stream.frame_rate();
                match tokio::task::spawn_blocking(move || {
                    build_pipeline(&spec2, &app2, tracker_rate)
                })
                .await
                {
                    Ok(Ok((p, names))) => {
                        pipeline = Some(p);
                        // Ids go on after the old tracker's, never repeating.
                        conv = EventState::new(names, conv.max_track_id());
                        *stream.failed.lock().expect("failed lock") = None;
                    }
                    _ => {
                        *stream.failed.lock().expect("failed lock") =
                            Some("the pipeline could not be rebuilt".into());
                    }
                }
                Err(err)
            }
        };
        done.send_replace(Some(outcome));
    }
    // Closed and drained: end what is reported, then tell subscribers to close.
    let reason = if app.phase() == crate::server::Phase::Running {
        StopReason::StreamDeleted
    } else {
        StopReason::Shutdown
    };
    let last = At {
        frame_id: stream.last_frame_id.load(Ordering::SeqCst),
        timestamp: stream
            .latest
            .lock()
            .expect("latest lock")
            .as_ref()
            .and_then(|f| f.timestamp),
    };
    for event in conv.finish(reason, last) {
        app.publish(&stream, &event);
    }
    app.publish(&stream, &Event::StreamEnd { reason });
    stream.busy.store(false, Ordering::SeqCst);
    stream.idle.notify_waiters();
    stream.ended.send_replace(true);
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use serde_json::json;

    use super::*;
    use crate::config::Config;
    use crate::core::{Frame, Pixels};
    use crate::server::streams::{self, Incoming, Outcome};
    use crate::track::test_trackers::PANICS_ON_2_AND_4;

    async fn send(app: &App, stream: &Stream, n: u64) -> Result<Outcome, ApiError> {
        let frame = Frame::new(0, 8, 8, Pixels::Gray8(vec![0; 64])).unwrap();
        let incoming = Incoming {
            frame_id: None,
            hash: n,
            frame,
            received: Instant::now(),
            decode: Duration::ZERO,
            keep_index: false,
        };
        let (_, mut done) = stream.accept(app, incoming, None)?;
        let outcome = done.wait_for(|o| o.is_some()).await.unwrap().clone();
        Ok(outcome.unwrap())
    }

    #[tokio::test]
    async fn a_panicked_pipeline_is_rebuilt_and_a_failed_rebuild_fails_the_stream_once() {
        let dets = tempfile::tempdir().unwrap();
        std::fs::write(dets.path().join("s.txt"), "").unwrap();
        let sets = [format!(
            "server.sources.allowed_roots=[{:?}]",
            dets.path().display().to_string()
        )];
        let app = App::new(Config::load(None, &sets).unwrap()).unwrap();
        let body = json!({
            "id": "s",
            "tracker": PANICS_ON_2_AND_4,
            "detector": format!("replay:{}", dets.path().display()),
        });
        let stream = streams::create(&app, &body, streams::Creation::default())
            .await
            .unwrap();
        for n in 0..2 {
            assert!(send(&app, &stream, n).await.unwrap().is_ok(), "frame {n}");
        }
        // Frame 2: the tracker panics; the frame is answered, the pipeline rebuilt.
        let err = send(&app, &stream, 2).await.unwrap().unwrap_err();
        assert_eq!(err.code, ErrorCode::PipelinePanic);
        assert!(stream.failed.lock().unwrap().is_none());
        assert!(send(&app, &stream, 3).await.unwrap().is_ok(), "rebuilt");
        // Frame 4 panics again, and now the rebuild fails (its detections are gone).
        drop(dets);
        let err = send(&app, &stream, 4).await.unwrap().unwrap_err();
        assert_eq!(err.code, ErrorCode::PipelinePanic);
        assert!(stream.failed.lock().unwrap().is_some());
        // From then on ingest refuses frames with one clear error instead of queueing them.
        for n in 5..7 {
            let err = send(&app, &stream, n).await.unwrap_err();
            assert_eq!(
                (err.status.as_u16(), err.code),
                (503, ErrorCode::StreamFailed)
            );
        }
        assert_eq!(stream.describe(&app)["state"], "failed");
    }
}
