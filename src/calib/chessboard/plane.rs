//! A float image with clamped sampling and a separable Gaussian blur.

use super::GrayView;

/// Float image with clamped (border-replicating) access.
pub(super) struct Plane {
    pub(super) w: usize,
    pub(super) h: usize,
    pub(super) d: Vec<f32>,
}

impl Plane {
    pub(super) fn from_view(img: GrayView<'_>) -> Self {
        Self {
            w: img.width,
            h: img.height,
            d: img.data.iter().map(|v| f32::from(*v)).collect(),
        }
    }

    pub(super) fn row(&self, y: usize) -> &[f32] {
        self.d.get(y * self.w..(y + 1) * self.w).unwrap_or(&[])
    }

    pub(super) fn at(&self, x: usize, y: usize) -> f32 {
        self.d.get(y * self.w + x).copied().unwrap_or(0.0)
    }

    /// Bilinear sample at (x, y), borders replicated (as `getRectSubPix`).
    pub(super) fn sample(&self, x: f64, y: f64) -> f64 {
        let xc = x.clamp(0.0, (self.w - 1) as f64);
        let yc = y.clamp(0.0, (self.h - 1) as f64);
        let (x0, y0) = (xc.floor() as usize, yc.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (ax, ay) = (xc - x0 as f64, yc - y0 as f64);
        let top = f64::from(self.at(x0, y0)) * (1.0 - ax) + f64::from(self.at(x1, y0)) * ax;
        let bot = f64::from(self.at(x0, y1)) * (1.0 - ax) + f64::from(self.at(x1, y1)) * ax;
        top * (1.0 - ay) + bot * ay
    }

    /// Separable Gaussian blur with replicated borders.
    pub(super) fn blurred(&self, sigma: f64) -> Self {
        let r = (3.0 * sigma).ceil() as usize;
        let kern: Vec<f32> = {
            let k: Vec<f64> = (0..=2 * r)
                .map(|i| (-((i as f64 - r as f64).powi(2)) / (2.0 * sigma * sigma)).exp())
                .collect();
            let s: f64 = k.iter().sum();
            k.iter().map(|v| (v / s) as f32).collect()
        };
        let mut tmp = vec![0.0_f32; self.d.len()];
        for (y, out) in tmp.chunks_exact_mut(self.w).enumerate() {
            for (i, k) in kern.iter().enumerate() {
                let yy = (y + i).saturating_sub(r).min(self.h - 1);
                out.iter_mut()
                    .zip(self.row(yy))
                    .for_each(|(o, s)| *o += k * s);
            }
        }
        let mut out = vec![0.0_f32; self.d.len()];
        let mut pad = vec![0.0_f32; self.w + 2 * r];
        for (src, dst) in tmp.chunks_exact(self.w).zip(out.chunks_exact_mut(self.w)) {
            let first = src.first().copied().unwrap_or(0.0);
            let last = src.last().copied().unwrap_or(0.0);
            for (i, p) in pad.iter_mut().enumerate() {
                *p = if i < r {
                    first
                } else {
                    src.get(i - r).copied().unwrap_or(last)
                };
            }
            for (win, o) in pad.windows(2 * r + 1).zip(dst.iter_mut()) {
                *o = win.iter().zip(&kern).map(|(a, b)| a * b).sum();
            }
        }
        Self {
            w: self.w,
            h: self.h,
            d: out,
        }
    }
}
