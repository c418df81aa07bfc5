//! The foreground of a frame: its difference from the background, less shadows.

use super::WorkspaceDetector;
use crate::detect::boxes::PixelsRef;

impl WorkspaceDetector {
    /// The frame's brightness over the background's: the median of (r + g + b) ratios over every
    /// 13th pixel whose background is not dark (1 when too few).
    fn exposure_gain(&self, frame: &PixelsRef<'_>) -> f32 {
        let c = frame.channels;
        let mut ratios: Vec<f32> = (0..self.background.len())
            .step_by(13)
            .filter_map(|i| {
                let p = frame.bytes.get(i * c..i * c + 3)?;
                let (bsum, _, _) = *self.background_chroma.get(i)?;
                let sum: f32 = p.iter().map(|&v| f32::from(v)).sum();
                (bsum >= 60.0).then(|| sum / bsum)
            })
            .collect();
        if ratios.len() < 32 {
            return 1.0;
        }
        let mid = ratios.len() / 2;
        let (_, median, _) = ratios.select_nth_unstable_by(mid, f32::total_cmp);
        median.clamp(0.5, 2.0)
    }

    /// The strong and the weak foreground (`strong`, `mask`): pixels differing from the background
    /// by more than `diff_min` (strong) or `diff_low` (weak), less shadows.
    pub(super) fn foreground(&mut self, frame: &PixelsRef<'_>) {
        let gain = if self.options.exposure_compensation {
            self.exposure_gain(frame)
        } else {
            1.0
        };
        // The background as this frame's exposure would show it (itself when the gain is 1).
        let scaled: Option<Vec<[u8; 3]>> = ((gain - 1.0).abs() > 0.002).then(|| {
            self.background
                .iter()
                .map(|p| p.map(|v| (f32::from(v) * gain).round().min(255.0) as u8))
                .collect()
        });
        let diff_min = i16::from(self.options.diff_min);
        let diff_low = if self.options.diff_low == 0 {
            diff_min
        } else {
            i16::from(self.options.diff_low.min(self.options.diff_min))
        };
        let ratio_min = self.options.shadow_ratio_min as f32;
        let chroma_max = self.options.shadow_chroma_max as f32;
        let chroma_gain = self.options.chroma_gain as f32;
        let c = frame.channels;
        // `check` has made the frame `len × channels` bytes: one chunk per pixel.
        for (((((m, s), df), bg), chroma), px) in self
            .mask
            .iter_mut()
            .zip(self.strong.iter_mut())
            .zip(self.differs.iter_mut())
            .zip(scaled.as_deref().unwrap_or(&self.background))
            .zip(&self.background_chroma)
            .zip(frame.bytes.chunks_exact(c.max(1)))
        {
            let p = match *px {
                [r, g, b, ..] => [r, g, b],
                _ => [0, 0, 0],
            };
            let d = i16::from(
                p[0].abs_diff(bg[0])
                    .max(p[1].abs_diff(bg[1]))
                    .max(p[2].abs_diff(bg[2])),
            );
            let d = if chroma_gain > 0.0 {
                // |p − (p·b̂) b̂|: the colour change a brightness change cannot explain.
                let (pf, bf) = (p.map(f32::from), bg.map(f32::from));
                let bb = (bf[0] * bf[0] + bf[1] * bf[1] + bf[2] * bf[2]).max(1.0);
                let t = (pf[0] * bf[0] + pf[1] * bf[1] + pf[2] * bf[2]) / bb;
                let o = [pf[0] - t * bf[0], pf[1] - t * bf[1], pf[2] - t * bf[2]];
                let orth = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
                d.max((chroma_gain * orth).min(255.0) as i16)
            } else {
                d
            };
            *m = u8::from(d > diff_low);
            *s = u8::from(d > diff_min);
            *df = *m;
            if *m == 1 {
                let sum = f32::from(p[0]) + f32::from(p[1]) + f32::from(p[2]);
                let (bsum, br, bgc) = *chroma;
                let ratio = sum / (bsum * gain);
                if (ratio_min..1.0).contains(&ratio) && sum > 0.0 {
                    let (r, g) = (f32::from(p[0]) / sum, f32::from(p[1]) / sum);
                    if (r - br).abs() <= chroma_max && (g - bgc).abs() <= chroma_max {
                        *m = 0;
                        *s = 0;
                    }
                }
            }
        }
    }
}
