//! Ultralytics-style YOLO exports: YOLOv5 (`[1, N, 5 + C]`, with objectness) and YOLOv8/11
//! (`[1, 4 + C, N]`), letterboxed input, per-class NMS, boxes back in image pixels.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::boxes::{BoxDetection, Letterbox, PixelsError, PixelsRef, nms};
use super::engine::{EngineChoice, Model, ModelError};
use super::{DetectError, Detector, StageTimes};

/// Why a YOLO model, its class names or its output were refused.
#[derive(Debug, thiserror::Error)]
pub enum YoloError {
    /// A names file that cannot be read.
    #[error("reading {}", path.display())]
    ReadNames {
        /// The names file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A names file without names.
    #[error("{}: no class names in it", path.display())]
    NoNames {
        /// The names file.
        path: PathBuf,
    },
    /// An output that is not two-dimensional once leading 1s are removed.
    #[error("expected a detection output [1, N, 5+C] or [1, 4+C, N], got {shape:?}")]
    OutputRank {
        /// The output's shape without leading 1s.
        shape: Vec<usize>,
    },
    /// An output that does not match the number of class names.
    #[error(
        "output {shape:?} fits neither [N, 5+{classes}] (YOLOv5) nor [4+{classes}, N] (YOLOv8) for {classes} class names"
    )]
    OutputClasses {
        /// The output's shape without leading 1s.
        shape: Vec<usize>,
        /// How many class names there are.
        classes: usize,
    },
    /// An output with only box columns.
    #[error("output {shape:?} has no class columns")]
    NoClassColumns {
        /// The output's shape without leading 1s.
        shape: Vec<usize>,
    },
    /// A model with NHWC input.
    #[error(
        "{}: YOLO models take NCHW [1, 3, H, W] input, this one is {shape:?}",
        path.display()
    )]
    Nhwc {
        /// The model file.
        path: PathBuf,
        /// Its input shape.
        shape: Vec<usize>,
    },
    /// A model without a detection output.
    #[error(
        "{}: no output of shape [1, N, 5+C] or [1, 4+C, N] among {shapes:?}",
        path.display()
    )]
    NoOutput {
        /// The model file.
        path: PathBuf,
        /// The shapes of its outputs.
        shapes: Vec<Vec<usize>>,
    },
    /// The model cannot be loaded or run.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A malformed frame.
    #[error(transparent)]
    Pixels(#[from] PixelsError),
}

/// The two output layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `[1, N, 5 + C]`: cx, cy, w, h, objectness, class probabilities.
    V5,
    /// `[1, 4 + C, N]`: cx, cy, w, h, class scores, one column per candidate.
    V8,
}

/// Decoding thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YoloOptions {
    /// Minimum score (objectness × class for v5).
    pub score_min: f64,
    /// NMS IoU above which the weaker box of the same class is dropped.
    pub iou_max: f64,
    /// At most this many boxes per frame.
    pub max_boxes: usize,
    /// Input size for models with dynamic input dimensions, pixels.
    pub input_size_px: usize,
}

impl Default for YoloOptions {
    fn default() -> Self {
        Self {
            score_min: 0.25,
            iou_max: 0.45,
            max_boxes: 300,
            input_size_px: 640,
        }
    }
}

/// Class names from Ultralytics' metadata: `{0: 'person', 1: 'bicycle'}`.
pub fn parse_names_metadata(text: &str) -> Option<Vec<String>> {
    let inner = text.trim().strip_prefix('{')?.strip_suffix('}')?;
    let mut names: Vec<(usize, String)> = Vec::new();
    // Split on commas that are followed by `<digits>:` so names containing commas survive.
    let mut rest = inner.trim();
    while !rest.is_empty() {
        let (key, after) = rest.split_once(':')?;
        let index: usize = key.trim().parse().ok()?;
        let after = after.trim_start();
        let quote = after.chars().next()?;
        if quote != '\'' && quote != '"' {
            return None;
        }
        let body = after.get(1..)?;
        let end = body.find(quote)?;
        names.push((index, body.get(..end)?.to_owned()));
        rest = body.get(end + 1..)?.trim_start();
        rest = rest.strip_prefix(',').unwrap_or(rest).trim_start();
    }
    names.sort_by_key(|(i, _)| *i);
    if names
        .iter()
        .enumerate()
        .any(|(want, (got, _))| want != *got)
    {
        return None;
    }
    Some(names.into_iter().map(|(_, n)| n).collect())
}

/// Class names from a file: one per line (`coco.names`), or a YAML/JSON-like `names:` list.
///
/// # Errors
/// An unreadable or empty file.
pub fn read_names_file(path: &Path) -> Result<Vec<String>, YoloError> {
    let text = std::fs::read_to_string(path).map_err(|source| YoloError::ReadNames {
        path: path.to_path_buf(),
        source,
    })?;
    if let Some(names) = parse_names_metadata(&text) {
        return Ok(names);
    }
    let names: Vec<String> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_owned)
        .collect();
    if names.is_empty() {
        return Err(YoloError::NoNames {
            path: path.to_path_buf(),
        });
    }
    Ok(names)
}

/// Which layout an output of `shape` (leading 1s removed) has, given the class count if known.
///
/// # Errors
/// A shape that is neither.
pub fn detect_layout(
    shape: &[usize],
    classes: Option<usize>,
) -> Result<(Layout, usize, usize), YoloError> {
    let &[a, b] = shape else {
        return Err(YoloError::OutputRank {
            shape: shape.to_vec(),
        });
    };
    // With known classes the match is exact; otherwise the long axis is the candidates.
    let layout = match classes {
        Some(c) if b == 5 + c && a != 4 + c => Layout::V5,
        Some(c) if a == 4 + c && b != 5 + c => Layout::V8,
        Some(c) if a == 4 + c && b == 5 + c => {
            if a < b {
                Layout::V8
            } else {
                Layout::V5
            }
        }
        Some(c) => {
            return Err(YoloError::OutputClasses {
                shape: shape.to_vec(),
                classes: c,
            });
        }
        None if a < b => Layout::V8,
        None => Layout::V5,
    };
    let (candidates, classes) = match layout {
        Layout::V5 if b > 5 => (a, b - 5),
        Layout::V8 if a > 4 => (b, a - 4),
        _ => {
            return Err(YoloError::NoClassColumns {
                shape: shape.to_vec(),
            });
        }
    };
    Ok((layout, candidates, classes))
}

/// Decode a raw output into boxes in model-input pixels (corner convention), before NMS.
pub fn decode(
    data: &[f32],
    layout: Layout,
    candidates: usize,
    classes: usize,
    score_min: f64,
) -> Vec<(usize, f64, [f64; 4])> {
    let at = |row: usize, col: usize| -> f64 {
        let i = match layout {
            Layout::V5 => row * (5 + classes) + col,
            Layout::V8 => col * candidates + row,
        };
        data.get(i).copied().map_or(f64::NAN, f64::from)
    };
    let first_class = match layout {
        Layout::V5 => 5,
        Layout::V8 => 4,
    };
    // v8's classes are rows of `candidates` values: their best per candidate in one pass along
    // each row (a column at a time would read one value per cache line).
    let best_v8 = (layout == Layout::V8 && classes > 0)
        .then(|| best_class_by_rows(data, candidates, classes))
        .flatten();
    let mut out = Vec::new();
    for n in 0..candidates {
        let objectness = match layout {
            Layout::V5 => at(n, 4),
            Layout::V8 => 1.0,
        };
        if !(objectness >= score_min) {
            continue;
        }
        let best = match &best_v8 {
            Some(b) => b.get(n).copied(),
            None => (0..classes)
                .map(|c| (c, at(n, first_class + c)))
                .max_by(|a, b| a.1.total_cmp(&b.1)),
        };
        let Some((class, best)) = best else {
            continue;
        };
        let score = objectness * best;
        if !(score >= score_min) {
            continue;
        }
        let (cx, cy, w, h) = (at(n, 0), at(n, 1), at(n, 2), at(n, 3));
        let bbox = [cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h];
        if bbox.iter().all(|v| v.is_finite()) && w > 0.0 && h > 0.0 {
            out.push((class, score, bbox));
        }
    }
    out
}

/// A raw output's boxes: decoded at `options.score_min` ([`decode`]), back to the image's pixels
/// through `lb`, per-class NMS; how many were over the threshold, and the kept ones (class
/// index, score, box in image pixels), best first. What the detector does after the engine.
pub fn postprocess(
    data: &[f32],
    (layout, candidates, classes): (Layout, usize, usize),
    options: &YoloOptions,
    lb: &Letterbox,
    image_wh: [u32; 2],
) -> (usize, Vec<(usize, f64, [f64; 4])>) {
    let mut raw = decode(data, layout, candidates, classes, options.score_min);
    let over_threshold = raw.len();
    for (_, _, bbox) in &mut raw {
        *bbox = lb.to_image(*bbox, image_wh);
    }
    (over_threshold, nms(raw, options.iou_max, options.max_boxes))
}

/// For a v8 output (`[4 + classes, candidates]`, row-major): each candidate's best class and its
/// score, as `max_by(total_cmp)` over its column picks them (the last of equal maxima); `None`
/// when `data` is shorter than the shape says.
fn best_class_by_rows(
    data: &[f32],
    candidates: usize,
    classes: usize,
) -> Option<Vec<(usize, f64)>> {
    let rows = data.get(4 * candidates..(4 + classes) * candidates)?;
    let mut best: Vec<(usize, f64)> = Vec::new();
    for (class, row) in rows.chunks_exact(candidates.max(1)).enumerate() {
        if class == 0 {
            best = row.iter().map(|&v| (0, f64::from(v))).collect();
            continue;
        }
        for (b, &v) in best.iter_mut().zip(row) {
            let v = f64::from(v);
            if v.total_cmp(&b.1) != std::cmp::Ordering::Less {
                *b = (class, v);
            }
        }
    }
    Some(best)
}

/// A YOLO model as a [`Detector`].
#[derive(Debug)]
pub struct YoloDetector {
    model: Model,
    names: Vec<String>,
    options: YoloOptions,
    layout: Option<(Layout, usize, usize)>,
    description: String,
    stages: Option<StageTimes>,
}

impl YoloDetector {
    /// Load a model. Class names come from `names_file`, else the model's `names` metadata,
    /// else `class0`, `class1`, ….
    ///
    /// # Errors
    /// An unloadable model, a names file that cannot be read, or a model whose input is not an
    /// image tensor.
    pub fn load(
        path: &Path,
        names_file: Option<&Path>,
        engine: EngineChoice,
        options: YoloOptions,
    ) -> Result<Self, YoloError> {
        let model = Model::load(path, engine, [options.input_size_px; 2])?;
        if model.is_nhwc() {
            return Err(YoloError::Nhwc {
                path: path.to_path_buf(),
                shape: model.input_shape,
            });
        }
        let names = match names_file {
            Some(f) => read_names_file(f)?,
            None => model
                .metadata
                .get("names")
                .and_then(|t| parse_names_metadata(t))
                .unwrap_or_default(),
        };
        let description = format!(
            "YOLO {} ({} × {}, {} classes) on {}",
            path.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            model.input_hw()[1],
            model.input_hw()[0],
            if names.is_empty() {
                "unnamed".to_owned()
            } else {
                names.len().to_string()
            },
            model.engine
        );
        Ok(Self {
            model,
            names,
            options,
            layout: None,
            description,
            stages: None,
        })
    }

    /// The class names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The layout found on the first frame.
    pub fn layout(&self) -> Option<Layout> {
        self.layout.map(|l| l.0)
    }
}

impl Detector for YoloDetector {
    fn describe(&self) -> String {
        self.description.clone()
    }

    fn detect(
        &mut self,
        _frame: u64,
        image: &PixelsRef<'_>,
    ) -> Result<Vec<BoxDetection>, DetectError> {
        image.check()?;
        let started = Instant::now();
        let [mh, mw] = self.model.input_hw();
        let image_wh = [image.width_px, image.height_px];
        let lb = Letterbox::fit(image_wh, [mw, mh]);
        let input = lb.tensor(image, [mw, mh], false, 114.0 / 255.0);
        let preprocessed = Instant::now();
        let outputs = self.model.run(input)?;
        let inferred = Instant::now();
        let output = outputs
            .iter()
            .find(|o| o.squeezed_shape().len() == 2)
            .ok_or_else(|| YoloError::NoOutput {
                path: self.model.path().to_path_buf(),
                shapes: outputs.iter().map(|o| o.shape.clone()).collect(),
            })?;
        let known = (!self.names.is_empty()).then_some(self.names.len());
        let layout = match self.layout {
            Some(l) => l,
            None => {
                let l = detect_layout(&output.squeezed_shape(), known)?;
                self.layout = Some(l);
                l
            }
        };
        let (over_threshold, kept) =
            postprocess(&output.data, layout, &self.options, &lb, image_wh);
        // A label made only for the boxes kept.
        let boxes = kept
            .into_iter()
            .map(|(class, score, bbox_xyxy_px)| BoxDetection {
                label: self
                    .names
                    .get(class)
                    .cloned()
                    .unwrap_or_else(|| format!("class{class}")),
                score,
                bbox_xyxy_px,
            })
            .collect();
        self.stages = Some(StageTimes {
            preprocess: preprocessed - started,
            inference: inferred - preprocessed,
            postprocess: inferred.elapsed(),
            candidates: over_threshold,
        });
        Ok(boxes)
    }

    fn last_stages(&self) -> Option<StageTimes> {
        self.stages
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_metadata_parses() {
        let n = parse_names_metadata("{0: 'person', 1: \"hair drier\", 2: 'a, b'}");
        assert_eq!(
            n,
            Some(vec![
                "person".to_owned(),
                "hair drier".to_owned(),
                "a, b".to_owned()
            ])
        );
        assert_eq!(parse_names_metadata("{1: 'x'}"), None);
        assert_eq!(parse_names_metadata("person"), None);
    }

    #[test]
    fn layouts_are_told_apart() {
        assert_eq!(
            detect_layout(&[84, 8400], None).ok().map(|l| l.0),
            Some(Layout::V8)
        );
        assert_eq!(
            detect_layout(&[25200, 85], None).ok().map(|l| l.0),
            Some(Layout::V5)
        );
        assert_eq!(
            detect_layout(&[84, 8400], Some(80)).ok(),
            Some((Layout::V8, 8400, 80))
        );
        assert_eq!(
            detect_layout(&[5, 7], Some(2)).ok(),
            Some((Layout::V5, 5, 2))
        );
        assert_eq!(
            detect_layout(&[6, 5], Some(2)).ok(),
            Some((Layout::V8, 5, 2))
        );
        assert!(detect_layout(&[6, 5], Some(3)).is_err());
        assert!(detect_layout(&[1, 2, 3], None).is_err());
    }

    /// NMS on labelled boxes, as the detector ran it before it worked on class indices: the
    /// reference the one NMS must agree with.
    fn labelled_nms(
        mut boxes: Vec<BoxDetection>,
        iou_max: f64,
        max_out: usize,
    ) -> Vec<BoxDetection> {
        boxes.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut kept: Vec<BoxDetection> = Vec::new();
        for candidate in boxes {
            if kept.len() >= max_out {
                break;
            }
            let clash = kept.iter().any(|k| {
                k.label == candidate.label
                    && super::super::boxes::iou(&k.bbox_xyxy_px, &candidate.bbox_xyxy_px) > iou_max
            });
            if !clash {
                kept.push(candidate);
            }
        }
        kept
    }

    #[test]
    fn nms_on_class_indices_keeps_the_boxes_labelled_nms_keeps() {
        // Clustered boxes of three classes, scores in a scrambled order (a small LCG).
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let raw: Vec<(usize, f64, [f64; 4])> = (0..2000)
            .map(|_| {
                let (x, y) = (40.0 * (next() * 8.0).floor(), 40.0 * (next() * 6.0).floor());
                let (dx, dy, w) = (10.0 * next(), 10.0 * next(), 30.0 + 20.0 * next());
                (
                    (next() * 3.0) as usize,
                    next(),
                    [x + dx, y + dy, x + dx + w, y + dy + w],
                )
            })
            .collect();
        let labelled: Vec<BoxDetection> = raw
            .iter()
            .map(|&(c, score, bbox_xyxy_px)| BoxDetection {
                label: format!("class{c}"),
                score,
                bbox_xyxy_px,
            })
            .collect();
        for max_out in [5, 300] {
            let ours = nms(raw.clone(), 0.45, max_out);
            let theirs = labelled_nms(labelled.clone(), 0.45, max_out);
            assert!(ours.len() > 3 && ours.len() <= max_out, "{}", ours.len());
            assert_eq!(ours.len(), theirs.len());
            for (o, t) in ours.iter().zip(&theirs) {
                assert_eq!(format!("class{}", o.0), t.label);
                // The very same candidates, so the same bits.
                assert_eq!(o.1.to_bits(), t.score.to_bits());
                assert_eq!(o.2.map(f64::to_bits), t.bbox_xyxy_px.map(f64::to_bits));
            }
        }
    }

    #[test]
    fn v8_classes_read_by_rows_pick_what_a_column_at_a_time_picks() {
        let (candidates, classes) = (97, 6);
        let mut state = 3u32;
        let mut data: Vec<f32> = (0..(4 + classes) * candidates)
            .map(|_| {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                // Few distinct scores, so equal maxima are common.
                f32::from(((state >> 16) % 8) as u8) / 8.0
            })
            .collect();
        // Boxes of a sensible size; a NaN and an infinity among the scores.
        for n in 0..candidates {
            data[n] = 100.0;
            data[candidates + n] = 100.0;
            data[2 * candidates + n] = 20.0;
            data[3 * candidates + n] = 20.0;
        }
        data[5 * candidates + 7] = f32::NAN;
        data[6 * candidates + 9] = f32::INFINITY;
        let fast = decode(&data, Layout::V8, candidates, classes, 0.25);
        let by_column = {
            let at = |row: usize, col: usize| f64::from(data[col * candidates + row]);
            (0..candidates)
                .filter_map(|n| {
                    let (class, best) = (0..classes)
                        .map(|c| (c, at(n, 4 + c)))
                        .max_by(|a, b| a.1.total_cmp(&b.1))?;
                    (best >= 0.25).then_some((class, best))
                })
                .collect::<Vec<_>>()
        };
        assert!(fast.len() > candidates / 2, "{}", fast.len());
        assert_eq!(fast.len(), by_column.len());
        for (f, c) in fast.iter().zip(&by_column) {
            assert_eq!((f.0, f.1.to_bits()), (c.0, c.1.to_bits()));
        }
        // A short buffer decodes as before (the missing values are NaN: nothing kept).
        assert!(
            decode(
                &data[..5 * candidates],
                Layout::V8,
                candidates,
                classes,
                0.25
            )
            .is_empty()
        );
    }
}
