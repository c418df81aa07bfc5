//! Playback of the frame source: decoded frames from the source's worker thread, the play clock,
//! the texture of the frame on screen, and the `--measure-fps` run.

use std::time::{Duration, Instant};

use super::work::Message;
use super::{App, Level};
use crate::source::{Decoded, FrameSource, SourceWorker};

impl App {
    /// Show this source from its first frame (decoding on its own worker thread).
    pub(super) fn set_source(&mut self, source: Box<dyn FrameSource>) {
        let ctx = self.ctx.clone();
        self.work.playback.source_template = source.try_clone();
        match SourceWorker::spawn(source, move || ctx.request_repaint()) {
            Ok(worker) => {
                self.work.playback.frame_count = worker.frame_count().unwrap_or(0);
                self.work.playback.source_label = worker.describe().to_owned();
                self.work.playback.source = Some(worker);
                self.work.playback.current = 0;
                self.work.playback.shown = None;
                self.work.playback.texture_key = None;
                self.work.playback.shown_seq = None;
                self.work.playback.requested = None;
                self.work.playback.failed_frames.clear();
                self.work.view.fit_pending = true;
            }
            Err(e) => self.message(Level::Error, crate::error_chain::ErrorChain(&e).to_string()),
        }
    }

    /// Take the frames the source's worker decoded (or could not decode).
    pub(super) fn poll_source(&mut self) {
        let Some(source) = &self.work.playback.source else {
            return;
        };
        for reply in source.poll() {
            match reply {
                Decoded::Frame(f) => {
                    if self.work.playback.requested == Some(f.index) {
                        self.work.playback.requested = None;
                    }
                    if f.index == self.work.playback.current {
                        self.work.playback.shown = Some(f);
                    }
                }
                Decoded::Failed { index, reason } => {
                    if self.work.playback.requested == Some(index) {
                        self.work.playback.requested = None;
                    }
                    if self.work.playback.failed_frames.insert(index) {
                        self.work.messages.push(Message {
                            level: Level::Warning,
                            text: format!("frame {index} skipped: {reason}"),
                        });
                    }
                    if index == self.work.playback.current
                        && self.work.playback.frame_count > self.work.playback.failed_frames.len()
                    {
                        // Skip the bad frame in the direction of play.
                        self.work.playback.current = (index + 1) % self.work.playback.frame_count;
                    }
                }
            }
        }
    }

    pub(super) fn advance_playback(&mut self, now: Instant) {
        if !self.work.playback.playing || self.work.playback.frame_count == 0 {
            return;
        }
        let period = Duration::from_secs_f64(1.0 / self.state.playback_fps.clamp(0.5, 240.0));
        let due = *self.work.playback.play_next_at.get_or_insert(now);
        // Advance only once the frame shown is the frame asked for (never queue decodes).
        let ready = self
            .work
            .playback
            .shown
            .as_ref()
            .is_some_and(|f| f.index == self.work.playback.current);
        if now >= due && ready {
            self.work.playback.current =
                (self.work.playback.current + 1) % self.work.playback.frame_count;
            self.work.playback.frames_played += 1;
            if let Some(m) = self.work.measure.as_mut() {
                m.frames_advanced += 1;
            }
            let next = due + period;
            self.work.playback.play_next_at = Some(if next < now { now + period } else { next });
        }
        self.ctx
            .request_repaint_after(period.min(Duration::from_millis(5)));
    }

    pub(super) fn request_current(&mut self) {
        let Some(source) = &self.work.playback.source else {
            return;
        };
        let shown = self.work.playback.shown.as_ref().map(|f| f.index);
        if shown != Some(self.work.playback.current)
            && self.work.playback.requested != Some(self.work.playback.current)
        {
            source.request(self.work.playback.current);
            self.work.playback.requested = Some(self.work.playback.current);
        }
    }

    pub(super) fn upload_texture(&mut self) {
        let Some(frame) = &self.work.playback.shown else {
            return;
        };
        let key = (frame.index, self.work.playback.shown_seq);
        if self.work.playback.texture_key == Some(key) {
            return;
        }
        let size = [frame.width_px as usize, frame.height_px as usize];
        let image = egui::ColorImage::from_rgba_unmultiplied(size, &frame.rgba);
        let options = egui::TextureOptions::NEAREST;
        match &mut self.work.playback.texture {
            Some(t) => t.set(image, options),
            None => {
                self.work.playback.texture = Some(self.ctx.load_texture("frame", image, options));
            }
        }
        if self.work.view.image_size != [frame.width_px, frame.height_px] {
            self.work.view.image_size = [frame.width_px, frame.height_px];
            self.work.view.fit_pending = true;
        }
        self.work.playback.texture_key = Some(key);
    }

    pub(super) fn finish_measure(&mut self, now: Instant) {
        let Some(m) = &mut self.work.measure else {
            return;
        };
        m.frames_drawn += 1;
        // Measuring: draw as fast as the machine allows.
        self.ctx.request_repaint();
        let started = *m.started.get_or_insert(now);
        let elapsed = now.duration_since(started).as_secs_f64();
        if elapsed >= m.seconds {
            if let Some(run) = &self.work.live {
                let (mean, p95) = run.latency.mean_p95_ms().unwrap_or_default();
                let (own, own_p95) = run.overlay.mean_p95_ms().unwrap_or_default();
                eprintln!(
                    "live over {elapsed:.1} s: {} frames shown ({:.1} /s), decode to overlay {mean:.2} ms mean, {p95:.2} ms p95 (the app's part, frame taken to overlay built: {own:.2} ms mean, {own_p95:.2} ms p95), {} dropped at the source, {} before the UI",
                    run.shown,
                    run.shown as f64 / elapsed,
                    run.live
                        .stats
                        .dropped
                        .load(std::sync::atomic::Ordering::Relaxed),
                    run.ui_dropped()
                );
            }
            eprintln!(
                "measured over {elapsed:.1} s: {:.1} UI frames/s, {:.1} sequence frames/s ({} advanced, {} skipped frames)",
                m.frames_drawn as f64 / elapsed,
                m.frames_advanced as f64 / elapsed,
                m.frames_advanced,
                self.work.playback.failed_frames.len()
            );
            self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            self.work.measure = None;
        }
    }
}
