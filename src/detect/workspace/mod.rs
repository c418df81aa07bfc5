//! The no-weights detector: a background model of the fixed workspace. The operator captures the
//! empty table once; pixels that differ from it (and are not just darker, as a shadow is) are
//! foreground; an opening removes speckle, and reconstruction gives back what it took of thin
//! structures attached to what it kept (an object's base rim); connected components above a
//! minimum area, fragments within the merge gap joined, become object boxes. Hands found by a hand
//! detector are cut out of the objects they hold and reported on their own.
//!
//! Here: the options, the detector and its steps in order; beside it `foreground` (the difference
//! and the shadow test), `morph` (opening, reconstruction, growing) and `components` (labelling,
//! merging, boxes).

mod components;
mod foreground;
mod morph;

use super::boxes::{BoxDetection, PixelsError, PixelsRef};
use super::{DetectError, Detector};
use components::{Component, merge_boxes};

/// Why a background was refused or a frame does not fit it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WorkspaceError {
    /// A background without pixels.
    #[error("the background image is empty")]
    EmptyBackground,
    /// A frame of another size than the background.
    #[error(
        "the frame is {} × {} but the background was captured at {} × {}: capture it again",
        frame_wh_px[0],
        frame_wh_px[1],
        background_wh_px[0],
        background_wh_px[1]
    )]
    SizeMismatch {
        /// The frame's width and height, pixels.
        frame_wh_px: [u32; 2],
        /// The background's width and height, pixels.
        background_wh_px: [u32; 2],
    },
    /// A malformed image.
    #[error(transparent)]
    Pixels(#[from] PixelsError),
}

/// Thresholds of the background model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkspaceOptions {
    /// A pixel is strong foreground when a channel differs from the background by more than this.
    pub diff_min: u8,
    /// Hysteresis: a pixel differing by more than this (and at most `diff_min`) is weak
    /// foreground, kept only where it joins strong foreground (0: no weak foreground).
    pub diff_low: u8,
    /// Shadows: a pixel darker than the background by a factor in [`shadow_ratio_min`, 1) with
    /// the same chromaticity (within `shadow_chroma_max`) is background.
    ///
    /// [`shadow_ratio_min`]: Self::shadow_ratio_min
    pub shadow_ratio_min: f64,
    /// Largest chromaticity difference (r/(r+g+b), g/(r+g+b)) of a shadow.
    pub shadow_chroma_max: f64,
    /// Opening radius, pixels (0: none).
    pub open_radius_px: usize,
    /// Closing radius, pixels (0: none): before the opening, gaps in the mask narrower than
    /// 2 × this + 1 are filled where their pixels differ from the background but were taken for
    /// shadow (a dilation, then an erosion of the same size; bare table stays out), so that an object
    /// whose pixels stand out only here and there (a grey object on a table of its chromaticity,
    /// the rest read as shadow) has a solid core for the opening to keep. It does not move an
    /// outer edge, so a shadow below an object stays out. Default 2; on the real-texture scenes
    /// (seeds 1–20) it took 2594 of 2670 whole objects to 2607 (docs/accuracy.md).
    pub close_radius_px: usize,
    /// Fragments closer than this (Chebyshev distance between their pixels) are one object,
    /// pixels (0: no merging).
    pub merge_gap_px: usize,
    /// A component needs at least this many strong pixels (hysteresis seeds).
    pub seed_min_px: usize,
    /// Colour change counted beside brightness change: the distance of a pixel's colour from
    /// the line through the background's (what a shadow or an exposure change keeps), times this,
    /// is compared with the thresholds too (0: per-channel difference only).
    pub chroma_gain: f64,
    /// Fragments (20 px or more) whose boxes, grown by this, overlap are one object, pixels (0:
    /// none; applied after `merge_gap_px`).
    pub merge_box_gap_px: usize,
    /// Fragments (20 px or more) whose box lies at least this fraction (of its area) inside
    /// another's box are one object, for the parts of one object that its table-coloured parts
    /// cut apart (0: none; applied with `merge_box_gap_px`). Off by default: at 0.5 it joined
    /// neighbours on the real-texture scenes (docs/accuracy.md).
    pub merge_inside_fraction: f64,
    /// The contact row: the lowest row of an object holding at least this fraction of its widest
    /// row's pixels (a shadow's or a reflection's thin tail below it is cut off the box; 0: the
    /// mask's lowest row).
    pub contact_row_fraction: f64,
    /// Exposure drift: the frame's brightness relative to the background (the median ratio over
    /// a sparse grid of pixels, most of which are table) is divided out of the difference, so that
    /// a camera's auto-exposure step does not push the bare table towards the thresholds (false:
    /// the background as captured). Off by default: on the real-texture scenes (± 2 % gain) it
    /// changed one object in 400 (docs/accuracy.md).
    pub exposure_compensation: bool,
    /// Opening by reconstruction: a pixel the opening removed comes back when it is 8-connected,
    /// through other removed pixels and within this many steps, to what the opening kept (the
    /// thin base rim of an object whose lower body is the table's shade; isolated speckle stays
    /// out), pixels (0: the opening as it is). Default 8; on the real-texture scenes it took
    /// seeds 1 / 2 / 3 from 124 / 127 / 126 whole objects to 130 / 132 / 132.
    pub reconstruct_px: usize,
    /// Contact search: below an object's box, within its columns and this many rows, a row holding
    /// strong pixels that no kept object holds (at least 3, and a twentieth of the box's width)
    /// moves the box's bottom down to it, as long as no row on the way is bare table (every row
    /// differs somewhere, if only as shadow; a shadow's own pixels are never strong) and outside
    /// other objects' boxes: the base rim below a lower body in the table's own shade, a fragment
    /// too small or too far to be merged, pixels (0: off). Default 8; on the real-texture scenes,
    /// after reconstruction, it took seed 1 from 130 to 132 whole objects (2 and 3 unchanged).
    pub contact_search_px: usize,
    /// Smallest component kept, pixels.
    pub min_area_px: usize,
    /// Label of the boxes.
    pub label: String,
}

impl Default for WorkspaceOptions {
    fn default() -> Self {
        Self {
            diff_min: 28,
            diff_low: 14,
            shadow_ratio_min: 0.4,
            shadow_chroma_max: 0.03,
            open_radius_px: 1,
            close_radius_px: 2,
            merge_gap_px: 6,
            seed_min_px: 20,
            chroma_gain: 0.0,
            merge_box_gap_px: 0,
            merge_inside_fraction: 0.0,
            contact_row_fraction: 0.0,
            exposure_compensation: false,
            reconstruct_px: 8,
            contact_search_px: 8,
            min_area_px: 120,
            label: "object".to_owned(),
        }
    }
}

impl WorkspaceOptions {
    /// The detector as it was before issue 17 (per-channel difference, one threshold, no
    /// merging): the baseline of `deskrange eval real-texture` and of the bench.
    pub fn legacy() -> Self {
        Self {
            diff_low: 0,
            merge_gap_px: 0,
            seed_min_px: 0,
            chroma_gain: 0.0,
            merge_box_gap_px: 0,
            merge_inside_fraction: 0.0,
            contact_row_fraction: 0.0,
            exposure_compensation: false,
            reconstruct_px: 0,
            contact_search_px: 0,
            close_radius_px: 0,
            ..Self::default()
        }
    }
}

/// The background model and its detector.
pub struct WorkspaceDetector {
    background: Vec<[u8; 3]>,
    /// Per background pixel: (r + g + b) and the two chromaticities, precomputed.
    background_chroma: Vec<(f32, f32, f32)>,
    width_px: u32,
    height_px: u32,
    options: WorkspaceOptions,
    hands: Option<Box<dyn Detector>>,
    // Scratch buffers reused over frames.
    mask: Vec<u8>,
    /// 1 where the difference is strong (a hysteresis seed).
    strong: Vec<u8>,
    /// The mask grown by half the merge gap (what fragments are connected through).
    grown: Vec<u8>,
    scratch: Vec<u8>,
    /// The mask before the opening (what reconstruction restores from).
    raw: Vec<u8>,
    /// 1 where the difference exceeds the weak threshold, shadow or not.
    differs: Vec<u8>,
    labels: Vec<u32>,
}

impl std::fmt::Debug for WorkspaceDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorkspaceDetector")
            .field("width_px", &self.width_px)
            .field("height_px", &self.height_px)
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl WorkspaceDetector {
    /// A detector for frames like `background` (the empty workspace).
    ///
    /// # Errors
    /// An empty or malformed background image.
    pub fn new(
        background: &PixelsRef<'_>,
        options: WorkspaceOptions,
    ) -> Result<Self, WorkspaceError> {
        background.check()?;
        if background.is_empty() {
            return Err(WorkspaceError::EmptyBackground);
        }
        let pixels: Vec<[u8; 3]> = (0..background.len()).map(|i| background.pixel(i)).collect();
        let background_chroma = pixels
            .iter()
            .map(|p| {
                let sum = p.iter().map(|&c| f32::from(c)).sum::<f32>().max(1.0);
                (sum, f32::from(p[0]) / sum, f32::from(p[1]) / sum)
            })
            .collect();
        let n = pixels.len();
        Ok(Self {
            background: pixels,
            background_chroma,
            width_px: background.width_px,
            height_px: background.height_px,
            options,
            hands: None,
            mask: vec![0; n],
            strong: vec![0; n],
            grown: vec![0; n],
            scratch: vec![0; n],
            raw: vec![0; n],
            differs: vec![0; n],
            labels: vec![0; n],
        })
    }

    /// Also run `hands` on each frame: its boxes are reported as they are and cut out of the
    /// foreground objects they overlap.
    #[must_use]
    pub fn with_hands(mut self, hands: Box<dyn Detector>) -> Self {
        self.hands = Some(hands);
        self
    }

    /// The thresholds.
    pub fn options(&self) -> &WorkspaceOptions {
        &self.options
    }

    /// The foreground mask of the last frame (1 = foreground, strong or weak), row-major.
    pub fn mask(&self) -> &[u8] {
        &self.mask
    }

    /// The strong foreground of the last frame (1 = differs by more than `diff_min`; the
    /// hysteresis seeds), row-major.
    pub fn strong_mask(&self) -> &[u8] {
        &self.strong
    }

    /// The fragments of the last frame's mask before merging (4-connected, 20 px or more), as
    /// pixel-centre boxes. Relabels the last frame: call it after [`Detector::detect`].
    pub fn fragments(&mut self) -> Vec<[f64; 4]> {
        self.components(false)
            .iter()
            .filter(|c| c.area_px >= 20)
            .map(Component::bbox)
            .collect()
    }
}

impl Detector for WorkspaceDetector {
    fn describe(&self) -> String {
        format!(
            "workspace background model ({} × {}{})",
            self.width_px,
            self.height_px,
            self.hands
                .as_ref()
                .map(|h| format!(", hands: {}", h.describe()))
                .unwrap_or_default()
        )
    }

    fn last_palms(&self) -> &[crate::detect::palm::Palm] {
        self.hands.as_ref().map_or(&[], |h| h.last_palms())
    }

    fn detect(
        &mut self,
        frame: u64,
        image: &PixelsRef<'_>,
    ) -> Result<Vec<BoxDetection>, DetectError> {
        image.check()?;
        if (image.width_px, image.height_px) != (self.width_px, self.height_px) {
            return Err(WorkspaceError::SizeMismatch {
                frame_wh_px: [image.width_px, image.height_px],
                background_wh_px: [self.width_px, self.height_px],
            }
            .into());
        }
        let hands = match self.hands.as_mut() {
            Some(h) => h.detect(frame, image)?,
            None => Vec::new(),
        };
        self.foreground(image);
        let reconstruct = self.options.reconstruct_px > 0 && self.options.open_radius_px > 0;
        if reconstruct {
            // What the difference found, before the closing: reconstruction gives back only
            // pixels that differ, never a gap the closing bridged.
            self.raw.copy_from_slice(&self.mask);
        }
        self.close();
        self.open();
        if reconstruct {
            self.reconstruct(self.options.reconstruct_px);
        }
        let merged = self.options.merge_gap_px > 0;
        if merged {
            self.grow(self.options.merge_gap_px.div_ceil(2));
        }
        let comps = self.components(merged);
        let comps = merge_boxes(
            comps,
            self.options.merge_box_gap_px,
            self.options.merge_inside_fraction,
        );
        let mut parts = Vec::new();
        for comp in comps {
            let mut part = Some(comp);
            for hand in &hands {
                let Some(p) = &part else { break };
                let b = p.bbox();
                let overlaps = b[0] < hand.bbox_xyxy_px[2]
                    && hand.bbox_xyxy_px[0] < b[2]
                    && b[1] < hand.bbox_xyxy_px[3]
                    && hand.bbox_xyxy_px[1] < b[3];
                if overlaps {
                    part = self.remainder(p, &hand.bbox_xyxy_px);
                }
            }
            let Some(mut part) = part else { continue };
            self.trim_to_contact(&mut part);
            if part.area_px < self.options.min_area_px || part.strong_px < self.options.seed_min_px
            {
                continue;
            }
            parts.push(part);
        }
        let bottoms: Vec<usize> = (0..parts.len())
            .map(|k| self.contact_below(k, &parts, &hands))
            .collect();
        let mut out = hands;
        for (mut part, bottom) in parts.into_iter().zip(bottoms) {
            part.max[1] = bottom;
            let box_area = (part.max[0] + 1 - part.min[0]) * (part.max[1] + 1 - part.min[1]);
            // The fill of the box, lowered where the object stands out only weakly (an object the
            // colour of the table is reported, with a low score, rather than invented or lost).
            let fill = (part.area_px as f64 / box_area.max(1) as f64).min(1.0);
            let strong = part.strong_px as f64 / part.area_px.max(1) as f64;
            out.push(BoxDetection {
                label: self.options.label.clone(),
                score: fill * strong.sqrt(),
                bbox_xyxy_px: part.bbox(),
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests;
