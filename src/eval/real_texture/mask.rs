//! Binary-mask helpers of the scene builder: connected regions, reach from the border, and
//! square dilation, erosion and opening.

/// A connected region: its pixels (row-major indices) and its box `[x0, y0, x1, y1]` (inclusive).
pub(super) struct Region {
    pub(super) pixels: Vec<usize>,
    pub(super) bbox: [usize; 4],
}

/// Whether pixel `i` lies within `r` pixels (Chebyshev) of the region's box and its bottom half
/// rows' span (a cheap ring test: the box grown by `r`, less the box itself).
pub(super) fn near_comp(region: &Region, i: usize, w: usize, r: usize) -> bool {
    let (x, y) = (i % w, i / w);
    let [x0, y0, x1, y1] = region.bbox;
    let in_grown = x + r >= x0 && x <= x1 + r && y + r >= y0 && y <= y1 + r;
    let in_box = x >= x0 && x <= x1 && y >= y0 && y <= y1;
    in_grown && !in_box
}

/// The 4-connected regions of `mask`.
pub(super) fn components(mask: &[bool], w: usize, h: usize) -> Vec<Region> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask.get(start).copied().unwrap_or(false) || seen.get(start).copied().unwrap_or(true) {
            continue;
        }
        let mut region = Region {
            pixels: Vec::new(),
            bbox: [start % w, start / w, start % w, start / w],
        };
        if let Some(s) = seen.get_mut(start) {
            *s = true;
        }
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            region.pixels.push(i);
            region.bbox = [
                region.bbox[0].min(x),
                region.bbox[1].min(y),
                region.bbox[2].max(x),
                region.bbox[3].max(y),
            ];
            for n in neighbours4(i, w, h).into_iter().flatten() {
                if mask.get(n).copied().unwrap_or(false) && !seen.get(n).copied().unwrap_or(true) {
                    if let Some(s) = seen.get_mut(n) {
                        *s = true;
                    }
                    stack.push(n);
                }
            }
        }
        out.push(region);
    }
    out
}

/// The 4-neighbours of pixel `i` of a `w` × `h` image (`None` beyond its edges).
fn neighbours4(i: usize, w: usize, h: usize) -> [Option<usize>; 4] {
    let (x, y) = (i % w, i / w);
    [
        (x > 0).then(|| i - 1),
        (x + 1 < w).then_some(i + 1),
        (y > 0).then(|| i - w),
        (y + 1 < h).then_some(i + w),
    ]
}

/// The pixels not in `mask` reachable from the crop's border through pixels not in `mask`.
pub(super) fn reach_from_border(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
    let mut reached = vec![false; mask.len()];
    let mut stack: Vec<usize> = (0..mask.len())
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            (x == 0 || y == 0 || x + 1 == w || y + 1 == h) && !mask.get(i).copied().unwrap_or(true)
        })
        .collect();
    for &i in &stack {
        if let Some(r) = reached.get_mut(i) {
            *r = true;
        }
    }
    while let Some(i) = stack.pop() {
        for n in neighbours4(i, w, h).into_iter().flatten() {
            if !mask.get(n).copied().unwrap_or(true) && !reached.get(n).copied().unwrap_or(true) {
                if let Some(r) = reached.get_mut(n) {
                    *r = true;
                }
                stack.push(n);
            }
        }
    }
    reached
}

/// Dilation of a boolean image by a square of radius `r` (separable running counts).
pub(super) fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    morph(mask, w, h, r, false)
}

/// Erosion of a boolean image by a square of radius `r`; outside the image counts as set.
pub(super) fn erode(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    morph(mask, w, h, r, true)
}

pub(super) fn morph(mask: &[bool], w: usize, h: usize, r: usize, all: bool) -> Vec<bool> {
    let pass = |src: &[bool], stride: usize, len: usize, lines: usize, step: usize| {
        let mut out = vec![false; src.len()];
        for line in 0..lines {
            let at = |k: usize| line * step + k * stride;
            for k in 0..len {
                let lo = k.saturating_sub(r);
                let hi = (k + r).min(len - 1);
                let mut any = false;
                let mut every = true;
                for kk in lo..=hi {
                    let v = src.get(at(kk)).copied().unwrap_or(false);
                    any |= v;
                    every &= v;
                }
                if let Some(o) = out.get_mut(at(k)) {
                    *o = if all { every } else { any };
                }
            }
        }
        out
    };
    if w == 0 || h == 0 {
        return mask.to_vec();
    }
    let rows = pass(mask, 1, w, h, w);
    pass(&rows, w, h, w, 1)
}
