//! Connected components of the mask, their merging and their boxes.

use super::WorkspaceDetector;
use crate::detect::boxes::BoxDetection;

impl WorkspaceDetector {
    /// Connected components (4-neighbour, union–find over the previous row) of `grown` when
    /// `merged` (fragments within the merge gap joined), else of `mask`: boxes in the pixel-centre
    /// convention, areas and strong pixels, over the pixels of `mask` only.
    pub(super) fn components(&mut self, merged: bool) -> Vec<Component> {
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
            let connect = if merged { &self.grown } else { &self.mask };
            // Rows without foreground (most of them) at memchr speed.
            if connect
                .get(y * w..(y + 1) * w)
                .is_none_or(|row| !row.contains(&1))
            {
                if let Some(row) = self.labels.get_mut(y * w..(y + 1) * w) {
                    row.fill(0);
                }
                continue;
            }
            for x in 0..w {
                let i = y * w + x;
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
            if self
                .labels
                .get(y * w..(y + 1) * w)
                .is_none_or(|row| row.iter().all(|&l| l == 0))
            {
                continue;
            }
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
    pub(super) fn trim_to_contact(&self, comp: &mut Component) {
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

    /// The contact search (`contact_search_px`) below `parts[k]`: its bottom row, moved down to
    /// the lowest row of the band under it that holds enough strong pixels no part holds (what the
    /// opening took, or a fragment too small to be an object of its own), when no row above that
    /// one is bare table. Pixels inside another part's box or a hand's are not
    /// counted.
    pub(super) fn contact_below(
        &self,
        k: usize,
        parts: &[Component],
        hands: &[BoxDetection],
    ) -> usize {
        let Some(comp) = parts.get(k) else {
            return 0;
        };
        let reach = self.options.contact_search_px;
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        let mut bottom = comp.max[1];
        if reach == 0 || bottom + 1 >= h {
            return bottom;
        }
        // The labels of every part's pixels (a fragment too small to be kept is not among them).
        let mut kept_labels: Vec<u32> = parts
            .iter()
            .flat_map(|p| std::iter::once(p.label).chain(p.members.iter().copied()))
            .collect();
        kept_labels.sort_unstable();
        let (x0, x1) = (comp.min[0], comp.max[0]);
        let need = ((x1 + 1 - x0) / 20).max(3);
        let elsewhere = |x: usize, y: usize| {
            parts.iter().enumerate().any(|(j, p)| {
                j != k && (p.min[0]..=p.max[0]).contains(&x) && (p.min[1]..=p.max[1]).contains(&y)
            }) || hands.iter().any(|hand| {
                let (fx, fy) = (x as f64, y as f64);
                let b = hand.bbox_xyxy_px;
                fx >= b[0] && fx <= b[2] && fy >= b[1] && fy <= b[3]
            })
        };
        for y in comp.max[1] + 1..=(comp.max[1] + reach).min(h - 1) {
            let (mut free, mut differs) = (0usize, 0usize);
            for x in x0..=x1 {
                let i = y * w + x;
                if elsewhere(x, y) {
                    continue;
                }
                differs += usize::from(self.differs.get(i) == Some(&1));
                let kept = self.mask.get(i) == Some(&1)
                    && self
                        .labels
                        .get(i)
                        .is_some_and(|l| kept_labels.binary_search(l).is_ok());
                free += usize::from(self.strong.get(i) == Some(&1) && !kept);
            }
            if differs == 0 {
                break;
            }
            if free >= need {
                bottom = y;
            }
        }
        bottom
    }

    /// The box of the pixels of `comp` outside `hole` (pixel-centre box), if any remain.
    pub(super) fn remainder(&self, comp: &Component, hole: &[f64; 4]) -> Option<Component> {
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
pub(super) fn merge_boxes(comps: Vec<Component>, gap: usize, inside_min: f64) -> Vec<Component> {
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

/// A connected component of the mask (or several merged): its box, inclusive pixel rows and
/// columns, and its counts.
#[derive(Debug, Clone)]
pub(super) struct Component {
    /// Its label in `labels` (its pixels', or the first fragment's when merged).
    pub(super) label: u32,
    /// Smallest column and row.
    pub(super) min: [usize; 2],
    /// Largest column and row.
    pub(super) max: [usize; 2],
    /// Pixels of the mask.
    pub(super) area_px: usize,
    /// Pixels of the strong foreground.
    pub(super) strong_px: usize,
    /// Labels of the fragments merged into it by their boxes.
    pub(super) members: Vec<u32>,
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

    pub(super) fn bbox(&self) -> [f64; 4] {
        [
            self.min[0] as f64 - 0.5,
            self.min[1] as f64 - 0.5,
            self.max[0] as f64 + 0.5,
            self.max[1] as f64 + 0.5,
        ]
    }
}
