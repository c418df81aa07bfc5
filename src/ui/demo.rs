//! The embedded demo: 12 frames made by `deskrange synth`, their detections and a half-finished
//! profile (intrinsics only: the operator clicks the marker and types the rest).

use crate::source::{Frame, FrameSource};

/// The frames, PNG.
pub const FRAMES: [&[u8]; 12] = [
    include_bytes!("../../assets/demo/frame_0000.png"),
    include_bytes!("../../assets/demo/frame_0001.png"),
    include_bytes!("../../assets/demo/frame_0002.png"),
    include_bytes!("../../assets/demo/frame_0003.png"),
    include_bytes!("../../assets/demo/frame_0004.png"),
    include_bytes!("../../assets/demo/frame_0005.png"),
    include_bytes!("../../assets/demo/frame_0006.png"),
    include_bytes!("../../assets/demo/frame_0007.png"),
    include_bytes!("../../assets/demo/frame_0008.png"),
    include_bytes!("../../assets/demo/frame_0009.png"),
    include_bytes!("../../assets/demo/frame_0010.png"),
    include_bytes!("../../assets/demo/frame_0011.png"),
];
/// The empty workspace (for the background-model detector), PNG.
pub const BACKGROUND: &[u8] = include_bytes!("../../assets/demo/background/empty.png");
/// The detections.
pub const DETECTIONS: &str = include_str!("../../assets/demo/detections.jsonl");
/// The profile the operator starts from.
pub const START_PROFILE: &str = include_str!("../../assets/demo/profile-start.toml");

/// The embedded demo frames as a source.
#[derive(Debug, Clone, Copy, Default)]
pub struct DemoFrames;

impl FrameSource for DemoFrames {
    fn try_clone(&self) -> Option<Box<dyn FrameSource>> {
        Some(Box::new(Self))
    }

    fn frame_count(&self) -> Option<usize> {
        Some(FRAMES.len())
    }

    fn describe(&self) -> String {
        "the embedded demo (12 frames)".to_owned()
    }

    fn locator(&self, index: usize) -> Option<String> {
        (index < FRAMES.len()).then(|| format!("demo:frame_{index:04}.png"))
    }

    fn read(&mut self, index: usize) -> Result<Frame, crate::source::SourceError> {
        use crate::source::SourceError;
        let bytes = FRAMES.get(index).ok_or(SourceError::NoFrame {
            index,
            count: FRAMES.len(),
        })?;
        let image = image::load_from_memory(bytes).map_err(|source| SourceError::Decode {
            path: format!("demo:frame_{index:04}.png").into(),
            source,
        })?;
        Ok(Frame::from_image(index, &image))
    }
}
