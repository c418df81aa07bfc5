//! AprilTag detection (tag36h11, tag25h9, tag16h5): the printed tag that gives the table plane
//! (`[tag]` in the profile, `deskrange calibrate tag`).
//!
//! Pipeline, as AprilTag 3 does it in outline: the image decimated 2× (AprilTag's
//! `quad_decimate`) → a tile min/max adaptive threshold → 4-connected dark and light components
//! → the convex hull of each dark/light boundary, and the largest quadrilateral inside it → the
//! four edges refined to sub-pixel in the full-resolution image (an area-integral edge locator
//! along each edge's normal, lines fitted in undistorted pixels when the lens is known, corners
//! where they meet) → the cells sampled through the homography against a black/white model
//! fitted to the border and the white margin → the code matched against the family under four
//! rotations, within a Hamming distance. Where the decimated segmentation gives no tag (one too
//! small or too thin for half the resolution: a 34 px tag seen at 60° is 17 px deep), the whole
//! pipeline runs again segmenting at full resolution.
//!
//! Corners are returned in AprilTag's order: the printed tag's bottom-left, bottom-right,
//! top-right, top-left (counter-clockwise on screen), the tag upright as AprilTag's own images
//! (`apriltag-imgs`) print it. OpenCV's `aruco` draws the same tags turned by 180°, so its corner
//! 0 is our corner 2; the plane is the same either way.
//!
//! Image coordinates are raw pixels, x right, y down, the centre of pixel (0, 0) at (0.0, 0.0).

mod codes;
mod decode;
mod quads;
mod refine;
mod segment;

use crate::solver::Intrinsics;

pub use super::chessboard::GrayView;

/// An AprilTag family deskrange decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TagFamily {
    /// 36 bits, Hamming distance 11, 587 ids: AprilTag's recommended family.
    Tag36h11,
    /// 25 bits, Hamming distance 9, 35 ids.
    Tag25h9,
    /// 16 bits, Hamming distance 5, 30 ids (prone to false detections).
    Tag16h5,
}

/// The tables of one family.
struct Spec {
    bit_x: &'static [u8],
    bit_y: &'static [u8],
    width_at_border: usize,
    min_hamming: u32,
    codes: &'static [u64],
}

impl TagFamily {
    /// Every family deskrange decodes.
    pub const ALL: [TagFamily; 3] = [TagFamily::Tag36h11, TagFamily::Tag25h9, TagFamily::Tag16h5];

    /// The family named as AprilTag names it (`tag36h11`, `tag25h9`, `tag16h5`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// AprilTag's name of the family.
    pub fn name(self) -> &'static str {
        match self {
            TagFamily::Tag36h11 => "tag36h11",
            TagFamily::Tag25h9 => "tag25h9",
            TagFamily::Tag16h5 => "tag16h5",
        }
    }

    fn spec(self) -> Spec {
        match self {
            TagFamily::Tag36h11 => Spec {
                bit_x: codes::TAG36H11_BIT_X,
                bit_y: codes::TAG36H11_BIT_Y,
                width_at_border: codes::TAG36H11_WIDTH_AT_BORDER,
                min_hamming: codes::TAG36H11_MIN_HAMMING,
                codes: codes::TAG36H11_CODES,
            },
            TagFamily::Tag25h9 => Spec {
                bit_x: codes::TAG25H9_BIT_X,
                bit_y: codes::TAG25H9_BIT_Y,
                width_at_border: codes::TAG25H9_WIDTH_AT_BORDER,
                min_hamming: codes::TAG25H9_MIN_HAMMING,
                codes: codes::TAG25H9_CODES,
            },
            TagFamily::Tag16h5 => Spec {
                bit_x: codes::TAG16H5_BIT_X,
                bit_y: codes::TAG16H5_BIT_Y,
                width_at_border: codes::TAG16H5_WIDTH_AT_BORDER,
                min_hamming: codes::TAG16H5_MIN_HAMMING,
                codes: codes::TAG16H5_CODES,
            },
        }
    }

    /// Number of ids in the family.
    pub fn id_count(self) -> usize {
        self.spec().codes.len()
    }

    /// Cells across the black square, its border included (8 for tag36h11). The printed tag
    /// adds one white cell all round.
    pub fn cells_across_black(self) -> usize {
        self.spec().width_at_border
    }

    /// The largest number of bit errors that can be corrected without confusing two ids.
    pub fn max_safe_hamming(self) -> u32 {
        (self.spec().min_hamming - 1) / 2
    }

    /// The printed pattern of tag `id` over the black square (`cells_across_black()` cells
    /// square, border included), row 0 at the top, `true` = white. `None` past the last id.
    pub fn pattern(self, id: u32) -> Option<Vec<Vec<bool>>> {
        let spec = self.spec();
        let code = *spec.codes.get(usize::try_from(id).ok()?)?;
        let w = spec.width_at_border;
        let mut grid = vec![vec![false; w]; w];
        let n = spec.bit_x.len();
        for (i, (&x, &y)) in spec.bit_x.iter().zip(spec.bit_y).enumerate() {
            let white = (code >> (n - 1 - i)) & 1 == 1;
            if let Some(cell) = grid
                .get_mut(usize::from(y))
                .and_then(|r| r.get_mut(usize::from(x)))
            {
                *cell = white;
            }
        }
        Some(grid)
    }
}

impl std::fmt::Display for TagFamily {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of [`detect_tags`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagOptions {
    /// Bit errors corrected (at most the family's [`TagFamily::max_safe_hamming`]).
    pub max_hamming: u32,
    /// Smallest side of the black square kept, pixels.
    pub min_side_px: f64,
    /// Smallest white − black difference kept, grey levels.
    pub min_contrast: f64,
    /// Smallest share of each edge's samples that must show the black-to-white step (a tag
    /// partly covered fails it).
    pub min_edge_coverage: f64,
}

impl Default for TagOptions {
    fn default() -> Self {
        Self {
            max_hamming: 2,
            min_side_px: 10.0,
            min_contrast: 20.0,
            min_edge_coverage: 0.85,
        }
    }
}

/// One tag found in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct TagDetection {
    /// Its family.
    pub family: TagFamily,
    /// Its id in the family.
    pub id: u32,
    /// Bits corrected to match the code.
    pub hamming: u32,
    /// The black square's corners in raw pixels, AprilTag's order (bottom-left, bottom-right,
    /// top-right, top-left of the printed tag).
    pub corners_px: [[f64; 2]; 4],
    /// Mean white − black difference over the border and the margin, grey levels.
    pub contrast: f64,
    /// Shortest side of the black square, pixels.
    pub min_side_px: f64,
    /// Longest side, pixels.
    pub max_side_px: f64,
    /// RMS distance of the edge samples from their fitted lines, pixels.
    pub edge_rms_px: f64,
    /// Share of the edge samples that showed the step (the smallest over the four edges).
    pub edge_coverage: f64,
}

/// Every tag of `family` in `image`, best first (fewest bit errors, then most contrast). With
/// `lens`, the edges are straightened through its distortion before the corners are intersected.
/// The image is segmented decimated 2× first, and at full resolution only where that finds no
/// tag (so a small tag beside a big one may be missed: [`detect_tags_seeking`] looks for one id).
pub fn detect_tags(
    image: GrayView<'_>,
    family: TagFamily,
    options: &TagOptions,
    lens: Option<&Intrinsics>,
) -> Vec<TagDetection> {
    detect_tags_seeking(image, family, options, lens, None)
}

/// As [`detect_tags`], and at full resolution as well when the decimated segmentation found tags
/// but not `id` (a small or thin tag beside a bigger one): what `calibrate tag --id N` needs.
pub fn detect_tags_seeking(
    image: GrayView<'_>,
    family: TagFamily,
    options: &TagOptions,
    lens: Option<&Intrinsics>,
    id: Option<u32>,
) -> Vec<TagDetection> {
    // Segmented on the image decimated 2× first (a quarter of the pixels); where that finds no
    // tag (one too small or too thin for half the resolution), or not the one sought, at full
    // resolution (which finds the bigger ones too).
    let decimated = image.width >= DECIMATE_FROM_PX && image.height >= DECIMATE_FROM_PX;
    let mut found = if decimated {
        detect_in(image, family, options, lens, true)
    } else {
        Vec::new()
    };
    let sought_missing = id.is_some_and(|id| !found.iter().any(|t| t.id == id));
    if found.is_empty() || sought_missing {
        found = detect_in(image, family, options, lens, false);
    }
    found.sort_by(|a, b| {
        a.hamming
            .cmp(&b.hamming)
            .then(b.contrast.total_cmp(&a.contrast))
            .then(a.id.cmp(&b.id))
    });
    found
}

/// Images at least this many pixels each way are segmented decimated first.
const DECIMATE_FROM_PX: usize = 64;

/// The tags of one segmentation (decimated or not), unsorted.
fn detect_in(
    image: GrayView<'_>,
    family: TagFamily,
    options: &TagOptions,
    lens: Option<&Intrinsics>,
    decimate: bool,
) -> Vec<TagDetection> {
    let spec = family.spec();
    let max_hamming = options.max_hamming.min(family.max_safe_hamming());
    let mut found: Vec<TagDetection> = Vec::new();
    // A decimated candidate starts a pixel or two off: one more pass recentres it.
    let passes = refine::PASSES + usize::from(decimate);
    for quad in quads::candidate_quads(image, options, decimate) {
        let Some(edges) =
            refine::refine_quad(image, &quad, spec.width_at_border, passes, options, lens)
        else {
            continue;
        };
        let Some(code) = decode::decode(image, &edges, &spec, max_hamming, options, lens) else {
            continue;
        };
        let detection = TagDetection {
            family,
            id: code.id,
            hamming: code.hamming,
            corners_px: code.corners_px,
            contrast: code.contrast,
            min_side_px: edges.min_side_px(),
            max_side_px: edges.max_side_px(),
            edge_rms_px: edges.rms_px,
            edge_coverage: edges.coverage,
        };
        push_unique(&mut found, detection);
    }
    found
}

/// Keeps one detection per tag: a second quad on the same tag (same id, centres within a
/// quarter side) keeps the better of the two.
fn push_unique(found: &mut Vec<TagDetection>, d: TagDetection) {
    let centre = |t: &TagDetection| {
        let (sx, sy) = t
            .corners_px
            .iter()
            .fold((0.0, 0.0), |(x, y), c| (x + c[0], y + c[1]));
        (sx / 4.0, sy / 4.0)
    };
    let (cx, cy) = centre(&d);
    let same = found.iter().position(|t| {
        let (tx, ty) = centre(t);
        t.id == d.id && (tx - cx).hypot(ty - cy) < 0.25 * t.min_side_px.max(d.min_side_px)
    });
    match same {
        Some(i) => {
            if let Some(t) = found.get_mut(i)
                && (d.hamming, -d.contrast) < (t.hamming, -t.contrast)
            {
                *t = d;
            }
        }
        None => found.push(d),
    }
}

#[cfg(test)]
mod tests;
