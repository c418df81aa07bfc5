//! Chessboard inner-corner detection in 8-bit grayscale images.
//!
//! Pipeline: Gaussian blur → Hessian saddle response `s = Ixy² − Ixx·Iyy` → non-maximum
//! suppression → a circle test keeping X-junctions (four light/dark sectors) and their four edge
//! directions (`candidates.rs`) → grid growing (`grid.rs`) from 2x2 seeds, tried by contrast, with
//! quadratic extrapolation to the next row or column → the whole grid must be exactly
//! `cols x rows` → sub-pixel refinement by OpenCV's `cornerSubPix` iteration (`subpix.rs`).
//!
//! A corner joins the grid only if one of its own edges points back along the grid line, its
//! step is within a factor 2 of the previous one, and the four squares around it (centres from
//! the grid, extrapolated one step past its edge) alternate dark/light as the board does. The
//! last check is what keeps the board's printed border out: the junctions where the outer
//! squares meet a thin margin and a dark frame look like X-junctions at the circle test's
//! scale, but the "squares" beyond them are margin, not alternating squares.
//!
//! Image coordinates are raw pixels, x right, y down, with the centre of pixel (0, 0) at
//! (0.0, 0.0) (OpenCV's convention).

mod candidates;
mod grid;
mod plane;
mod subpix;
#[cfg(test)]
mod tests;

use candidates::{Index, candidates};
use grid::{Grid, Grower, grow, norm, sub, transpose};
use plane::Plane;
use subpix::corner_subpix;

/// Blur applied before the saddle response, pixels.
const BLUR_SIGMA_PX: f64 = 1.5;
/// Seeds tried before giving up.
const MAX_SEEDS: usize = 400;

/// A borrowed 8-bit grayscale image, row-major, `data.len() == width * height`.
#[derive(Clone, Copy, Debug)]
pub struct GrayView<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Grey levels, row-major.
    pub data: &'a [u8],
}

impl<'a> GrayView<'a> {
    /// Wraps `data` as a `width x height` image.
    ///
    /// # Errors
    /// [`ChessboardError::BadImage`] when `data.len() != width * height` or a side is zero.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, ChessboardError> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(data.len()) {
            return Err(ChessboardError::BadImage {
                width,
                height,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }
}

/// Why [`find_chessboard`] failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChessboardError {
    /// The image buffer does not match its size.
    #[error("bad image: {width} x {height} px with {len} bytes")]
    BadImage {
        /// Width, px.
        width: usize,
        /// Height, px.
        height: usize,
        /// Bytes in `data`.
        len: usize,
    },
    /// The board needs at least 2 inner corners each way.
    #[error("bad board size: {cols} x {rows} inner corners (at least 2 x 2)")]
    BadBoard {
        /// Inner corners along a row.
        cols: usize,
        /// Inner corners along a column.
        rows: usize,
    },
    /// The whole board was not found; `found` is the largest grid seen.
    #[error(
        "chessboard not found: largest grid {found_cols} x {found_rows} ({found} corners), expected {expected}"
    )]
    NotFound {
        /// Corners in the largest grid seen.
        found: usize,
        /// Its columns.
        found_cols: usize,
        /// Its rows.
        found_rows: usize,
        /// `cols * rows`.
        expected: usize,
    },
}

/// Finds the `cols x rows` inner corners of a chessboard.
///
/// Returns `cols * rows` sub-pixel corners (pixels, centre of pixel (0,0) at (0.0, 0.0)) row by
/// row along the board: consecutive corners step along a row of `cols` corners. The board frame
/// is right-handed with the image (cross product of the row and column directions positive,
/// x right y down), and of the two remaining orders the one whose first corner is nearer the
/// image's top-left corner is returned.
///
/// # Errors
/// [`ChessboardError::BadImage`], [`ChessboardError::BadBoard`], and
/// [`ChessboardError::NotFound`] whenever the complete grid is not found (never a partial result).
pub fn find_chessboard(
    img: GrayView<'_>,
    cols: usize,
    rows: usize,
) -> Result<Vec<[f64; 2]>, ChessboardError> {
    let img = GrayView::new(img.width, img.height, img.data)?;
    if cols < 2 || rows < 2 {
        return Err(ChessboardError::BadBoard { cols, rows });
    }
    let expected = cols * rows;
    let raw = Plane::from_view(img);
    let g = raw.blurred(BLUR_SIGMA_PX);
    let cands = candidates(&g);
    let gr = Grower {
        g: &g,
        idx: Index::new(&cands, g.w, g.h),
        max_side: cols.max(rows) + 1,
    };
    let mut tried = vec![false; cands.len()];
    let mut best = (0, 0, 0);
    let mut seeds = 0;
    // Seeds by contrast: the board's corners are among the strongest junctions in a view.
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|a, b| {
        let amp = |i: &usize| cands.get(*i).map_or(0.0, |c| c.amp);
        amp(b).total_cmp(&amp(a))
    });
    for c in order {
        if tried.get(c).copied().unwrap_or(true) {
            continue;
        }
        seeds += 1;
        if seeds > MAX_SEEDS {
            break;
        }
        let Some(seed) = gr.seed(c) else { continue };
        let mut grid = grow(&gr, seed);
        let (gw, gh) = (grid.rows.first().map_or(0, Vec::len), grid.rows.len());
        for i in grid.rows.iter().flatten() {
            if let Some(t) = tried.get_mut(*i) {
                *t = true;
            }
        }
        if gw * gh > best.0 {
            best = (gw * gh, gw, gh);
        }
        if (gw, gh) == (rows, cols) && (gw, gh) != (cols, rows) {
            transpose(&mut grid);
        } else if (gw, gh) != (cols, rows) {
            continue;
        }
        return Ok(order_and_refine(&raw, &gr, &grid, cols, rows));
    }
    Err(ChessboardError::NotFound {
        found: best.0,
        found_cols: best.1,
        found_rows: best.2,
        expected,
    })
}

fn order_and_refine(
    raw: &Plane,
    gr: &Grower<'_>,
    grid: &Grid,
    cols: usize,
    rows: usize,
) -> Vec<[f64; 2]> {
    let mut pts: Vec<Vec<[f64; 2]>> = grid
        .rows
        .iter()
        .map(|r| r.iter().map(|i| gr.pos(*i)).collect())
        .collect();
    let corner = |pts: &Vec<Vec<[f64; 2]>>, i: usize, j: usize| {
        pts.get(j)
            .and_then(|r| r.get(i))
            .copied()
            .unwrap_or([0.0; 2])
    };
    let o = corner(&pts, 0, 0);
    let a = sub(corner(&pts, cols - 1, 0), o);
    let b = sub(corner(&pts, 0, rows - 1), o);
    if a[0] * b[1] - a[1] * b[0] < 0.0 {
        pts.reverse();
    }
    let first = corner(&pts, 0, 0);
    let last = corner(&pts, cols - 1, rows - 1);
    if norm(last) < norm(first) {
        pts.reverse();
        for r in &mut pts {
            r.reverse();
        }
    }
    let mut out = Vec::with_capacity(cols * rows);
    for j in 0..rows {
        for i in 0..cols {
            let p = corner(&pts, i, j);
            // Window: half the distance to the nearest grid neighbour, at most 11 px (OpenCV's usual
            // 11 x 11 half-window once the squares are 22 px or more).
            let d = [(1_isize, 0_isize), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .filter_map(|(di, dj)| {
                    let (ii, jj) = (i.checked_add_signed(*di)?, j.checked_add_signed(*dj)?);
                    (ii < cols && jj < rows).then(|| norm(sub(corner(&pts, ii, jj), p)))
                })
                .fold(f64::MAX, f64::min);
            let hw = ((0.5 * d).floor() as usize).clamp(2, 11);
            out.push(corner_subpix(raw, p, hw, 40, 0.001));
        }
    }
    out
}

/// OpenCV-style `cornerSubPix` on corners found elsewhere (e.g. to refine with a fixed window).
#[must_use]
pub fn refine_corners(
    img: GrayView<'_>,
    corners: &[[f64; 2]],
    half_window: usize,
) -> Vec<[f64; 2]> {
    let Ok(img) = GrayView::new(img.width, img.height, img.data) else {
        return corners.to_vec();
    };
    let raw = Plane::from_view(img);
    corners
        .iter()
        .map(|c| corner_subpix(&raw, *c, half_window.max(1), 30, 0.001))
        .collect()
}
