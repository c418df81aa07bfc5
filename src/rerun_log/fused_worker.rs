//! `fuse --rerun`'s logging on its own thread: the fuser hands each cell frame, fused frame,
//! camera and image over and goes on, so Rerun's per-entity work (Arrow batches, the ellipsoids'
//! eigen-decompositions, image blobs) is never in the time from a cell's message to the fused one
//! published. Nothing is dropped: the hand-over queue holds [`QUEUE`] items and a full one waits
//! (a viewer that far behind is a recording, and a recording keeps everything).

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use super::RerunError;
use super::fused::FusedLogger;
use crate::fuse::cameras::{CellCamera, CellImage};
use crate::fuse::{CellFrame, FusedFrame};

/// Items waiting for the logger before a hand-over waits.
pub const QUEUE: usize = 256;

/// One thing to log.
#[derive(Debug)]
pub enum FusedItem {
    /// A cell's frame, as it came ([`FusedLogger::log_cell`]).
    Cell(CellFrame),
    /// A fused frame ([`FusedLogger::log_fused`]).
    Fused(FusedFrame),
    /// A cell's camera ([`FusedLogger::log_camera`]).
    Camera(CellCamera),
    /// A cell's frame image at a stamp on the shared clock ([`FusedLogger::log_image`]).
    Image(CellImage, f64),
}

/// A [`FusedLogger`] on its own thread.
#[derive(Debug)]
pub struct FusedLogWorker {
    tx: Option<SyncSender<FusedItem>>,
    thread: Option<JoinHandle<Result<u64, RerunError>>>,
}

impl FusedLogWorker {
    /// Move `logger` onto a thread of its own.
    ///
    /// # Errors
    /// The thread could not be started.
    pub fn spawn(logger: FusedLogger) -> Result<Self, RerunError> {
        let (tx, rx) = sync_channel(QUEUE);
        let thread = std::thread::Builder::new()
            .name("fuse-rerun".into())
            .spawn(move || log_all(logger, &rx))
            .map_err(RerunError::Thread)?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    /// Hand `item` over (waits only while [`QUEUE`] items are waiting).
    ///
    /// # Errors
    /// The logger stopped on an error: that error (the worker is finished).
    pub fn log(&mut self, item: FusedItem) -> Result<(), RerunError> {
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(item).is_ok());
        if sent {
            return Ok(());
        }
        self.tx = None;
        match self.join() {
            Err(e) => Err(e),
            Ok(_) => Err(RerunError::Stopped),
        }
    }

    /// Log what is waiting, flush and close; how many items were logged.
    ///
    /// # Errors
    /// The first error the logger met, or the destination could not be flushed.
    pub fn finish(mut self) -> Result<u64, RerunError> {
        self.tx = None;
        self.join()
    }

    fn join(&mut self) -> Result<u64, RerunError> {
        match self.thread.take() {
            Some(t) => t.join().unwrap_or(Err(RerunError::Panicked)),
            None => Err(RerunError::Stopped),
        }
    }
}

impl Drop for FusedLogWorker {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The worker's loop: every item in order until the sender is gone, then the flush.
fn log_all(mut logger: FusedLogger, rx: &Receiver<FusedItem>) -> Result<u64, RerunError> {
    let mut logged = 0u64;
    while let Ok(item) = rx.recv() {
        match item {
            FusedItem::Cell(f) => logger.log_cell(&f)?,
            FusedItem::Fused(f) => logger.log_fused(&f)?,
            FusedItem::Camera(c) => logger.log_camera(&c)?,
            FusedItem::Image(image, stamp_s) => logger.log_image(&image, stamp_s)?,
        }
        logged += 1;
    }
    logger.finish()?;
    Ok(logged)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuse::{FusedObject, Gaussian};
    use crate::rerun_log::RerunTarget;

    fn fused(frame: u64) -> FusedFrame {
        FusedFrame {
            frame,
            stamp_s: 100.0 + frame as f64 / 30.0,
            cells: vec!["a".into(), "b".into()],
            objects: vec![FusedObject {
                track_id: 1 + frame % 3,
                label: "cup".into(),
                position: Gaussian {
                    mean_m: [0.5, 0.1, 0.0],
                    covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
                },
                cells: vec!["a".into(), "b".into()],
            }],
        }
    }

    #[test]
    fn every_item_handed_over_is_logged_and_saved() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fused.rrd");
        let target = RerunTarget::Save(path.clone());
        let logger = FusedLogger::start(&target, false, &["a".into(), "b".into()]).unwrap();
        let mut worker = FusedLogWorker::spawn(logger).unwrap();
        // Far more than the queue holds: the hand-over waits, nothing is dropped.
        let n = 3 * QUEUE as u64;
        for i in 0..n {
            worker.log(FusedItem::Fused(fused(i))).unwrap();
        }
        assert_eq!(worker.finish().unwrap(), n);
        let rrd = std::fs::read(&path).unwrap();
        assert!(rrd.len() > 1000, "{} bytes", rrd.len());
    }
}
