//! The no-weights detector: a background model of the fixed workspace. The operator captures the
//! empty table once; pixels that differ from it (and are not just darker, as a shadow is) are
//! foreground; an opening removes speckle; connected components above a minimum area become
//! object boxes. Hands found by a hand detector are cut out of the objects they hold and reported
//! on their own.

use super::boxes::{BoxDetection, PixelsError, PixelsRef};
use super::{DetectError, Detector};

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
            merge_gap_px: 6,
            seed_min_px: 20,
            chroma_gain: 0.0,
            merge_box_gap_px: 0,
            merge_inside_fraction: 0.0,
            contact_row_fraction: 0.0,
            exposure_compensation: false,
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
    fn foreground(&mut self, frame: &PixelsRef<'_>) {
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
        for (i, (((m, s), bg), chroma)) in self
            .mask
            .iter_mut()
            .zip(self.strong.iter_mut())
            .zip(scaled.as_deref().unwrap_or(&self.background))
            .zip(&self.background_chroma)
            .enumerate()
        {
            let p = match frame.bytes.get(i * c..i * c + 3) {
                Some(&[r, g, b]) => [r, g, b],
                _ => [0, 0, 0],
            };
            let d = p
                .iter()
                .zip(bg)
                .map(|(&a, &b)| (i16::from(a) - i16::from(b)).abs())
                .max()
                .unwrap_or(0);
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

    /// `grown` = `mask` dilated by a square of radius `r` (rows into `scratch`, then columns).
    fn grow(&mut self, r: usize) {
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        if r == 0 {
            self.grown.copy_from_slice(&self.mask);
            return;
        }
        for y in 0..h {
            let (Some(src), Some(dst)) = (
                self.mask.get(y * w..(y + 1) * w),
                self.scratch.get_mut(y * w..(y + 1) * w),
            ) else {
                continue;
            };
            sweep(src, dst, r, false);
        }
        for y in 0..h {
            let lo = y.saturating_sub(r);
            let hi = (y + r).min(h - 1);
            let Some(dst) = self.grown.get_mut(y * w..(y + 1) * w) else {
                continue;
            };
            if let Some(first) = self.scratch.get(lo * w..(lo + 1) * w) {
                dst.copy_from_slice(first);
            }
            for yy in lo + 1..=hi {
                if let Some(src) = self.scratch.get(yy * w..(yy + 1) * w) {
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d |= *s);
                }
            }
        }
    }

    /// Erosion then dilation with a square of radius `r`, separable (rows, then columns).
    fn open(&mut self) {
        let r = self.options.open_radius_px;
        if r == 0 {
            return;
        }
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        for keep_if_all in [true, false] {
            // Rows: mask → scratch.
            for y in 0..h {
                let (Some(src), Some(dst)) = (
                    self.mask.get(y * w..(y + 1) * w),
                    self.scratch.get_mut(y * w..(y + 1) * w),
                ) else {
                    continue;
                };
                sweep(src, dst, r, keep_if_all);
            }
            // Columns: scratch → mask, whole rows at a time (cache-friendly, vectorised): row y
            // is the AND (erosion) or OR (dilation) of rows y − r ..= y + r.
            for y in 0..h {
                let lo = y.saturating_sub(r);
                let hi = (y + r).min(h - 1);
                let Some(dst) = self.mask.get_mut(y * w..(y + 1) * w) else {
                    continue;
                };
                if let Some(first) = self.scratch.get(lo * w..(lo + 1) * w) {
                    dst.copy_from_slice(first);
                }
                for yy in lo + 1..=hi {
                    let Some(src) = self.scratch.get(yy * w..(yy + 1) * w) else {
                        continue;
                    };
                    if keep_if_all {
                        dst.iter_mut().zip(src).for_each(|(d, s)| *d &= *s);
                    } else {
                        dst.iter_mut().zip(src).for_each(|(d, s)| *d |= *s);
                    }
                }
            }
        }
    }

    /// Connected components (4-neighbour, union–find over the previous row) of `grown` when
    /// `merged` (fragments within the merge gap joined), else of `mask`: boxes in the pixel-centre
    /// convention, areas and strong pixels, over the pixels of `mask` only.
    fn components(&mut self, merged: bool) -> Vec<Component> {
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        let mut parent: Vec<u32> = vec![0];
        fn find(parent: &mut [u32], mut a: u32) -> u32 {
            while let Some(&p) = parent.get(a as usize) {
                if p == a {
                    break;
                }
                let grand = parent.get(p as usize).copied().unwrap_or(p);
                if let Some(slot) = parent.get_mut(a as usize) {
                    *slot = grand;
                }
                a = grand;
            }
            a
        }
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let connect = if merged { &self.grown } else { &self.mask };
                if connect.get(i) != Some(&1) {
                    if let Some(l) = self.labels.get_mut(i) {
                        *l = 0;
                    }
                    continue;
                }
                let left = if x > 0 {
                    self.labels.get(i - 1).copied().unwrap_or(0)
                } else {
                    0
                };
                let up = if y > 0 {
                    self.labels.get(i - w).copied().unwrap_or(0)
                } else {
                    0
                };
                let label = match (left, up) {
                    (0, 0) => {
                        let id = parent.len() as u32;
                        parent.push(id);
                        id
                    }
                    (l, 0) | (0, l) => l,
                    (l, u) => {
                        let (rl, ru) = (find(&mut parent, l), find(&mut parent, u));
                        if rl != ru {
                            let (lo, hi) = (rl.min(ru), rl.max(ru));
                            if let Some(slot) = parent.get_mut(hi as usize) {
                                *slot = lo;
                            }
                        }
                        l
                    }
                };
                if let Some(slot) = self.labels.get_mut(i) {
                    *slot = label;
                }
            }
        }
        // Resolve labels to roots and gather boxes.
        let roots: Vec<u32> = (0..parent.len() as u32)
            .map(|l| find(&mut parent, l))
            .collect();
        let mut comps: Vec<Option<Component>> = vec![None; parent.len()];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let Some(&l) = self.labels.get(i) else {
                    continue;
                };
                if l == 0 {
                    continue;
                }
                let in_mask = self.mask.get(i) == Some(&1);
                let root = if in_mask {
                    roots.get(l as usize).copied().unwrap_or(l)
                } else {
                    0
                };
                if let Some(slot) = self.labels.get_mut(i) {
                    *slot = root;
                }
                if !in_mask {
                    continue;
                }
                let strong = usize::from(self.strong.get(i) == Some(&1));
                if let Some(c) = comps.get_mut(root as usize) {
                    let c = c.get_or_insert(Component {
                        label: root,
                        min: [x, y],
                        max: [x, y],
                        area_px: 0,
                        strong_px: 0,
                        members: Vec::new(),
                    });
                    c.min = [c.min[0].min(x), c.min[1].min(y)];
                    c.max = [c.max[0].max(x), c.max[1].max(y)];
                    c.area_px += 1;
                    c.strong_px += strong;
                }
            }
        }
        comps.into_iter().flatten().collect()
    }

    /// Cut a thin tail (a shadow's or a reflection's edge) off the bottom of `comp`'s box: its
    /// bottom becomes the lowest row holding `contact_row_fraction` of its widest row's pixels.
    fn trim_to_contact(&self, comp: &mut Component) {
        let fraction = self.options.contact_row_fraction;
        if fraction <= 0.0 {
            return;
        }
        let w = self.width_px as usize;
        let rows: Vec<usize> = (comp.min[1]..=comp.max[1])
            .map(|y| {
                (comp.min[0]..=comp.max[0])
                    .filter(|&x| {
                        self.labels
                            .get(y * w + x)
                            .is_some_and(|&l| l == comp.label || comp.members.contains(&l))
                    })
                    .count()
            })
            .collect();
        let widest = rows.iter().copied().max().unwrap_or(0) as f64;
        if let Some(last) = rows
            .iter()
            .rposition(|&n| n as f64 >= fraction * widest && n >= 2)
        {
            comp.max[1] = comp.min[1] + last;
        }
    }

    /// The box of the pixels of `comp` outside `hole` (pixel-centre box), if any remain.
    fn remainder(&self, comp: &Component, hole: &[f64; 4]) -> Option<Component> {
        let w = self.width_px as usize;
        let mut out: Option<Component> = None;
        for y in comp.min[1]..=comp.max[1] {
            for x in comp.min[0]..=comp.max[0] {
                if !self
                    .labels
                    .get(y * w + x)
                    .is_some_and(|&l| l == comp.label || comp.members.contains(&l))
                {
                    continue;
                }
                let (fx, fy) = (x as f64, y as f64);
                if fx >= hole[0] && fx <= hole[2] && fy >= hole[1] && fy <= hole[3] {
                    continue;
                }
                let c = out.get_or_insert(Component {
                    label: comp.label,
                    members: comp.members.clone(),
                    min: [x, y],
                    max: [x, y],
                    area_px: 0,
                    strong_px: 0,
                });
                c.min = [c.min[0].min(x), c.min[1].min(y)];
                c.max = [c.max[0].max(x), c.max[1].max(y)];
                c.area_px += 1;
                c.strong_px += usize::from(self.strong.get(y * w + x) == Some(&1));
            }
        }
        out
    }
}

/// Components (20 px or more) whose boxes grown by `gap` overlap (`gap` > 0), or one of whose
/// boxes lies at least `inside_min` inside the other's (`inside_min` > 0), joined (their boxes and
/// counts; the pixels keep their own labels, listed in `members`).
fn merge_boxes(comps: Vec<Component>, gap: usize, inside_min: f64) -> Vec<Component> {
    if gap == 0 && inside_min <= 0.0 {
        return comps;
    }
    let (mut big, small): (Vec<Component>, Vec<Component>) =
        comps.into_iter().partition(|c| c.area_px >= 20);
    loop {
        let mut joined = false;
        let mut i = 0;
        while i < big.len() {
            let mut j = i + 1;
            while j < big.len() {
                let (Some(a), Some(b)) = (big.get(i), big.get(j)) else {
                    break;
                };
                let near = gap > 0
                    && a.min[0] <= b.max[0] + gap
                    && b.min[0] <= a.max[0] + gap
                    && a.min[1] <= b.max[1] + gap
                    && b.min[1] <= a.max[1] + gap;
                let near = near || (inside_min > 0.0 && a.inside(b).max(b.inside(a)) >= inside_min);
                if near {
                    let b = big.swap_remove(j);
                    if let Some(a) = big.get_mut(i) {
                        a.min = [a.min[0].min(b.min[0]), a.min[1].min(b.min[1])];
                        a.max = [a.max[0].max(b.max[0]), a.max[1].max(b.max[1])];
                        a.area_px += b.area_px;
                        a.strong_px += b.strong_px;
                        a.members.push(b.label);
                        a.members.extend(b.members);
                    }
                    joined = true;
                } else {
                    j += 1;
                }
            }
            i += 1;
        }
        if !joined {
            break;
        }
    }
    big.extend(small);
    big
}

#[derive(Debug, Clone)]
struct Component {
    label: u32,
    min: [usize; 2],
    max: [usize; 2],
    area_px: usize,
    /// Pixels of the strong foreground.
    strong_px: usize,
    /// Labels of the fragments merged into it by their boxes.
    members: Vec<u32>,
}

impl Component {
    /// The fraction of this box's pixels inside `other`'s box.
    fn inside(&self, other: &Self) -> f64 {
        let span = |lo: usize, hi: usize, olo: usize, ohi: usize| {
            (hi.min(ohi) + 1).saturating_sub(lo.max(olo))
        };
        let common = span(self.min[0], self.max[0], other.min[0], other.max[0])
            * span(self.min[1], self.max[1], other.min[1], other.max[1]);
        let area = (self.max[0] + 1 - self.min[0]) * (self.max[1] + 1 - self.min[1]);
        common as f64 / area.max(1) as f64
    }

    fn bbox(&self) -> [f64; 4] {
        [
            self.min[0] as f64 - 0.5,
            self.min[1] as f64 - 0.5,
            self.max[0] as f64 + 0.5,
            self.max[1] as f64 + 0.5,
        ]
    }
}

/// 1D erosion (`all`) or dilation (any) of a 0/1 row with a window of radius `r`, using a running
/// count of ones.
fn sweep(src: &[u8], dst: &mut [u8], r: usize, all: bool) {
    let n = src.len();
    let mut ones: usize = src.iter().take(r.min(n)).map(|&v| usize::from(v)).sum();
    for (i, d) in dst.iter_mut().enumerate() {
        if let Some(&v) = src.get(i + r) {
            ones += usize::from(v);
        }
        if i > r
            && let Some(&v) = src.get(i - r - 1)
        {
            ones -= usize::from(v);
        }
        let window = (i + r).min(n - 1) + 1 - i.saturating_sub(r);
        *d = u8::from(if all { ones == window } else { ones > 0 });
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
        self.open();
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
        let mut out = hands.clone();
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
            let box_area = (part.max[0] + 1 - part.min[0]) * (part.max[1] + 1 - part.min[1]);
            // The fill of the box, lowered where the object stands out only weakly (an object the
            // colour of the table is reported, with a low score, rather than invented or lost).
            let fill = part.area_px as f64 / box_area.max(1) as f64;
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
mod tests {
    use super::*;

    #[test]
    fn sweep_erodes_and_dilates() {
        let src = [0, 1, 1, 1, 0, 1, 0, 0];
        let mut dst = [0; 8];
        sweep(&src, &mut dst, 1, true);
        assert_eq!(dst, [0, 0, 1, 0, 0, 0, 0, 0]);
        sweep(&src, &mut dst, 1, false);
        assert_eq!(dst, [1, 1, 1, 1, 1, 1, 1, 0]);
    }
}
