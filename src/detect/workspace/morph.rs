//! The mask's morphology: the opening (and what reconstruction gives back of it) and the growing
//! that merges fragments.

use super::WorkspaceDetector;

impl WorkspaceDetector {
    /// `grown` = `mask` dilated by a square of radius `r` (rows into `scratch`, then columns).
    pub(super) fn grow(&mut self, r: usize) {
        if r == 0 {
            self.grown.copy_from_slice(&self.mask);
            return;
        }
        let w = self.width_px as usize;
        rows(&self.mask, &mut self.scratch, w, r, false);
        columns(&self.scratch, &mut self.grown, w, r, false);
    }

    /// Erosion then dilation of `mask` with a square of radius `open_radius_px` (0: none).
    pub(super) fn open(&mut self) {
        self.morph_in_place(self.options.open_radius_px, [true, false]);
    }

    /// Dilation then erosion of `mask` with a square of radius `close_radius_px` (0: none), the
    /// gaps filled only with pixels that differ from the background (`differs`: what the shadow
    /// test took), never with bare table.
    pub(super) fn close(&mut self) {
        if self.options.close_radius_px > 0 {
            self.morph_in_place(self.options.close_radius_px, [false, true]);
            combine(&mut self.mask, &self.differs, true);
        }
    }

    /// `mask` eroded (`true`) or dilated (`false`) with a square of radius `r`, in `order`,
    /// separable (rows into `scratch`, then columns back).
    fn morph_in_place(&mut self, r: usize, order: [bool; 2]) {
        if r == 0 {
            return;
        }
        let w = self.width_px as usize;
        for keep_if_all in order {
            rows(&self.mask, &mut self.scratch, w, r, keep_if_all);
            columns(&self.scratch, &mut self.mask, w, r, keep_if_all);
        }
    }

    /// Restore the pixels of `raw` that the opening removed from `mask` where they are
    /// 8-connected to `mask`, through removed pixels, within `steps` steps (breadth first).
    pub(super) fn reconstruct(&mut self, steps: usize) {
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        // Step 1: removed pixels touching what was kept (collected first, then set).
        let mut frontier: Vec<usize> = Vec::new();
        for y in 0..h {
            let (Some(raw), Some(kept)) = (
                self.raw.get(y * w..(y + 1) * w),
                self.mask.get(y * w..(y + 1) * w),
            ) else {
                continue;
            };
            if raw == kept {
                continue;
            }
            for (x, (&r, &k)) in raw.iter().zip(kept).enumerate() {
                if r == 1 && k == 0 && self.touches_mask(x, y) {
                    frontier.push(y * w + x);
                }
            }
        }
        let mut next = Vec::new();
        for step in 0..steps {
            for &i in &frontier {
                if let Some(m) = self.mask.get_mut(i) {
                    *m = 1;
                }
            }
            if step + 1 == steps {
                break;
            }
            next.clear();
            for &i in &frontier {
                let (x, y) = (i % w, i / w);
                for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                    for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                        let j = yy * w + xx;
                        if self.raw.get(j) == Some(&1) && self.mask.get(j) == Some(&0) {
                            // Marked at once so that it is queued once.
                            if let Some(m) = self.mask.get_mut(j) {
                                *m = 2;
                            }
                            next.push(j);
                        }
                    }
                }
            }
            std::mem::swap(&mut frontier, &mut next);
            if frontier.is_empty() {
                break;
            }
        }
    }

    /// Whether a pixel of `mask` (kept by the opening) is among the 8 neighbours of (`x`, `y`).
    fn touches_mask(&self, x: usize, y: usize) -> bool {
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        (y.saturating_sub(1)..=(y + 1).min(h - 1)).any(|yy| {
            (x.saturating_sub(1)..=(x + 1).min(w - 1))
                .any(|xx| self.mask.get(yy * w + xx) == Some(&1))
        })
    }
}

/// Each row of `src` (rows `w` wide) swept into `dst`: see [`sweep`].
fn rows(src: &[u8], dst: &mut [u8], w: usize, r: usize, all: bool) {
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        sweep(s, d, r, all);
    }
}

/// The columns' pass: row y of `dst` is the AND (`all`, erosion) or OR (dilation) of rows
/// y − r ..= y + r of `src` (clipped at the image's ends), whole rows at a time (cache-friendly,
/// vectorised).
fn columns(src: &[u8], dst: &mut [u8], w: usize, r: usize, all: bool) {
    let h = src.len() / w.max(1);
    for (y, d) in dst.chunks_exact_mut(w).enumerate() {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h.saturating_sub(1));
        if let Some(first) = src.get(lo * w..(lo + 1) * w) {
            d.copy_from_slice(first);
        }
        for s in (lo + 1..=hi).filter_map(|yy| src.get(yy * w..(yy + 1) * w)) {
            combine(d, s, all);
        }
    }
}

/// `dst[i] &= src[i]` (`all`) or `dst[i] |= src[i]`.
fn combine(dst: &mut [u8], src: &[u8], all: bool) {
    if all {
        dst.iter_mut().zip(src).for_each(|(d, s)| *d &= *s);
    } else {
        dst.iter_mut().zip(src).for_each(|(d, s)| *d |= *s);
    }
}

/// 1D erosion (`all`) or dilation (any) of a 0/1 row with a window of radius `r` (clipped at the
/// row's ends): the AND or OR of the row shifted by −r ..= r, whole slices at a time (vectorised).
pub(super) fn sweep(src: &[u8], dst: &mut [u8], r: usize, all: bool) {
    dst.copy_from_slice(src);
    let n = src.len();
    for k in 1..=r.min(n.saturating_sub(1)) {
        // dst[i] op= src[i − k] (i ≥ k), then dst[i] op= src[i + k] (i < n − k).
        if let (Some(d), Some(s)) = (dst.get_mut(k..), src.get(..n - k)) {
            combine(d, s, all);
        }
        if let (Some(d), Some(s)) = (dst.get_mut(..n - k), src.get(k..)) {
            combine(d, s, all);
        }
    }
}
