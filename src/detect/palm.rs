//! MediaPipe's palm detector (`palm_detection_full`, Apache-2.0, converted to ONNX by
//! `tools/convert-palm-detector.sh`): SSD anchors, box and keypoint decoding, weighted NMS,
//! palms expanded to hand boxes the way MediaPipe's hand tracking does.

use std::path::{Path, PathBuf};

use super::boxes::{BoxDetection, Letterbox, PixelsError, PixelsRef, iou};
use super::engine::{EngineChoice, Model, ModelError};
use super::{DetectError, Detector};

/// Why the palm model was refused or a frame could not go through it.
#[derive(Debug, thiserror::Error)]
pub enum PalmError {
    /// The model cannot be loaded.
    #[error("loading the palm detector {}", path.display())]
    Load {
        /// The model file.
        path: PathBuf,
        /// Why.
        #[source]
        source: ModelError,
    },
    /// A model whose input is not a square NHWC image.
    #[error(
        "{}: the palm detector takes a square NHWC input [1, S, S, 3], this model takes {shape:?}",
        path.display()
    )]
    Input {
        /// The model file.
        path: PathBuf,
        /// Its input shape.
        shape: Vec<usize>,
    },
    /// A model without the box and score outputs of its anchors.
    #[error(
        "{}: expected outputs [1, {anchors}, 18] and [1, {anchors}, 1], got {shapes:?}",
        path.display()
    )]
    Outputs {
        /// The model file.
        path: PathBuf,
        /// The number of anchors.
        anchors: usize,
        /// The shapes of its outputs.
        shapes: Vec<Vec<usize>>,
    },
    /// The model fails on a frame.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A malformed frame.
    #[error(transparent)]
    Pixels(#[from] PixelsError),
}

/// The shipped model, relative to the crate root.
pub const PALM_MODEL: &str = "assets/models/palm_detection_full.onnx";

/// The model shipped with deskrange: next to the executable's `assets/models`, in the current
/// folder's, or in the source tree it was built from.
pub fn default_model_path() -> PathBuf {
    let candidates = [
        std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.join(PALM_MODEL))),
        Some(PathBuf::from(PALM_MODEL)),
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join(PALM_MODEL)),
    ];
    candidates
        .iter()
        .flatten()
        .find(|p| p.is_file())
        .cloned()
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(PALM_MODEL))
}

/// An SSD anchor centre (normalised); the palm model's anchors all have size 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// Centre x in [0, 1].
    pub x: f64,
    /// Centre y in [0, 1].
    pub y: f64,
}

/// MediaPipe's `SsdAnchorsCalculator` for the palm model: 192×192 input, strides 8, 16, 16, 16,
/// two anchors per cell and layer, fixed size, offset 0.5 — 2016 anchors.
pub fn palm_anchors(input_px: usize) -> Vec<Anchor> {
    let strides = [8usize, 16, 16, 16];
    let mut anchors = Vec::new();
    let mut layer = 0;
    while layer < strides.len() {
        let stride = strides.get(layer).copied().unwrap_or(16);
        // Consecutive layers with the same stride share one grid.
        let mut per_cell = 0;
        while strides.get(layer) == Some(&stride) {
            per_cell += 2;
            layer += 1;
        }
        let cells = input_px.div_ceil(stride);
        for y in 0..cells {
            for x in 0..cells {
                for _ in 0..per_cell {
                    anchors.push(Anchor {
                        x: (x as f64 + 0.5) / cells as f64,
                        y: (y as f64 + 0.5) / cells as f64,
                    });
                }
            }
        }
    }
    anchors
}

/// One palm in model-input coordinates, normalised to [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct Palm {
    /// Sigmoid score.
    pub score: f64,
    /// `[x0, y0, x1, y1]`, normalised.
    pub bbox: [f64; 4],
    /// The seven keypoints (wrist, index/middle/ring/pinky MCP, thumb CMC and IP), normalised.
    pub keypoints: [[f64; 2]; 7],
}

/// The palm detector's minimum score when the hand landmark model checks each palm: a hand 35 px
/// wide at 1280×720 (6 px in the detector's input) scores 0.43–0.48, and the landmark model's
/// presence then drops what is not a hand (faces score 0.8 and more). On the real handover's
/// view 2 it found the hand in 27 of 28 frames (21 at 0.5), with no false hand in either view;
/// at 0.3 a false hand came through in 8 of 77 frames (docs/accuracy.md).
pub const SCORE_MIN_VERIFIED: f64 = 0.4;

/// Decoding settings (MediaPipe's defaults for the palm model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmOptions {
    /// Minimum score.
    pub score_min: f64,
    /// Weighted NMS overlap.
    pub iou_max: f64,
    /// Hand box side as a multiple of the palm box's larger side.
    pub hand_scale: f64,
    /// Shift of the hand box centre from the palm along the wrist→fingers axis, in box sides.
    pub hand_shift: f64,
}

impl Default for PalmOptions {
    fn default() -> Self {
        Self {
            score_min: 0.5,
            iou_max: 0.3,
            hand_scale: 2.6,
            hand_shift: 0.5,
        }
    }
}

fn sigmoid(v: f64) -> f64 {
    1.0 / (1.0 + (-v.clamp(-100.0, 100.0)).exp())
}

/// Decode the model's `[2016, 18]` regressors and `[2016, 1]` scores into palms (before NMS).
pub fn decode_palms(
    regressors: &[f32],
    scores: &[f32],
    anchors: &[Anchor],
    input_px: usize,
    score_min: f64,
) -> Vec<Palm> {
    let scale = input_px as f64;
    let mut out = Vec::new();
    for (i, anchor) in anchors.iter().enumerate() {
        let Some(&raw_score) = scores.get(i) else {
            break;
        };
        let score = sigmoid(f64::from(raw_score));
        if !(score >= score_min) {
            continue;
        }
        let Some(r) = regressors.get(i * 18..(i + 1) * 18) else {
            break;
        };
        let v = |k: usize| r.get(k).copied().map_or(f64::NAN, f64::from) / scale;
        let (cx, cy) = (v(0) + anchor.x, v(1) + anchor.y);
        let (w, h) = (v(2), v(3));
        let mut keypoints = [[0.0; 2]; 7];
        for (k, kp) in keypoints.iter_mut().enumerate() {
            *kp = [v(4 + 2 * k) + anchor.x, v(5 + 2 * k) + anchor.y];
        }
        let bbox = [cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h];
        if bbox.iter().all(|b| b.is_finite()) && w > 0.0 && h > 0.0 {
            out.push(Palm {
                score,
                bbox,
                keypoints,
            });
        }
    }
    out
}

/// MediaPipe's weighted NMS: overlapping palms are merged, weighted by score.
pub fn weighted_nms(mut palms: Vec<Palm>, iou_max: f64) -> Vec<Palm> {
    palms.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out = Vec::new();
    while let Some(best) = palms.first().cloned() {
        let (group, rest): (Vec<Palm>, Vec<Palm>) = palms
            .into_iter()
            .partition(|p| iou(&p.bbox, &best.bbox) > iou_max);
        palms = rest;
        let total: f64 = group.iter().map(|p| p.score).sum();
        let mut merged = best.clone();
        if total > 0.0 {
            merged.bbox = [0, 1, 2, 3].map(|k| {
                group
                    .iter()
                    .map(|p| p.bbox.get(k).copied().unwrap_or(0.0) * p.score)
                    .sum::<f64>()
                    / total
            });
            for (k, kp) in merged.keypoints.iter_mut().enumerate() {
                for (c, value) in kp.iter_mut().enumerate() {
                    *value = group
                        .iter()
                        .map(|p| {
                            p.keypoints
                                .get(k)
                                .and_then(|q| q.get(c))
                                .copied()
                                .unwrap_or(0.0)
                                * p.score
                        })
                        .sum::<f64>()
                        / total;
                }
            }
        }
        out.push(merged);
        if group.is_empty() {
            break;
        }
    }
    out
}

/// The hand box around a palm, in the palm's own pixel coordinates: MediaPipe's rotated square
/// (side `hand_scale` × the palm's larger side, shifted `hand_shift` sides from the wrist towards
/// the middle finger), as its axis-aligned bounding box.
pub fn hand_box(palm_px: &Palm, options: &PalmOptions) -> [f64; 4] {
    let [x0, y0, x1, y1] = palm_px.bbox;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let side = (x1 - x0).max(y1 - y0) * options.hand_scale;
    let wrist = palm_px.keypoints[0];
    let middle = palm_px.keypoints[2];
    // Direction from the wrist to the middle finger's base: "up" in the hand's frame.
    let (dx, dy) = (middle[0] - wrist[0], middle[1] - wrist[1]);
    let len = dx.hypot(dy);
    let (ux, uy) = if len > 0.0 {
        (dx / len, dy / len)
    } else {
        (0.0, -1.0)
    };
    let shift = options.hand_shift * (x1 - x0).max(y1 - y0);
    let (hx, hy) = (cx + ux * shift, cy + uy * shift);
    // A square of side `side` rotated so one axis is (ux, uy): half extent along x and y.
    let half = 0.5 * side * (ux.abs() + uy.abs());
    [hx - half, hy - half, hx + half, hy + half]
}

/// The palm detector as a [`Detector`]: boxes labelled `hand`.
#[derive(Debug)]
pub struct PalmDetector {
    model: Model,
    anchors: Vec<Anchor>,
    options: PalmOptions,
    description: String,
    last: Vec<Palm>,
}

impl PalmDetector {
    /// Load the palm model (`None`: the shipped one).
    ///
    /// # Errors
    /// A missing or wrong model (it must take `[1, 192, 192, 3]`).
    pub fn load(
        path: Option<&Path>,
        engine: EngineChoice,
        options: PalmOptions,
    ) -> Result<Self, PalmError> {
        let path = path.map_or_else(default_model_path, Path::to_path_buf);
        let model = match Model::load(&path, engine, [192, 192]) {
            Ok(m) => m,
            Err(source) => return Err(PalmError::Load { path, source }),
        };
        let [h, w] = model.input_hw();
        if !model.is_nhwc() || h != w {
            return Err(PalmError::Input {
                path,
                shape: model.input_shape,
            });
        }
        let anchors = palm_anchors(h);
        let description = format!("MediaPipe palm detector ({h} × {w}) on {}", model.engine);
        Ok(Self {
            model,
            anchors,
            options,
            description,
            last: Vec::new(),
        })
    }

    /// Palms in image pixels (before expansion to hands).
    ///
    /// # Errors
    /// A bad image or an engine error.
    pub fn palms(&mut self, image: &PixelsRef<'_>) -> Result<Vec<Palm>, PalmError> {
        image.check()?;
        let [s, _] = self.model.input_hw();
        let image_wh = [image.width_px, image.height_px];
        let lb = Letterbox::fit(image_wh, [s, s]);
        let input = lb.tensor(image, [s, s], true, 0.0);
        let outputs = self.model.run(input)?;
        let find = |cols: usize| {
            outputs.iter().find(|o| {
                o.shape.last() == Some(&cols) && o.data.len() == self.anchors.len() * cols
            })
        };
        let (Some(reg), Some(scores)) = (find(18), find(1)) else {
            return Err(PalmError::Outputs {
                path: self.model.path().to_path_buf(),
                anchors: self.anchors.len(),
                shapes: outputs.iter().map(|o| o.shape.clone()).collect(),
            });
        };
        let palms = decode_palms(
            &reg.data,
            &scores.data,
            &self.anchors,
            s,
            self.options.score_min,
        );
        let palms = weighted_nms(palms, self.options.iou_max);
        // Normalised model coordinates → image pixels.
        let to_px = |x: f64, y: f64| {
            let b = lb.to_image(
                [x * s as f64, y * s as f64, x * s as f64, y * s as f64],
                image_wh,
            );
            [b[0], b[1]]
        };
        Ok(palms
            .into_iter()
            .map(|p| {
                let a = to_px(p.bbox[0], p.bbox[1]);
                let b = to_px(p.bbox[2], p.bbox[3]);
                Palm {
                    score: p.score,
                    bbox: [a[0], a[1], b[0], b[1]],
                    keypoints: p.keypoints.map(|k| to_px(k[0], k[1])),
                }
            })
            .collect())
    }
}

impl Detector for PalmDetector {
    fn describe(&self) -> String {
        self.description.clone()
    }

    fn detect(
        &mut self,
        _frame: u64,
        image: &PixelsRef<'_>,
    ) -> Result<Vec<BoxDetection>, DetectError> {
        let (w, h) = (f64::from(image.width_px), f64::from(image.height_px));
        self.last = self.palms(image)?;
        Ok(self
            .last
            .iter()
            .map(|p| {
                let b = hand_box(p, &self.options);
                BoxDetection {
                    label: "hand".to_owned(),
                    score: p.score,
                    bbox_xyxy_px: [
                        b[0].clamp(-0.5, w - 0.5),
                        b[1].clamp(-0.5, h - 0.5),
                        b[2].clamp(-0.5, w - 0.5),
                        b[3].clamp(-0.5, h - 0.5),
                    ],
                }
            })
            .collect())
    }

    fn last_palms(&self) -> &[Palm] {
        &self.last
    }

    fn hands_only(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn there_are_2016_anchors() {
        let a = palm_anchors(192);
        assert_eq!(a.len(), 2016);
        // First grid: 24×24 cells of stride 8, two anchors each.
        assert!((a[0].x - 0.5 / 24.0).abs() < 1e-12 && (a[1].x - a[0].x).abs() < 1e-12);
        // Second grid: 12×12 cells, six anchors each.
        assert!((a[1152].x - 0.5 / 12.0).abs() < 1e-12);
        assert!((a[2015].y - 11.5 / 12.0).abs() < 1e-12);
    }

    #[test]
    fn an_upright_palm_gives_a_hand_above_it() {
        let palm = Palm {
            score: 0.9,
            bbox: [90.0, 90.0, 110.0, 110.0],
            keypoints: [
                [100.0, 110.0],
                [95.0, 92.0],
                [100.0, 90.0],
                [105.0, 92.0],
                [108.0, 95.0],
                [92.0, 105.0],
                [90.0, 100.0],
            ],
        };
        let b = hand_box(&palm, &PalmOptions::default());
        // Side 52 centred 10 px above the palm centre.
        for (got, want) in b.iter().zip([74.0, 64.0, 126.0, 116.0]) {
            assert!((got - want).abs() < 1e-9, "{b:?}");
        }
    }
}
