//! The one frame pipeline: a frame in, then the detector → false-hit filter → tracker
//! ([`crate::detect::Pipeline`]) → the solver → every sink (the results file, the robot outputs,
//! Rerun). `deskrange live`, `deskrange detect` and the app's live run all drive this one, so a new
//! detector or a new output is added in one place.
//!
//! A sink is anything that takes one frame's detections and results; the outputs deskrange has
//! are in [`crate::sinks`], one file each.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::detect::{Pipeline as DetectPipeline, PixelsRef};
use crate::formats::{FrameRecord, ResultRecord};
use crate::solver::Solver;
use crate::source::Frame;

/// Why a frame did not get through.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The detector failed on this frame (the tracker is left as it was; the frame is skipped).
    #[error("frame {frame}: the detector")]
    Detector {
        /// The frame's number.
        frame: u64,
        /// What the detector said.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A sink could not take the frame (a results file that cannot be written).
    #[error("{sink}")]
    Sink {
        /// The sink's name.
        sink: String,
        /// What went wrong.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// One frame going in.
#[derive(Debug)]
pub struct FrameIn<'a> {
    /// Frame number (the source's sequence number).
    pub frame: u64,
    /// Frame time, seconds on the source's clock.
    pub time_s: Option<f64>,
    /// The pixels the detector reads.
    pub pixels: PixelsRef<'a>,
    /// The same frame for the sinks that show it (Rerun), when they should.
    pub image: Option<Arc<Frame>>,
    /// When the frame was decoded: the latency is counted from here to the last sink.
    pub decoded_at: Option<Instant>,
}

/// One frame coming out.
#[derive(Debug, Clone)]
pub struct FrameOut {
    /// The kept, tracked boxes as a detections record.
    pub record: FrameRecord,
    /// One result per box (same order); empty without a solver.
    pub results: Vec<ResultRecord>,
    /// Time in the detector.
    pub detect_time: Duration,
    /// From decode to the last sink, when the decode time was given.
    pub latency: Option<Duration>,
    /// When the frame was taken, seconds since the Unix epoch (UTC): for a live frame, the wall
    /// clock at its decode; `None` offline (the sinks then read `record.time_s`).
    pub capture_time_unix_s: Option<f64>,
}

/// Latencies in 0.1 ms bins up to 2 s (and one bin beyond): percentiles in constant memory,
/// however long a live run goes.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    bins: Vec<u64>,
    count: u64,
}

/// The histogram's bin width, seconds.
const LATENCY_BIN_S: f64 = 1e-4;
/// Its bins (the last holds everything from 2 s on).
const LATENCY_BINS: usize = 20_001;

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            bins: vec![0; LATENCY_BINS],
            count: 0,
        }
    }
}

impl LatencyHistogram {
    /// Count one latency.
    pub fn add(&mut self, d: Duration) {
        let i = ((d.as_secs_f64() / LATENCY_BIN_S) as usize).min(LATENCY_BINS - 1);
        if let Some(b) = self.bins.get_mut(i) {
            *b += 1;
            self.count += 1;
        }
    }

    /// How many were counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0–1), to the bin's upper edge (0.1 ms); `None` when empty.
    pub fn quantile(&self, q: f64) -> Option<Duration> {
        if self.count == 0 || !(0.0..=1.0).contains(&q) {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, b) in self.bins.iter().enumerate() {
            seen += b;
            if seen >= rank {
                return Some(Duration::from_secs_f64((i + 1) as f64 * LATENCY_BIN_S));
            }
        }
        None
    }
}

/// The wall-clock time (UTC, seconds since the Unix epoch) of an `Instant` in the past: now's
/// clock minus its age. `None` when the clock reads before the epoch.
pub fn unix_s_of(t: Instant) -> Option<f64> {
    let since_epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?;
    Some(since_epoch.checked_sub(t.elapsed())?.as_secs_f64())
}

/// An output of the pipeline: takes every frame, then is finished once.
pub trait Sink: Send {
    /// A short name for messages (`results file`, `robots`, `rerun`).
    fn name(&self) -> String;
    /// Take one frame (`image`: the frame's pixels, when the caller passes them).
    ///
    /// # Errors
    /// The sink cannot take it; the pipeline stops on this error.
    fn frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>>;
    /// Flush and close; a line for the run's summary, if the sink has one.
    ///
    /// # Errors
    /// The sink could not finish (a recording that cannot be closed).
    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>>;
}

/// Detector, filter and tracker, the solver (when calibrated) and the sinks, in a row.
pub struct FramePipeline {
    detect: DetectPipeline,
    solver: Option<Solver>,
    sinks: Sinks,
    frames: u64,
    detect_total: Duration,
    latency_total: Duration,
}

impl std::fmt::Debug for FramePipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FramePipeline")
            .field("detect", &self.detect)
            .field("solving", &self.solver.is_some())
            .field("sinks", &self.sinks.names())
            .finish_non_exhaustive()
    }
}

impl FramePipeline {
    /// Put the stages together; `solver` is `None` where there is no profile (boxes only).
    pub fn new(detect: DetectPipeline, solver: Option<Solver>) -> Self {
        Self {
            detect,
            solver,
            sinks: Sinks::default(),
            frames: 0,
            detect_total: Duration::ZERO,
            latency_total: Duration::ZERO,
        }
    }

    /// Add an output.
    pub fn add_sink(&mut self, sink: Box<dyn Sink>) {
        self.sinks.push(sink);
    }

    /// The detector's description.
    pub fn describe(&self) -> String {
        self.detect.describe()
    }

    /// The solver, when there is one.
    pub fn solver(&self) -> Option<&Solver> {
        self.solver.as_ref()
    }

    /// Replace the solver (a new profile): tracks' desk references start afresh.
    pub fn set_solver(&mut self, solver: Option<Solver>) {
        self.solver = solver;
    }

    /// Frames through so far, and the mean time in the detector and from decode to the last sink.
    pub fn totals(&self) -> (u64, Option<Duration>, Option<Duration>) {
        let n = u32::try_from(self.frames).unwrap_or(u32::MAX);
        if n == 0 {
            return (0, None, None);
        }
        (
            self.frames,
            Some(self.detect_total / n),
            Some(self.latency_total / n),
        )
    }

    /// Detect, filter, track, solve one frame and hand it to every sink.
    ///
    /// # Errors
    /// [`PipelineError::Detector`] for a frame the detector failed on (skip it and go on);
    /// [`PipelineError::Sink`] when an output cannot take the frame.
    pub fn process(&mut self, input: &FrameIn<'_>) -> Result<FrameOut, PipelineError> {
        let found = self
            .detect
            .process(input.frame, &input.pixels)
            .map_err(|e| PipelineError::Detector {
                frame: input.frame,
                source: e.into(),
            })?;
        let record = found.record(input.time_s);
        self.finish_frame(
            record,
            found.detect_time,
            input.image.as_ref(),
            input.decoded_at,
        )
    }

    /// Solve a frame whose boxes came from elsewhere (a detections file) and hand it on.
    ///
    /// # Errors
    /// [`PipelineError::Sink`] when an output cannot take the frame.
    pub fn process_record(
        &mut self,
        record: FrameRecord,
        image: Option<&Arc<Frame>>,
    ) -> Result<FrameOut, PipelineError> {
        self.finish_frame(record, Duration::ZERO, image, None)
    }

    fn finish_frame(
        &mut self,
        mut record: FrameRecord,
        detect_time: Duration,
        image: Option<&Arc<Frame>>,
        decoded_at: Option<Instant>,
    ) -> Result<FrameOut, PipelineError> {
        // The capture time: the record's own (a replayed file), else when the frame was decoded.
        let capture_time_unix_s = record
            .capture_time_unix_s
            .or_else(|| decoded_at.and_then(unix_s_of));
        record.capture_time_unix_s = capture_time_unix_s;
        let results = match self.solver.as_mut() {
            Some(solver) => crate::formats::solve_record(solver, &record),
            None => Vec::new(),
        };
        let mut out = FrameOut {
            record,
            results,
            detect_time,
            latency: None,
            capture_time_unix_s,
        };
        self.sinks.frame(&out, image)?;
        out.latency = decoded_at.map(|t| t.elapsed());
        self.frames += 1;
        self.detect_total += detect_time;
        self.latency_total += out.latency.unwrap_or_default();
        Ok(out)
    }

    /// Finish every sink (all of them, even after one failed); their summary lines.
    ///
    /// # Errors
    /// The first sink that could not finish.
    pub fn finish(&mut self) -> Result<Vec<String>, PipelineError> {
        self.sinks.finish()
    }
}

/// The outputs of a run, fed and finished together (the pipeline's, and those of `solve` and
/// `detect`, whose frames come from elsewhere).
#[derive(Default)]
pub struct Sinks(Vec<Box<dyn Sink>>);

impl Sinks {
    /// Add an output.
    pub fn push(&mut self, sink: Box<dyn Sink>) {
        self.0.push(sink);
    }

    /// No output at all.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Their names.
    pub fn names(&self) -> Vec<String> {
        self.0.iter().map(|s| s.name()).collect()
    }

    /// Hand one frame to every output.
    ///
    /// # Errors
    /// [`PipelineError::Sink`] for the first output that cannot take it.
    pub fn frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), PipelineError> {
        for sink in &mut self.0 {
            sink.frame(out, image)
                .map_err(|source| PipelineError::Sink {
                    sink: sink.name(),
                    source,
                })?;
        }
        Ok(())
    }

    /// Finish every output (all of them, even after one failed); their summary lines.
    ///
    /// # Errors
    /// The first output that could not finish.
    pub fn finish(&mut self) -> Result<Vec<String>, PipelineError> {
        let mut lines = Vec::new();
        let mut first_error = None;
        for sink in &mut self.0 {
            match sink.finish() {
                Ok(line) => lines.extend(line),
                Err(source) => {
                    first_error.get_or_insert(PipelineError::Sink {
                        sink: sink.name(),
                        source,
                    });
                }
            }
        }
        match first_error {
            Some(e) => Err(e),
            None => Ok(lines),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_quantiles_come_from_the_histogram() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile(0.5), None);
        // 1..=100 ms, one each: the median 50 ms, p95 95 ms (bins' upper edges, 0.1 ms).
        for ms in 1..=100u64 {
            h.add(Duration::from_micros(ms * 1000 - 50));
        }
        assert_eq!(h.count(), 100);
        let q = |h: &LatencyHistogram, p: f64| h.quantile(p).unwrap().as_secs_f64() * 1e3;
        assert!((q(&h, 0.5) - 50.0).abs() < 0.11, "{}", q(&h, 0.5));
        assert!((q(&h, 0.95) - 95.0).abs() < 0.11, "{}", q(&h, 0.95));
        // Beyond 2 s: counted in the last bin, not lost.
        h.add(Duration::from_secs(7));
        assert_eq!(h.count(), 101);
        assert!(q(&h, 1.0) >= 2000.0);
        assert_eq!(h.quantile(1.5), None);
    }
}
