//! `deskrange calibrate tag`: one printed AprilTag on the table → the profile's `[tag]` and the
//! plane it implies.

use std::path::PathBuf;

use anyhow::{Context as _, Result, bail};
use clap::Args;

use super::calibrate::parse_positive_length;
use crate::calib::apriltag::{GrayView, TagDetection, TagFamily, TagOptions, detect_tags_seeking};
use crate::session;
use crate::solver::profile::{
    TAG_WORLD_CAMERA, TAG_WORLD_TAG, TagEntry, TagSection, WorkspaceSection,
};
use crate::solver::tags::{TagOnTable, plane_from_tags};
use crate::solver::validate::TAG_FAMILIES;
use crate::solver::{Calibration, DistanceModel};

/// Smallest width (longest side) of the black square trusted for a plane, pixels.
pub const MIN_TRUSTED_WIDTH_PX: f64 = 20.0;
/// Smallest shortest/longest side ratio trusted (about 78° between the tag's normal and the
/// line of sight).
pub const MIN_TRUSTED_FORESHORTENING: f64 = 0.2;
/// Floor of the corners' σ, pixels (the detector's own figure can be optimistic on clean images).
const MIN_CORNER_SIGMA_PX: f64 = 0.05;

/// `deskrange calibrate tag`.
#[derive(Debug, Args)]
pub struct TagArgs {
    /// The image with the tag lying flat on the table (the camera's raw frame, same size as its
    /// `[camera]`).
    #[arg(long)]
    pub image: PathBuf,
    /// The profile with the camera's `[camera]` (from `calibrate intrinsics` or imported).
    #[arg(long)]
    pub profile: PathBuf,
    /// The tag's AprilTag 3 family.
    #[arg(long, default_value = "tag36h11")]
    pub family: String,
    /// Side of the tags' black square, with its unit (`10cm`, `100mm`), not the white margin:
    /// every tag of the family found whose size `--sizes` does not give.
    #[arg(long, value_parser = parse_positive_length, required_unless_present = "sizes")]
    pub size: Option<f64>,
    /// Sizes per id, `ID=LENGTH,…` (`17=10cm,23=5cm`): the table plane is fitted to every tag
    /// found whose size is known (here or by `--size`).
    #[arg(long, value_parser = parse_tag_sizes)]
    pub sizes: Option<TagSizes>,
    /// The tag's id (default: the best tag of the family found).
    #[arg(long)]
    pub id: Option<u32>,
    /// The profile to write (may be `--profile` itself; written atomically).
    #[arg(long)]
    pub output: PathBuf,
    /// The World frame: `tag` puts its origin at the tag's centre, x along the tag's x axis, z up
    /// (every camera calibrated to this tag shares one world); `camera` the default (origin
    /// under the camera). Absent: as the profile's `[tag] world` was.
    #[arg(long, value_parser = [TAG_WORLD_TAG, TAG_WORLD_CAMERA])]
    pub world: Option<String>,
}

/// `--sizes`: the side of each tag's black square by id, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct TagSizes(pub Vec<(u32, f64)>);

impl TagSizes {
    /// The size given for `id`.
    pub fn of(&self, id: u32) -> Option<f64> {
        self.0.iter().find(|(i, _)| *i == id).map(|(_, s)| *s)
    }
}

/// `17=10cm,23=5cm` → the sizes by id.
///
/// # Errors
/// An entry without `=`, an id that is not a number, a length that is not positive, an id
/// given twice — each said with the entry.
pub fn parse_tag_sizes(text: &str) -> Result<TagSizes, String> {
    let mut sizes: Vec<(u32, f64)> = Vec::new();
    for entry in text.split(',').map(str::trim).filter(|e| !e.is_empty()) {
        let Some((id, length)) = entry.split_once('=') else {
            return Err(format!("\"{entry}\": give ID=LENGTH, e.g. 17=10cm"));
        };
        let id: u32 = id
            .trim()
            .parse()
            .map_err(|_| format!("\"{entry}\": the id \"{}\" is not a tag id", id.trim()))?;
        let size = parse_positive_length(length).map_err(|e| format!("\"{entry}\": {e}"))?;
        if sizes.iter().any(|(i, _)| *i == id) {
            return Err(format!("\"{entry}\": id {id} is given twice"));
        }
        sizes.push((id, size));
    }
    if sizes.is_empty() {
        return Err("give at least one ID=LENGTH, e.g. 17=10cm".to_owned());
    }
    Ok(TagSizes(sizes))
}

/// The first frame of image or video `name`, grey, with its size — refused unless it is
/// `size_px` (the profile's `[camera]`: the intrinsics hold for that mode only).
///
/// # Errors
/// It cannot be opened or decoded, or it is another size.
pub(super) fn gray_frame(name: &str, size_px: [u32; 2]) -> Result<(Vec<u8>, [usize; 2])> {
    let mut source =
        crate::source::video::open_frames(name).with_context(|| format!("opening {name}"))?;
    let frame = source.read(0).with_context(|| format!("reading {name}"))?;
    if [frame.width_px, frame.height_px] != size_px {
        bail!(
            "{name} is {}×{} px but the profile's [camera] is {}×{}: use a frame of the calibrated mode",
            frame.width_px,
            frame.height_px,
            size_px[0],
            size_px[1]
        );
    }
    Ok((
        frame.gray(),
        [frame.width_px as usize, frame.height_px as usize],
    ))
}

/// Whether a detection is wide and face-on enough to trust (the rules of [`choose_tag`]).
fn trusted(tag: &TagDetection) -> bool {
    tag.max_side_px >= MIN_TRUSTED_WIDTH_PX
        && tag.min_side_px / tag.max_side_px >= MIN_TRUSTED_FORESHORTENING
}

/// The tag to use among those found, or why none can be.
///
/// # Errors
/// No tag, not the one asked for, too small or too oblique to trust — each said with what was
/// seen.
pub fn choose_tag(
    found: &[TagDetection],
    family: TagFamily,
    id: Option<u32>,
    image: &str,
) -> Result<TagDetection> {
    let Some(first) = found.first() else {
        bail!(
            "no {family} tag found in {image}: the whole tag and its white margin must be in view, \
             its black square at least {MIN_TRUSTED_WIDTH_PX} px wide, and the family right"
        );
    };
    let tag = match id {
        Some(want) => found.iter().find(|d| d.id == want).with_context(|| {
            let ids: Vec<String> = found.iter().map(|d| d.id.to_string()).collect();
            format!(
                "{family} id {want} not found in {image}; found id {}",
                ids.join(", ")
            )
        })?,
        None => first,
    };
    if tag.max_side_px < MIN_TRUSTED_WIDTH_PX {
        bail!(
            "{family} id {} in {image} is {:.1} px wide: too small to trust (at least \
             {MIN_TRUSTED_WIDTH_PX} px; print it larger or bring the camera closer)",
            tag.id,
            tag.max_side_px
        );
    }
    let ratio = tag.min_side_px / tag.max_side_px;
    if ratio < MIN_TRUSTED_FORESHORTENING {
        bail!(
            "{family} id {} in {image} is seen too obliquely to trust (sides {:.1} and {:.1} px, \
             about {:.0}° from face-on; at most {:.0}°): move it nearer the camera",
            tag.id,
            tag.min_side_px,
            tag.max_side_px,
            ratio.acos().to_degrees(),
            MIN_TRUSTED_FORESHORTENING.acos().to_degrees()
        );
    }
    Ok(tag.clone())
}

/// The corners' σ from the edges' scatter: each corner is where two fitted lines meet.
pub fn corner_sigma_px(tag: &TagDetection) -> f64 {
    let per_edge = (0.76 * tag.min_side_px).max(8.0);
    (2.0 * tag.edge_rms_px / per_edge.sqrt()).max(MIN_CORNER_SIGMA_PX)
}

pub(super) fn run(args: &TagArgs) -> Result<()> {
    let family = TagFamily::from_name(&args.family).with_context(|| {
        let known: Vec<&str> = TagFamily::ALL.iter().map(|f| f.name()).collect();
        if TAG_FAMILIES.contains(&args.family.as_str()) {
            format!(
                "--family {}: deskrange's detector reads {}; a {} tag's corners from another \
                 detector can still be written into [tag] by hand",
                args.family,
                known.join(", "),
                args.family
            )
        } else {
            format!(
                "--family {}: not an AprilTag 3 family deskrange reads ({})",
                args.family,
                known.join(", ")
            )
        }
    })?;
    let mut profile = session::read_profile(&args.profile)?;
    let before = profile.validate().ok();
    let camera = profile.camera.clone().with_context(|| {
        format!(
            "{} has no [camera]: the tag's pose needs the intrinsics (run `deskrange calibrate \
             intrinsics` first)",
            args.profile.display()
        )
    })?;
    let lens = camera
        .intrinsics()
        .with_context(|| format!("{}: [camera]", args.profile.display()))?;
    let name = args.image.display().to_string();
    let (gray, [w, h]) = gray_frame(&name, [camera.width_px, camera.height_px])?;
    let view = GrayView::new(w, h, &gray).with_context(|| format!("{name}: the decoded frame"))?;
    let mut found = detect_tags_seeking(view, family, &TagOptions::default(), Some(&lens), args.id);
    // A small tag beside a big one may be missed at half resolution: seek the ones listed.
    if let Some(missing) = args.sizes.as_ref().and_then(|s| {
        s.0.iter()
            .find(|(id, _)| !found.iter().any(|t| t.id == *id))
    }) {
        found = detect_tags_seeking(
            view,
            family,
            &TagOptions::default(),
            Some(&lens),
            Some(missing.0),
        );
    }
    let size_of = |id: u32| args.sizes.as_ref().and_then(|s| s.of(id)).or(args.size);
    // The world tag: the one asked for, else the largest of known size (in the image on a tie).
    let world_id = args.id.or_else(|| {
        found
            .iter()
            .filter(|t| trusted(t))
            .filter_map(|t| Some((t, size_of(t.id)?)))
            .max_by(|(a, sa), (b, sb)| {
                sa.total_cmp(sb)
                    .then(a.max_side_px.total_cmp(&b.max_side_px))
            })
            .map(|(t, _)| t.id)
    });
    let tag = choose_tag(&found, family, world_id, &name)?;
    let Some(size_m) = size_of(tag.id) else {
        bail!(
            "{family} id {} in {name}: its size is not known (give --size, or --sizes {}=LENGTH)",
            tag.id,
            tag.id
        );
    };
    let sigma_px = corner_sigma_px(&tag);
    eprintln!(
        "{family} id {} found: {:.1}–{:.1} px wide, {} bit(s) corrected, corners ± {sigma_px:.3} px",
        tag.id, tag.min_side_px, tag.max_side_px, tag.hamming
    );
    let mut used = vec![(tag.clone(), size_m)];
    for other in found.iter().filter(|t| t.id != tag.id) {
        match size_of(other.id) {
            None => eprintln!(
                "{family} id {} not used: no size given (--sizes {}=LENGTH)",
                other.id, other.id
            ),
            Some(_) if !trusted(other) => eprintln!(
                "{family} id {} not used: {:.1}–{:.1} px wide, too small or too oblique to trust",
                other.id, other.min_side_px, other.max_side_px
            ),
            Some(size) => {
                eprintln!(
                    "{family} id {} found too: {:.1}–{:.1} px wide, {size} m",
                    other.id, other.min_side_px, other.max_side_px
                );
                used.push((other.clone(), size));
            }
        }
    }
    if let Some(sizes) = &args.sizes {
        for (id, _) in &sizes.0 {
            if !found.iter().any(|t| t.id == *id) {
                eprintln!("{family} id {id} (--sizes) not found in {name}");
            }
        }
    }
    let tags = tag_list(&lens, &used, &name)?;
    let world = args
        .world
        .clone()
        .or_else(|| profile.tag.as_ref().and_then(|t| t.world.clone()));
    profile.tag = Some(TagSection {
        family: family.name().to_owned(),
        id: Some(tag.id),
        size_m,
        corners_px: tag.corners_px,
        corner_sigma_px: Some(sigma_px),
        world,
        tags,
    });
    // The tag is the plane now: a sheet would conflict, and old marker clicks belong to the
    // camera's former pose (the tag's near edge becomes the marker).
    profile.sheet = None;
    profile.marker = None;
    let offset_m = profile
        .workspace
        .as_ref()
        .map_or(0.0, |w| w.camera_offset_m);
    profile.workspace = None;
    let after = profile
        .validate()
        .with_context(|| format!("the plane of {family} id {} in {name}", tag.id))?;
    // Written for reading: with a [tag] the plane comes from the tag.
    profile.workspace = Some(WorkspaceSection {
        camera_height_m: after.camera_height_m(),
        camera_tilt_deg: after.tilt_rad().to_degrees(),
        marker_width_m: after.marker_width_m(),
        marker_distance_m: after.marker_distance_m(),
        camera_offset_m: offset_m,
        camera_roll_deg: Some(after.roll_rad().to_degrees()),
        model: Some(DistanceModel::Plane),
    });
    profile
        .validate()
        .with_context(|| format!("the profile written from {family} id {}", tag.id))?;
    print_plane(before.as_ref(), &after);
    session::save_profile(&args.output, &profile)?;
    eprintln!(
        "wrote [tag] and the table plane to {}",
        args.output.display()
    );
    Ok(())
}

/// `[[tag.tags]]` for two tags or more: each with its residual against the common plane, or the
/// tag off that plane named.
fn tag_list(
    lens: &crate::solver::Intrinsics,
    used: &[(TagDetection, f64)],
    image: &str,
) -> Result<Vec<TagEntry>> {
    if used.len() < 2 {
        return Ok(Vec::new());
    }
    let on_table: Vec<TagOnTable> = used
        .iter()
        .map(|(t, size_m)| TagOnTable {
            id: t.id,
            size_m: *size_m,
            corners_px: t.corners_px,
        })
        .collect();
    let fit = plane_from_tags(lens, &on_table).with_context(|| {
        format!(
            "fitting one table plane to the {} tags in {image}",
            used.len()
        )
    })?;
    eprintln!(
        "table plane fitted to {} tags, {:.3} px RMS",
        used.len(),
        fit.plane.rms_px
    );
    Ok(on_table
        .iter()
        .zip(&fit.residuals_px)
        .map(|(t, residual_px)| {
            eprintln!("  id {:>4}: {residual_px:.3} px", t.id);
            TagEntry {
                id: t.id,
                size_m: t.size_m,
                corners_px: t.corners_px,
                residual_px: Some(*residual_px),
            }
        })
        .collect())
}

fn print_plane(before: Option<&Calibration>, after: &Calibration) {
    let u = after.uncertainty();
    let line = |what: &str, unit: &str, new: f64, sigma: f64, old: Option<f64>| {
        let change = old.map_or(String::new(), |o| {
            format!("   (was {o:.4}, change {:+.4})", new - o)
        });
        eprintln!("{what} = {new:.4} ± {sigma:.4} {unit}{change}");
    };
    line(
        "H (camera height)",
        "m",
        after.camera_height_m(),
        u.camera_height_m,
        before.map(Calibration::camera_height_m),
    );
    line(
        "θ (tilt)",
        "°",
        after.tilt_rad().to_degrees(),
        u.camera_tilt_deg,
        before.map(|b| b.tilt_rad().to_degrees()),
    );
    line(
        "φ (roll)",
        "°",
        after.roll_rad().to_degrees(),
        u.camera_roll_deg,
        before.map(|b| b.roll_rad().to_degrees()),
    );
}
