//! Pixels in, boxes out: the image view detectors read, box geometry, non-maximum suppression and
//! letterboxing.

/// An image whose bytes do not fit its size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PixelsError {
    /// Neither RGB nor RGBA.
    #[error("images must have 3 or 4 channels, not {channels}")]
    Channels {
        /// The channel count given.
        channels: usize,
    },
    /// A byte count other than `width × height × channels`.
    #[error("a {width_px}×{height_px}×{channels} image needs {needed} bytes, got {got}")]
    Size {
        /// Width, pixels.
        width_px: u32,
        /// Height, pixels.
        height_px: u32,
        /// Channels.
        channels: usize,
        /// `width × height × channels`.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
}

/// An 8-bit RGB or RGBA image, row-major, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct PixelsRef<'a> {
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// 3 (RGB) or 4 (RGBA).
    pub channels: usize,
    /// `width × height × channels` bytes.
    pub bytes: &'a [u8],
}

impl<'a> PixelsRef<'a> {
    /// RGB bytes.
    pub fn rgb(image: &'a image::RgbImage) -> Self {
        Self {
            width_px: image.width(),
            height_px: image.height(),
            channels: 3,
            bytes: image.as_raw(),
        }
    }

    /// RGBA bytes (the app's frames).
    pub fn rgba(width_px: u32, height_px: u32, bytes: &'a [u8]) -> Self {
        Self {
            width_px,
            height_px,
            channels: 4,
            bytes,
        }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width_px as usize * self.height_px as usize
    }

    /// Whether the image has no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks that the byte count matches the size.
    ///
    /// # Errors
    /// A mismatch, naming both numbers.
    pub fn check(&self) -> Result<(), PixelsError> {
        if !(self.channels == 3 || self.channels == 4) {
            return Err(PixelsError::Channels {
                channels: self.channels,
            });
        }
        let needed = self.len() * self.channels;
        if self.bytes.len() != needed {
            return Err(PixelsError::Size {
                width_px: self.width_px,
                height_px: self.height_px,
                channels: self.channels,
                needed,
                got: self.bytes.len(),
            });
        }
        Ok(())
    }

    /// The RGB of pixel `i` (row-major index); black outside the image.
    #[inline]
    pub fn pixel(&self, i: usize) -> [u8; 3] {
        let at = i * self.channels;
        match self.bytes.get(at..at + 3) {
            Some(&[r, g, b]) => [r, g, b],
            _ => [0, 0, 0],
        }
    }
}

/// One box a detector found.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxDetection {
    /// Class label ("hand", "cup", "object").
    pub label: String,
    /// Confidence in [0, 1].
    pub score: f64,
    /// `[x0, y0, x1, y1]`, raw image pixels (pixel centres at integers, edges at ±0.5).
    pub bbox_xyxy_px: [f64; 4],
}

/// Box area, pixels².
pub fn area(b: &[f64; 4]) -> f64 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

/// Intersection over union of two boxes (0 when both are empty).
pub fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Greedy non-maximum suppression per class over `(class, score, box)` candidates: highest score
/// first, dropping boxes of the same class that overlap a kept one by more than `iou_max`. Keeps
/// at most `max_out` boxes, best first. (On class indices, so a detector makes a label only for
/// the boxes kept.)
pub fn nms(
    mut boxes: Vec<(usize, f64, [f64; 4])>,
    iou_max: f64,
    max_out: usize,
) -> Vec<(usize, f64, [f64; 4])> {
    boxes.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut kept: Vec<(usize, f64, [f64; 4])> = Vec::new();
    for candidate in boxes {
        if kept.len() >= max_out {
            break;
        }
        let clash = kept
            .iter()
            .any(|k| k.0 == candidate.0 && iou(&k.2, &candidate.2) > iou_max);
        if !clash {
            kept.push(candidate);
        }
    }
    kept
}

/// How an image was fitted into a model's input: `model = image × scale + pad`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Scale from image pixels to model pixels.
    pub scale: f64,
    /// Horizontal padding, model pixels.
    pub pad_x: f64,
    /// Vertical padding, model pixels.
    pub pad_y: f64,
}

impl Letterbox {
    /// Fit `image_wh` into `model_wh`, keeping the aspect ratio, centred.
    pub fn fit(image_wh: [u32; 2], model_wh: [usize; 2]) -> Self {
        let [iw, ih] = image_wh.map(f64::from);
        let [mw, mh] = model_wh.map(|v| v as f64);
        let scale = (mw / iw).min(mh / ih);
        Self {
            scale,
            pad_x: 0.5 * (mw - iw * scale),
            pad_y: 0.5 * (mh - ih * scale),
        }
    }

    /// A box in model pixels (corner convention) back to image pixels, clipped to the image.
    pub fn to_image(&self, b: [f64; 4], image_wh: [u32; 2]) -> [f64; 4] {
        let [w, h] = image_wh.map(f64::from);
        let x = |v: f64| ((v - self.pad_x) / self.scale - 0.5).clamp(-0.5, w - 0.5);
        let y = |v: f64| ((v - self.pad_y) / self.scale - 0.5).clamp(-0.5, h - 0.5);
        [x(b[0]), y(b[1]), x(b[2]), y(b[3])]
    }

    /// Resample `image` into a `model_wh` tensor (bilinear, pad value `pad`), values scaled by
    /// `1/255` into `[0, 1]`, in NCHW or NHWC order.
    pub fn tensor(
        &self,
        image: &PixelsRef<'_>,
        model_wh: [usize; 2],
        nhwc: bool,
        pad: f32,
    ) -> Vec<f32> {
        let [mw, mh] = model_wh;
        let plane = mw * mh;
        let mut out = vec![pad; plane * 3];
        let (iw, ih) = (image.width_px as usize, image.height_px as usize);
        if iw == 0 || ih == 0 {
            return out;
        }
        let inv = 1.0 / self.scale;
        // Per model column: the two source columns and the weight of the second.
        let cols: Vec<Option<(usize, usize, f32)>> = (0..mw)
            .map(|mx| {
                let sx = (mx as f64 + 0.5 - self.pad_x) * inv - 0.5;
                if sx < -0.5 || sx > iw as f64 - 0.5 {
                    return None;
                }
                let x0 = sx.floor().clamp(0.0, (iw - 1) as f64);
                let t = (sx - x0).clamp(0.0, 1.0) as f32;
                let x0 = x0 as usize;
                Some((x0, (x0 + 1).min(iw - 1), t))
            })
            .collect();
        let c = image.channels;
        let row_bytes = iw * c;
        if c < 3 {
            return out;
        }
        // Byte offsets of each column's two source pixels.
        let cols: Vec<Option<(usize, usize, f32)>> = cols
            .into_iter()
            .map(|col| col.map(|(x0, x1, t)| (x0 * c, x1 * c, t)))
            .collect();
        // Per model row: its two source rows and the weight of the second.
        let rows = |my: usize| -> Option<(&[u8], &[u8], f32)> {
            let sy = (my as f64 + 0.5 - self.pad_y) * inv - 0.5;
            if sy < -0.5 || sy > ih as f64 - 0.5 {
                return None;
            }
            let y0f = sy.floor().clamp(0.0, (ih - 1) as f64);
            let ty = (sy - y0f).clamp(0.0, 1.0) as f32;
            let y0 = y0f as usize;
            let y1 = (y0 + 1).min(ih - 1);
            Some((
                image.bytes.get(y0 * row_bytes..(y0 + 1) * row_bytes)?,
                image.bytes.get(y1 * row_bytes..(y1 + 1) * row_bytes)?,
                ty,
            ))
        };
        let rgb = |row: &[u8], at: usize| -> [f32; 3] {
            row.get(at..at + 3)
                .and_then(|p| <[u8; 3]>::try_from(p).ok())
                .map_or([0.0; 3], |p| p.map(f32::from))
        };
        let lerp = |[a0, a1, a2]: [f32; 3], [b0, b1, b2]: [f32; 3], t: f32| {
            [a0 + (b0 - a0) * t, a1 + (b1 - a1) * t, a2 + (b2 - a2) * t]
        };
        let sample = |(r0, r1, ty): (&[u8], &[u8], f32), (a, b, tx): (usize, usize, f32)| {
            let top = lerp(rgb(r0, a), rgb(r0, b), tx);
            let bottom = lerp(rgb(r1, a), rgb(r1, b), tx);
            lerp(top, bottom, ty).map(|v| v * (1.0 / 255.0))
        };
        if nhwc {
            for (my, row) in out.chunks_exact_mut(3 * mw).enumerate() {
                let Some(source) = rows(my) else { continue };
                for (px, col) in row.chunks_exact_mut(3).zip(&cols) {
                    if let Some(col) = *col {
                        px.copy_from_slice(&sample(source, col));
                    }
                }
            }
            return out;
        }
        let (red, rest) = out.split_at_mut(plane);
        let (green, blue) = rest.split_at_mut(plane);
        let planes = red
            .chunks_exact_mut(mw)
            .zip(green.chunks_exact_mut(mw))
            .zip(blue.chunks_exact_mut(mw));
        for (my, ((r, g), b)) in planes.enumerate() {
            let Some(source) = rows(my) else { continue };
            for (((col, r), g), b) in cols.iter().zip(r).zip(g).zip(b) {
                if let Some(col) = *col {
                    [*r, *g, *b] = sample(source, col);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::float_cmp)]
    use super::*;

    #[test]
    fn iou_of_known_boxes() {
        let a = [0.0, 0.0, 10.0, 10.0];
        assert!((iou(&a, &a) - 1.0).abs() < 1e-12);
        assert!((iou(&a, &[5.0, 0.0, 15.0, 10.0]) - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(iou(&a, &[20.0, 20.0, 30.0, 30.0]), 0.0);
        assert_eq!(iou(&[0.0; 4], &[0.0; 4]), 0.0);
    }

    #[test]
    fn letterbox_round_trips_a_box() {
        let lb = Letterbox::fit([640, 480], [320, 320]);
        assert!((lb.scale - 0.5).abs() < 1e-12);
        assert!((lb.pad_x).abs() < 1e-12 && (lb.pad_y - 40.0).abs() < 1e-12);
        // Image box [99.5, 199.5, 299.5, 259.5] (pixel-centre convention) is model box
        // [50, 140, 150, 170] (corner convention).
        let b = lb.to_image([50.0, 140.0, 150.0, 170.0], [640, 480]);
        for (got, want) in b.iter().zip([99.5, 199.5, 299.5, 259.5]) {
            assert!((got - want).abs() < 1e-9, "{b:?}");
        }
    }

    /// The resampling as it was written first (one bounds-checked read per channel and
    /// neighbour): the faster one must give the very same tensor.
    fn tensor_by_the_book(
        lb: &Letterbox,
        image: &PixelsRef<'_>,
        model_wh: [usize; 2],
        nhwc: bool,
        pad: f32,
    ) -> Vec<f32> {
        let [mw, mh] = model_wh;
        let plane = mw * mh;
        let mut out = vec![pad; plane * 3];
        let (iw, ih) = (image.width_px as usize, image.height_px as usize);
        let inv = 1.0 / lb.scale;
        let c = image.channels;
        for my in 0..mh {
            let sy = (my as f64 + 0.5 - lb.pad_y) * inv - 0.5;
            if sy < -0.5 || sy > ih as f64 - 0.5 {
                continue;
            }
            let y0f = sy.floor().clamp(0.0, (ih - 1) as f64);
            let ty = (sy - y0f).clamp(0.0, 1.0) as f32;
            let (y0, y1) = (y0f as usize, (y0f as usize + 1).min(ih - 1));
            for mx in 0..mw {
                let sx = (mx as f64 + 0.5 - lb.pad_x) * inv - 0.5;
                if sx < -0.5 || sx > iw as f64 - 0.5 {
                    continue;
                }
                let x0f = sx.floor().clamp(0.0, (iw - 1) as f64);
                let tx = (sx - x0f).clamp(0.0, 1.0) as f32;
                let (x0, x1) = (x0f as usize, (x0f as usize + 1).min(iw - 1));
                for ch in 0..3 {
                    let p = |y: usize, x: usize| f32::from(image.bytes[(y * iw + x) * c + ch]);
                    let top = p(y0, x0) + (p(y0, x1) - p(y0, x0)) * tx;
                    let bottom = p(y1, x0) + (p(y1, x1) - p(y1, x0)) * tx;
                    let at = if nhwc {
                        (my * mw + mx) * 3 + ch
                    } else {
                        ch * plane + my * mw + mx
                    };
                    out[at] = (top + (bottom - top) * ty) * (1.0 / 255.0);
                }
            }
        }
        out
    }

    #[test]
    fn the_tensor_is_the_bilinear_resampling_bit_for_bit() {
        let mut state = 1u32;
        for (iw, ih, channels, mw, mh) in [
            (1280u32, 800u32, 4usize, 640usize, 640usize),
            (640, 480, 3, 192, 192),
            (37, 91, 3, 64, 48),
            (5, 3, 4, 16, 16),
            (1, 1, 3, 4, 4),
        ] {
            let bytes: Vec<u8> = (0..iw as usize * ih as usize * channels)
                .map(|_| {
                    state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                    (state >> 16) as u8
                })
                .collect();
            let image = PixelsRef {
                width_px: iw,
                height_px: ih,
                channels,
                bytes: &bytes,
            };
            let lb = Letterbox::fit([iw, ih], [mw, mh]);
            for nhwc in [false, true] {
                let fast = lb.tensor(&image, [mw, mh], nhwc, 0.25);
                let slow = tensor_by_the_book(&lb, &image, [mw, mh], nhwc, 0.25);
                assert_eq!(fast.len(), slow.len());
                let same = fast
                    .iter()
                    .zip(&slow)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{iw}x{ih}x{channels} into {mw}x{mh}, nhwc {nhwc}");
            }
        }
    }

    #[test]
    fn letterbox_tensor_pads_and_resamples() {
        // A 4×2 image: left half black, right half white, into 4×4 NCHW.
        let mut bytes = Vec::new();
        for _ in 0..2 {
            for x in 0..4 {
                let v = if x < 2 { 0 } else { 255 };
                bytes.extend([v, v, v]);
            }
        }
        let img = PixelsRef {
            width_px: 4,
            height_px: 2,
            channels: 3,
            bytes: &bytes,
        };
        let lb = Letterbox::fit([4, 2], [4, 4]);
        let t = lb.tensor(&img, [4, 4], false, 0.5);
        // Rows 0 and 3 are padding, rows 1 and 2 are the image.
        assert_eq!(&t[0..4], &[0.5; 4]);
        assert_eq!(&t[12..16], &[0.5; 4]);
        assert_eq!(t[4], 0.0);
        assert_eq!(t[7], 1.0);
    }
}
