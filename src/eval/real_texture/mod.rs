//! Real-texture scenes for the workspace detector: real objects cut out of real RGB-D frames by
//! their height above the fitted table, laid with a soft contact shadow on bare table of *other*
//! frames, whose own image is the empty workspace (the detector's background).
//!
//! Per frame ([`load_real_frame`]): the table plane and its surface ([`find_table`]) from the
//! sensor's points; every pixel's height above that plane; the objects (4-connected regions
//! 10 mm–45 cm above the table, closed by one pixel, depth holes inside them filled, standing on the
//! table and clear of the image border) cut out as [`Cutout`]s; and the bare table (the table's
//! surface at least 8 px from anything above it).
//!
//! Per scene ([`build_scenes`]): a background frame, and two to four cut-outs of other frames,
//! rescaled to its resolution (± 15 %), mirrored at random, placed where their lowest rows and
//! their shadow lie on bare table and clear of one another; the shadow darkens the table under the
//! object's base (a blurred, shifted copy of its bottom rows); the object's border pixels are
//! blended half with the table (anti-aliasing); the whole frame gets a gain of ± 2 % and sensor
//! noise. The ground truth is each pasted object's mask: its box and its lowest row.

use std::path::Path;

use image::RgbImage;

mod mask;
mod peel;

use mask::{components, dilate, erode, near_comp, reach_from_border};
use peel::{Fringe, peel_fringe};

use super::error::EvalError;
use super::read_camera_and_depth;
use super::rgbd::find_table;
use crate::solver::vec3::dot;
use crate::synth::rng::Rng;

/// An object cut out of a frame: its pixels and mask, cropped to its box.
#[derive(Debug, Clone, PartialEq)]
pub struct Cutout {
    /// The frame it came from (`<source>/<frame>`).
    pub source: String,
    /// Width of the crop, pixels.
    pub width_px: u32,
    /// Height of the crop, pixels.
    pub height_px: u32,
    /// Colours, row-major.
    pub rgb: Vec<[u8; 3]>,
    /// Which pixels of the crop are the object, row-major.
    pub mask: Vec<bool>,
}

/// A real frame readied for scenes: its image, its bare table and its objects.
#[derive(Debug, Clone)]
pub struct RealFrame {
    /// `<source>/<frame>`.
    pub name: String,
    /// The colour image.
    pub image: RgbImage,
    /// The table's surface (row-major, one per pixel).
    pub table: Vec<bool>,
    /// Bare table: the surface at least 8 px from anything above it.
    pub bare: Vec<bool>,
    /// The objects standing on the table.
    pub cutouts: Vec<Cutout>,
}

/// One object laid into a scene: the ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct PastedObject {
    /// The frame the object was cut from.
    pub source: String,
    /// The mask's box, pixel-centre convention (pixel `x` spans `x − 0.5 ..= x + 0.5`), pixels.
    pub bbox_xyxy_px: [f64; 4],
    /// The mask's lowest row (the contact with the table), pixels.
    pub lowest_row_px: u32,
    /// Mask pixels.
    pub area_px: usize,
    /// The mask, as row-major pixel indices of the scene.
    pub pixels: Vec<usize>,
}

/// A scene: the empty workspace, the frame with the objects laid into it, and the truth.
#[derive(Debug, Clone)]
pub struct RealScene {
    /// `scene-<n> on <background frame>`.
    pub name: String,
    /// The empty workspace (the background frame's own image).
    pub background: RgbImage,
    /// The same with the objects laid into it.
    pub frame: RgbImage,
    /// What was laid.
    pub objects: Vec<PastedObject>,
}

/// How scenes are made.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOptions {
    /// Scenes to make (backgrounds taken in turn).
    pub scenes: usize,
    /// Fewest and most objects per scene.
    pub objects_per_scene: [usize; 2],
    /// Sensor noise added to the frame, σ in grey levels.
    pub noise_sigma: f64,
    /// Weakest and strongest shadow (fraction of the table's brightness taken at its core).
    pub shadow_strength: [f64; 2],
    /// Seed.
    pub seed: u64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            scenes: 48,
            objects_per_scene: [2, 4],
            noise_sigma: 1.5,
            shadow_strength: [0.2, 0.55],
            seed: 1,
        }
    }
}

/// Height above the table counted as an object, metres.
const OBJECT_MIN_M: f64 = 0.010;
/// Tallest object, metres.
const OBJECT_MAX_M: f64 = 0.45;

/// Read a frame folder (`color.png`, `depth.png`, `camera.json`) and cut its objects out.
///
/// # Errors
/// An unreadable file ([`EvalError::Read`], [`EvalError::Camera`], [`EvalError::Depth`],
/// [`EvalError::Color`]), sizes that disagree ([`EvalError::SizeMismatch`]), no table
/// ([`EvalError::NoTable`]).
pub fn load_real_frame(dir: &Path, name: &str, seed: u64) -> Result<RealFrame, EvalError> {
    let (camera, depth) = read_camera_and_depth(dir)?;
    let image = image::open(dir.join("color.png"))
        .map_err(|cause| EvalError::Color {
            dir: dir.to_path_buf(),
            cause,
        })?
        .to_rgb8();
    let (w, h) = (camera.width_px, camera.height_px);
    for size in [
        [depth.width(), depth.height()],
        [image.width(), image.height()],
    ] {
        if size != [w, h] {
            return Err(EvalError::SizeMismatch {
                dir: dir.to_path_buf(),
                depth_px: size,
                camera_px: [w, h],
            });
        }
    }
    let (wu, hu) = (w as usize, h as usize);
    let point = |u: u32, v: u32, d: f64| {
        [
            (f64::from(u) - camera.cx_px) / camera.fx_px * d,
            (f64::from(v) - camera.cy_px) / camera.fy_px * d,
            d,
        ]
    };
    // The plane from every second pixel each way, as `eval rgbd` fits it.
    let grid_w = w.div_ceil(2) as usize;
    let mut cells = vec![None; grid_w * h.div_ceil(2) as usize];
    let mut points = Vec::new();
    let mut grid_pixel = Vec::new();
    for (u, v, p) in depth.enumerate_pixels() {
        if u % 2 != 0 || v % 2 != 0 || p.0[0] == 0 {
            continue;
        }
        if let Some(c) = cells.get_mut((v / 2) as usize * grid_w + (u / 2) as usize) {
            *c = Some(points.len());
        }
        points.push(point(u, v, f64::from(p.0[0]) * camera.depth_unit_m));
        grid_pixel.push((u as usize, v as usize));
    }
    let mut rng = Rng::new(seed);
    let (plane, region) =
        find_table(&points, &cells, grid_w, &mut rng).ok_or_else(|| EvalError::NoTable {
            dir: dir.to_path_buf(),
        })?;
    // The table's surface at full resolution (each grid cell covers 2 × 2 pixels), closed over
    // the sensor's scattered holes.
    let mut table = vec![false; wu * hu];
    for &i in &region {
        if let Some(&(u, v)) = grid_pixel.get(i) {
            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                if u + du < wu
                    && v + dv < hu
                    && let Some(t) = table.get_mut((v + dv) * wu + u + du)
                {
                    *t = true;
                }
            }
        }
    }
    let table = erode(&dilate(&table, wu, hu, 3), wu, hu, 3);
    // Heights above the plane; `None` where the sensor had no reading.
    let height: Vec<Option<f64>> = depth
        .pixels()
        .enumerate()
        .map(|(i, p)| {
            (p.0[0] != 0).then(|| {
                let (u, v) = ((i % wu) as u32, (i / wu) as u32);
                let x = point(u, v, f64::from(p.0[0]) * camera.depth_unit_m);
                dot(plane.normal, x) + plane.height_m
            })
        })
        .collect();
    let above: Vec<bool> = height
        .iter()
        .map(|h| h.is_some_and(|h| (OBJECT_MIN_M..OBJECT_MAX_M).contains(&h)))
        .collect();
    let near_object = dilate(
        &height
            .iter()
            .map(|h| h.is_some_and(|h| h > 0.006))
            .collect::<Vec<_>>(),
        wu,
        hu,
        8,
    );
    let bare: Vec<bool> = table
        .iter()
        .zip(&near_object)
        .map(|(&t, &n)| t && !n)
        .collect();
    let closed = erode(&dilate(&above, wu, hu, 1), wu, hu, 1);
    let table_near = dilate(&table, wu, hu, 4);
    let mut cutouts = Vec::new();
    for comp in components(&closed, wu, hu) {
        let [x0, y0, x1, y1] = comp.bbox;
        let area_max = wu * hu / 8;
        if comp.pixels.len() < 400
            || comp.pixels.len() > area_max
            || x0 < 3
            || y0 < 3
            || x1 + 3 >= wu
            || y1 + 3 >= hu
        {
            continue;
        }
        // Standing on the table: the rows just below its lowest pixels are table.
        let mut below = (0usize, 0usize);
        for &i in &comp.pixels {
            if i / wu + 6 < hu && !closed.get(i + wu).copied().unwrap_or(true) {
                below.0 += 1;
                below.1 += usize::from(table_near.get(i + 6 * wu).copied().unwrap_or(false));
            }
        }
        if below.0 == 0 || (below.1 as f64) < 0.5 * below.0 as f64 {
            continue;
        }
        // An object rather than a sliver of a depth edge: it stands 25 mm or more above the table,
        // fills a quarter of its box or more, is 12 px or more each way, and is mostly ringed by
        // table.
        let tallest = comp
            .pixels
            .iter()
            .filter_map(|&i| height.get(i).copied().flatten())
            .fold(0.0, f64::max);
        let (bw, bh) = (x1 + 1 - x0, y1 + 1 - y0);
        if tallest < 0.025 || comp.pixels.len() * 4 < bw * bh || bw < 12 || bh < 12 {
            continue;
        }
        let (mut ring, mut ring_table) = (0usize, 0usize);
        let mut ring_rgb: [Vec<u8>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        for y in y0.saturating_sub(6)..(y1 + 7).min(hu) {
            for x in x0.saturating_sub(6)..(x1 + 7).min(wu) {
                let i = y * wu + x;
                if closed.get(i).copied().unwrap_or(true) || !near_comp(&comp, i, wu, 6) {
                    continue;
                }
                ring += 1;
                if table_near.get(i).copied().unwrap_or(false) {
                    ring_table += 1;
                    if let Some(p) = image.get_pixel_checked(x as u32, y as u32) {
                        for (k, v) in ring_rgb.iter_mut().enumerate() {
                            v.push(p.0.get(k).copied().unwrap_or(0));
                        }
                    }
                }
            }
        }
        if ring == 0 || (ring_table as f64) < 0.5 * ring as f64 {
            continue;
        }
        let (cw, ch) = (x1 + 1 - x0, y1 + 1 - y0);
        let mut mask = vec![false; cw * ch];
        for &i in &comp.pixels {
            if let Some(m) = mask.get_mut((i / wu - y0) * cw + i % wu - x0) {
                *m = true;
            }
        }
        // Holes inside the object where the sensor had no reading or saw it above the table.
        let outside = reach_from_border(&mask, cw, ch);
        for (j, m) in mask.iter_mut().enumerate() {
            let i = (y0 + j / cw) * wu + x0 + j % cw;
            let unknown_or_up = height.get(i).copied().flatten().is_none_or(|h| h > 0.005);
            if !*m && !outside.get(j).copied().unwrap_or(true) && unknown_or_up {
                *m = true;
            }
        }
        // The depth's silhouette overshoots the colour's at depth edges (flying pixels, and the
        // two sensors' offset): peel the fringe of table around the object, so that the cut-out
        // holds the object, not its table.
        let table_rgb = ring_rgb.map(|mut v| {
            v.sort_unstable();
            v.get(v.len() / 2).copied().unwrap_or(0)
        });
        peel_fringe(
            &mut mask,
            &Fringe {
                image: &image,
                closed: &closed,
                table_near: &table_near,
                origin: [x0, y0],
                size: [cw, ch],
                table_rgb,
            },
        );
        if mask.iter().filter(|&&m| m).count() < 300 {
            continue;
        }
        let rgb = (0..cw * ch)
            .map(|j| {
                let (x, y) = ((x0 + j % cw) as u32, (y0 + j / cw) as u32);
                image.get_pixel_checked(x, y).map_or([0; 3], |p| p.0)
            })
            .collect();
        cutouts.push(Cutout {
            source: name.to_owned(),
            width_px: cw as u32,
            height_px: ch as u32,
            rgb,
            mask,
        });
    }
    Ok(RealFrame {
        name: name.to_owned(),
        image,
        table,
        bare,
        cutouts,
    })
}

/// A cut-out rescaled by `factor` (nearest neighbour) and mirrored if asked.
fn resample(c: &Cutout, factor: f64, mirror: bool) -> Cutout {
    let w = ((f64::from(c.width_px) * factor).round() as u32).max(1);
    let h = ((f64::from(c.height_px) * factor).round() as u32).max(1);
    let (sw, sh) = (c.width_px as usize, c.height_px as usize);
    let mut rgb = Vec::with_capacity((w * h) as usize);
    let mut mask = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let sx = ((f64::from(x) + 0.5) / factor) as usize;
            let sy = ((f64::from(y) + 0.5) / factor) as usize;
            let sx = sx.min(sw - 1);
            let sx = if mirror { sw - 1 - sx } else { sx };
            let j = sy.min(sh - 1) * sw + sx;
            rgb.push(c.rgb.get(j).copied().unwrap_or([0; 3]));
            mask.push(c.mask.get(j).copied().unwrap_or(false));
        }
    }
    Cutout {
        source: c.source.clone(),
        width_px: w,
        height_px: h,
        rgb,
        mask,
    }
}

/// Scenes from `frames` (each frame a background in turn, with cut-outs of the others).
pub fn build_scenes(frames: &[RealFrame], options: &SceneOptions) -> Vec<RealScene> {
    let mut rng = Rng::new(options.seed);
    let mut scenes = Vec::new();
    if frames.len() < 2 {
        return scenes;
    }
    for n in 0..options.scenes {
        let Some(bg) = frames.get(n % frames.len()) else {
            continue;
        };
        let others: Vec<&Cutout> = frames
            .iter()
            .filter(|f| f.name != bg.name)
            .flat_map(|f| &f.cutouts)
            .collect();
        if others.is_empty() {
            continue;
        }
        let [lo, hi] = options.objects_per_scene;
        let want = lo + (rng.next_u64() % (hi.saturating_sub(lo) as u64 + 1)) as usize;
        if let Some(scene) = build_scene(bg, &others, want, n, options, &mut rng) {
            scenes.push(scene);
        }
    }
    scenes
}

/// One scene on `bg` with up to `want` of `cutouts`.
fn build_scene(
    bg: &RealFrame,
    cutouts: &[&Cutout],
    want: usize,
    n: usize,
    options: &SceneOptions,
    rng: &mut Rng,
) -> Option<RealScene> {
    let (w, h) = (bg.image.width() as usize, bg.image.height() as usize);
    let mut frame = bg.image.clone();
    let mut taken = vec![false; w * h];
    let mut objects = Vec::new();
    let resolution = w as f64 / 640.0;
    for _ in 0..want * 40 {
        if objects.len() >= want {
            break;
        }
        let pick = cutouts.get((rng.next_u64() % cutouts.len() as u64) as usize)?;
        let c = resample(
            pick,
            resolution * rng.range(0.85, 1.15),
            rng.uniform() < 0.5,
        );
        let (cw, ch) = (c.width_px as usize, c.height_px as usize);
        if cw + 8 >= w || ch + 8 >= h {
            continue;
        }
        let x0 = 4 + (rng.next_u64() % (w - cw - 8) as u64) as usize;
        let y0 = 4 + (rng.next_u64() % (h - ch - 8) as u64) as usize;
        let lowest = (0..ch)
            .rev()
            .find(|&y| (0..cw).any(|x| c.mask.get(y * cw + x).copied().unwrap_or(false)))?;
        let band = (0.2 * ch as f64).max(4.0) as usize;
        // The contact band and the shadow on bare table, the whole object mostly over the table,
        // nothing under what was laid before.
        let (mut on_table, mut total, mut band_ok) = (0usize, 0usize, true);
        for (j, _) in c.mask.iter().enumerate().filter(|(_, m)| **m) {
            let (x, y) = (x0 + j % cw, y0 + j / cw);
            let i = y * w + x;
            total += 1;
            on_table += usize::from(bg.table.get(i).copied().unwrap_or(false));
            if taken.get(i).copied().unwrap_or(true) {
                band_ok = false;
            }
            if j / cw + band > lowest {
                // Bare below and around the contact.
                for (dx, dy) in [(0i64, 0i64), (0, 8), (-8, 4), (8, 4)] {
                    let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                    let ok = xx >= 0
                        && yy >= 0
                        && (xx as usize) < w
                        && (yy as usize) < h
                        && bg
                            .bare
                            .get(yy as usize * w + xx as usize)
                            .copied()
                            .unwrap_or(false);
                    band_ok &= ok;
                }
            }
        }
        if !band_ok || total == 0 || (on_table as f64) < 0.6 * total as f64 {
            continue;
        }
        let mut pixels = lay(&mut frame, &c, [x0, y0], band, lowest, options, rng);
        pixels.sort_unstable();
        for &i in &pixels {
            let (x, y) = (i % w, i / w);
            for yy in y.saturating_sub(12)..(y + 13).min(h) {
                for xx in x.saturating_sub(12)..(x + 13).min(w) {
                    if let Some(t) = taken.get_mut(yy * w + xx) {
                        *t = true;
                    }
                }
            }
        }
        let (mut bx, mut by) = ([usize::MAX, 0], [usize::MAX, 0]);
        for &i in &pixels {
            bx = [bx[0].min(i % w), bx[1].max(i % w)];
            by = [by[0].min(i / w), by[1].max(i / w)];
        }
        objects.push(PastedObject {
            source: c.source.clone(),
            bbox_xyxy_px: [
                bx[0] as f64 - 0.5,
                by[0] as f64 - 0.5,
                bx[1] as f64 + 0.5,
                by[1] as f64 + 0.5,
            ],
            lowest_row_px: by[1] as u32,
            area_px: pixels.len(),
            pixels,
        });
    }
    if objects.is_empty() {
        return None;
    }
    // Exposure drift and sensor noise between the background's capture and this frame.
    let gain = rng.range(0.98, 1.02);
    for p in frame.pixels_mut() {
        for ch in &mut p.0 {
            let v = f64::from(*ch) * gain + options.noise_sigma * rng.gaussian();
            *ch = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    Some(RealScene {
        name: format!("scene-{n:03} on {}", bg.name),
        background: bg.image.clone(),
        frame,
        objects,
    })
}

/// Lay `c` at `at` into `frame` with its contact shadow; returns the mask's scene pixels.
fn lay(
    frame: &mut RgbImage,
    c: &Cutout,
    at: [usize; 2],
    band: usize,
    lowest: usize,
    options: &SceneOptions,
    rng: &mut Rng,
) -> Vec<usize> {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let (cw, ch) = (c.width_px as usize, c.height_px as usize);
    // The shadow: the bottom band of the mask, shifted and grown, blurred, on a padded canvas.
    let pad = 24usize;
    let (pw, ph) = (cw + 2 * pad, ch + 2 * pad);
    let shift_x = rng.range(-0.12, 0.12) * cw as f64;
    let shift_y = rng.range(0.0, 4.0);
    let mut source = vec![false; pw * ph];
    for (j, _) in c.mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (j % cw, j / cw);
        if y + band <= lowest {
            continue;
        }
        let sx = x as f64 + pad as f64 + shift_x;
        let sy = y as f64 + pad as f64 + shift_y;
        if sx >= 0.0
            && sy >= 0.0
            && (sx as usize) < pw
            && (sy as usize) < ph
            && let Some(s) = source.get_mut(sy as usize * pw + sx as usize)
        {
            *s = true;
        }
    }
    let grown = dilate(&source, pw, ph, rng.range(3.0, 8.0) as usize);
    let mut weight: Vec<f64> = grown.iter().map(|&g| f64::from(u8::from(g))).collect();
    let blur = rng.range(3.0, 7.0) as usize;
    for _ in 0..2 {
        weight = box_blur(&weight, pw, ph, blur);
    }
    let strength = rng.range(options.shadow_strength[0], options.shadow_strength[1]);
    for (j, wgt) in weight.iter().enumerate() {
        let (x, y) = ((j % pw) as i64, (j / pw) as i64);
        let (fx, fy) = (at[0] as i64 + x - pad as i64, at[1] as i64 + y - pad as i64);
        if fx < 0 || fy < 0 || fx as usize >= w || fy as usize >= h || *wgt <= 0.0 {
            continue;
        }
        let (cx, cy) = (x - pad as i64, y - pad as i64);
        let inside = cx >= 0
            && cy >= 0
            && (cx as usize) < cw
            && (cy as usize) < ch
            && c.mask
                .get(cy as usize * cw + cx as usize)
                .copied()
                .unwrap_or(false);
        if inside {
            continue;
        }
        if let Some(p) = frame.get_pixel_mut_checked(fx as u32, fy as u32) {
            let f = 1.0 - strength * wgt.min(1.0);
            p.0 = p.0.map(|v| (f64::from(v) * f).round() as u8);
        }
    }
    // The object; its border pixels half table (anti-aliasing).
    let mut pixels = Vec::new();
    for (j, _) in c.mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (j % cw, j / cw);
        let border = [
            (x > 0).then(|| j - 1),
            (x + 1 < cw).then_some(j + 1),
            (y > 0).then(|| j - cw),
            (y + 1 < ch).then_some(j + cw),
        ]
        .iter()
        .any(|n| n.is_none_or(|n| !c.mask.get(n).copied().unwrap_or(false)));
        let (fx, fy) = (at[0] + x, at[1] + y);
        let Some(p) = frame.get_pixel_mut_checked(fx as u32, fy as u32) else {
            continue;
        };
        let o = c.rgb.get(j).copied().unwrap_or([0; 3]);
        p.0 = if border {
            let q = p.0;
            let half = |a: u8, b: u8| ((u16::from(a) + u16::from(b)) / 2) as u8;
            [half(o[0], q[0]), half(o[1], q[1]), half(o[2], q[2])]
        } else {
            o
        };
        pixels.push(fy * w + fx);
    }
    pixels
}

/// A box blur of radius `r` (rows then columns), edges clamped.
fn box_blur(src: &[f64], w: usize, h: usize, r: usize) -> Vec<f64> {
    let pass = |src: &[f64], stride: usize, len: usize, lines: usize, step: usize| {
        let mut out = vec![0.0; src.len()];
        for line in 0..lines {
            let at = |k: usize| line * step + k * stride;
            for k in 0..len {
                let lo = k.saturating_sub(r);
                let hi = (k + r).min(len - 1);
                let sum: f64 = (lo..=hi)
                    .map(|kk| src.get(at(kk)).copied().unwrap_or(0.0))
                    .sum();
                if let Some(o) = out.get_mut(at(k)) {
                    *o = sum / (2 * r + 1) as f64;
                }
            }
        }
        out
    };
    let rows = pass(src, 1, w, h, w);
    pass(&rows, w, h, w, 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A red block on a table whose colour drifts across the frame, its mask carrying two 8 × 4
    /// "ears" of table at its top corners: the peeling takes the ears (which the ring's median,
    /// up to 28 grey levels off there, would not) and leaves the block.
    #[test]
    fn the_fringe_of_table_is_peeled_and_the_object_kept() {
        // 640 px across: the peeling's layers and opening are scaled to that width.
        let (w, h) = (640usize, 60usize);
        let table = |x: usize| {
            let x = x.min(59) as u8;
            [100 + 2 * x, 80 + 2 * x, 60 + 2 * x]
        };
        let object = |x: usize, y: usize| (20..40).contains(&x) && (20..45).contains(&y);
        let ear = |x: usize, y: usize| {
            (16..20).contains(&y) && ((16..24).contains(&x) || (36..44).contains(&x))
        };
        let image = RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let (x, y) = (x as usize, y as usize);
            image::Rgb(if object(x, y) {
                [200, 30, 30]
            } else {
                table(x)
            })
        });
        let [x0, y0, x1, y1] = [16, 16, 43, 44];
        let (cw, ch) = (x1 + 1 - x0, y1 + 1 - y0);
        let in_mask = |x: usize, y: usize| object(x, y) || ear(x, y);
        let closed: Vec<bool> = (0..w * h).map(|i| in_mask(i % w, i / w)).collect();
        let mut mask: Vec<bool> = (0..cw * ch)
            .map(|j| in_mask(x0 + j % cw, y0 + j / cw))
            .collect();
        let fringe = Fringe {
            image: &image,
            closed: &closed,
            table_near: &vec![true; w * h],
            origin: [x0, y0],
            size: [cw, ch],
            table_rgb: table(30),
        };
        peel_fringe(&mut mask, &fringe);
        let want: Vec<bool> = (0..cw * ch)
            .map(|j| object(x0 + j % cw, y0 + j / cw))
            .collect();
        assert_eq!(mask, want);
    }
}
