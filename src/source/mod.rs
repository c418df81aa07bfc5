//! Frame sources behind one trait, and the worker thread that decodes frames off the UI thread.
//!
//! This issue brings still images (one file, a folder, a glob); live cameras and video files slot
//! in as further [`FrameSource`] implementations.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};
use std::thread;

pub mod video;

use anyhow::{Context as _, Result, bail};

/// A decoded frame: RGBA8, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Position in the source.
    pub index: usize,
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// `width_px × height_px × 4` bytes.
    pub rgba: Vec<u8>,
}

impl Frame {
    /// From a decoded image.
    pub fn from_image(index: usize, image: &image::DynamicImage) -> Self {
        let rgba = image.to_rgba8();
        Self {
            index,
            width_px: rgba.width(),
            height_px: rgba.height(),
            rgba: rgba.into_raw(),
        }
    }
}

/// Something that yields frames by index.
pub trait FrameSource: Send {
    /// How many frames (`None`: live, unbounded).
    fn frame_count(&self) -> Option<usize>;
    /// A short description for the UI ("12 images in assets/demo").
    fn describe(&self) -> String;
    /// Where frame `index` comes from (a file path, a device), for sessions.
    fn locator(&self, index: usize) -> Option<String>;
    /// Decode frame `index`.
    ///
    /// # Errors
    /// An unreadable or corrupt frame, naming it.
    fn read(&mut self, index: usize) -> Result<Frame>;

    /// A second, independent reader of the same frames (for the detector thread), where the
    /// source can have one; live sources cannot.
    fn try_clone(&self) -> Option<Box<dyn FrameSource>> {
        None
    }
}

/// Image files played as a sequence, in the order given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageFiles {
    paths: Vec<PathBuf>,
    label: String,
}

const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "bmp", "tif", "tiff", "webp"];

fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

impl ImageFiles {
    /// From explicit paths (as dropped or picked).
    ///
    /// # Errors
    /// No paths.
    pub fn from_paths(paths: Vec<PathBuf>) -> Result<Self> {
        if paths.is_empty() {
            bail!("no image files given");
        }
        let label = if paths.len() == 1 {
            paths
                .first()
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        } else {
            format!("{} images", paths.len())
        };
        Ok(Self { paths, label })
    }

    /// A file, a folder (its images in name order) or a glob pattern.
    ///
    /// # Errors
    /// Nothing matches, or the folder cannot be read.
    pub fn open(spec: &str) -> Result<Self> {
        let path = Path::new(spec);
        if path.is_dir() {
            let mut paths: Vec<PathBuf> = std::fs::read_dir(path)
                .with_context(|| format!("reading folder {spec}"))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && is_image(p))
                .collect();
            paths.sort();
            if paths.is_empty() {
                bail!(
                    "folder {spec} holds no images ({})",
                    IMAGE_EXTENSIONS.join(", ")
                );
            }
            let label = format!("{} images in {spec}", paths.len());
            return Ok(Self { paths, label });
        }
        if path.is_file() {
            return Self::from_paths(vec![path.to_path_buf()]);
        }
        let mut paths: Vec<PathBuf> = glob::glob(spec)
            .with_context(|| format!("{spec} is neither a file, a folder nor a valid glob"))?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect();
        paths.sort();
        if paths.is_empty() {
            bail!("nothing matches {spec}");
        }
        let label = format!("{} images matching {spec}", paths.len());
        Ok(Self { paths, label })
    }

    /// The files.
    pub fn paths(&self) -> &[PathBuf] {
        &self.paths
    }
}

impl FrameSource for ImageFiles {
    fn try_clone(&self) -> Option<Box<dyn FrameSource>> {
        Some(Box::new(self.clone()))
    }

    fn frame_count(&self) -> Option<usize> {
        Some(self.paths.len())
    }

    fn describe(&self) -> String {
        self.label.clone()
    }

    fn locator(&self, index: usize) -> Option<String> {
        self.paths.get(index).map(|p| p.display().to_string())
    }

    fn read(&mut self, index: usize) -> Result<Frame> {
        let path = self
            .paths
            .get(index)
            .with_context(|| format!("no frame {index}"))?;
        let image =
            image::open(path).with_context(|| format!("cannot decode {}", path.display()))?;
        Ok(Frame::from_image(index, &image))
    }
}

/// What the worker sends back.
#[derive(Debug)]
pub enum Decoded {
    /// A frame.
    Frame(Arc<Frame>),
    /// A frame that could not be read (it is skipped and counted).
    Failed {
        /// Which.
        index: usize,
        /// Why.
        reason: String,
    },
}

/// A decoder thread over one source: ask for frames by index, receive them later. A small cache
/// keeps recently decoded frames so playback of short sequences decodes each frame once.
pub struct SourceWorker {
    requests: Sender<usize>,
    replies: Receiver<Decoded>,
    len: Option<usize>,
    describe: String,
    locators: Vec<String>,
}

const CACHE_FRAMES: usize = 48;

impl SourceWorker {
    /// Start a worker (a named thread) that owns `source`. `wake` is called after each reply
    /// (the UI asks for a repaint there).
    ///
    /// # Errors
    /// The thread cannot be spawned.
    pub fn spawn(
        mut source: Box<dyn FrameSource>,
        wake: impl Fn() + Send + 'static,
    ) -> Result<Self> {
        let (requests, request_rx) = mpsc::channel::<usize>();
        let (reply_tx, replies) = mpsc::channel();
        let len = source.frame_count();
        let describe = source.describe();
        let locators = (0..len.unwrap_or(0))
            .filter_map(|i| source.locator(i))
            .collect();
        thread::Builder::new()
            .name("deskrange-decode".to_owned())
            .spawn(move || {
                let mut cache: VecDeque<Arc<Frame>> = VecDeque::new();
                while let Ok(mut index) = request_rx.recv() {
                    // Only the newest request matters: drop the ones the UI has moved past.
                    while let Ok(newer) = request_rx.try_recv() {
                        index = newer;
                    }
                    let reply = if let Some(f) = cache.iter().find(|f| f.index == index) {
                        Decoded::Frame(Arc::clone(f))
                    } else {
                        match source.read(index) {
                            Ok(frame) => {
                                let frame = Arc::new(frame);
                                cache.push_back(Arc::clone(&frame));
                                if cache.len() > CACHE_FRAMES {
                                    cache.pop_front();
                                }
                                Decoded::Frame(frame)
                            }
                            Err(e) => Decoded::Failed {
                                index,
                                reason: format!("{e:#}"),
                            },
                        }
                    };
                    if reply_tx.send(reply).is_err() {
                        break;
                    }
                    wake();
                }
            })
            .context("starting the decoder thread")?;
        Ok(Self {
            requests,
            replies,
            len,
            describe,
            locators,
        })
    }

    /// Ask for frame `index` (the newest request wins).
    pub fn request(&self, index: usize) {
        let _ = self.requests.send(index);
    }

    /// Replies that have arrived, without waiting.
    pub fn poll(&self) -> Vec<Decoded> {
        self.replies.try_iter().collect()
    }

    /// Wait for the next reply (tests, benchmarks).
    pub fn wait(&self, timeout: std::time::Duration) -> Option<Decoded> {
        self.replies.recv_timeout(timeout).ok()
    }

    /// Frame count of the source.
    pub fn frame_count(&self) -> Option<usize> {
        self.len
    }

    /// The source's description.
    pub fn describe(&self) -> &str {
        &self.describe
    }

    /// Where each frame comes from.
    pub fn locators(&self) -> &[String] {
        &self.locators
    }
}
