//! Tags rendered through a homography (area-sampled, 16x16 per pixel) found with their id, and
//! their corners to 0.05 px; mirrored, covered and absent tags not found.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::cast_lossless
)]

use super::*;
use nalgebra::{Matrix3, Vector3};

const BLACK: f64 = 30.0;
const WHITE: f64 = 220.0;
const TABLE: f64 = 120.0;

/// Image from tag-plane coordinates (−1..1 over the black square, y down as printed).
fn view(centre: [f64; 2], half_side_px: f64, roll_deg: f64, tilt: f64) -> Matrix3<f64> {
    let (s, c) = roll_deg.to_radians().sin_cos();
    // A mild perspective: rows further up shrink.
    Matrix3::new(
        half_side_px * c,
        -half_side_px * s,
        centre[0],
        half_side_px * s,
        half_side_px * c,
        centre[1],
        0.0,
        tilt,
        1.0,
    )
}

fn render(
    family: TagFamily,
    id: u32,
    h: &Matrix3<f64>,
    size: (usize, usize),
    mirror: bool,
) -> Vec<u8> {
    let grid = family.pattern(id).unwrap();
    let w = grid.len() as f64;
    let inv = h.try_inverse().unwrap();
    let m: Vec<f64> = (0..9).map(|i| inv[(i / 3, i % 3)]).collect();
    let (width, height) = size;
    // Only the tag and its margin are supersampled; the rest is the table.
    let reach = (w + 2.5) / w;
    let outline = [
        [-reach, -reach],
        [reach, -reach],
        [reach, reach],
        [-reach, reach],
    ]
    .map(|t| {
        let p = h * Vector3::new(t[0], t[1], 1.0);
        [p.x / p.z, p.y / p.z]
    });
    let lo = outline
        .iter()
        .fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
    let hi = outline.iter().fold([f64::NEG_INFINITY; 2], |a, p| {
        [a[0].max(p[0]), a[1].max(p[1])]
    });
    let ss = 16;
    let mut img = vec![TABLE as u8; width * height];
    for y in 0..height {
        for x in 0..width {
            let (xf, yf) = (x as f64, y as f64);
            if xf < lo[0] - 1.0 || xf > hi[0] + 1.0 || yf < lo[1] - 1.0 || yf > hi[1] + 1.0 {
                continue;
            }
            let mut sum = 0.0;
            for sy in 0..ss {
                for sx in 0..ss {
                    let px = xf - 0.5 + (sx as f64 + 0.5) / ss as f64;
                    let py = yf - 0.5 + (sy as f64 + 0.5) / ss as f64;
                    let z = m[6] * px + m[7] * py + m[8];
                    let mut u = (m[0] * px + m[1] * py + m[2]) / z;
                    let v = (m[3] * px + m[4] * py + m[5]) / z;
                    if mirror {
                        u = -u;
                    }
                    // Cell index, the margin at −1 and w.
                    let cx = ((u + 1.0) / 2.0 * w).floor();
                    let cy = ((v + 1.0) / 2.0 * w).floor();
                    sum += if cx < -1.0 || cy < -1.0 || cx > w || cy > w {
                        TABLE
                    } else if cx < 0.0
                        || cy < 0.0
                        || cx >= w
                        || cy >= w
                        || grid[cy as usize][cx as usize]
                    {
                        WHITE
                    } else {
                        BLACK
                    };
                }
            }
            img[y * width + x] = (sum / (ss * ss) as f64).round() as u8;
        }
    }
    img
}

fn corners_of(h: &Matrix3<f64>) -> [[f64; 2]; 4] {
    [[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]].map(|t| {
        let p = h * Vector3::new(t[0], t[1], 1.0);
        [p.x / p.z, p.y / p.z]
    })
}

fn detect(img: &[u8], size: (usize, usize), family: TagFamily) -> Vec<TagDetection> {
    detect_tags(
        GrayView::new(size.0, size.1, img).unwrap(),
        family,
        &TagOptions::default(),
        None,
    )
}

#[test]
fn the_first_code_prints_as_apriltag_draws_it() {
    // tag36h11 id 0 as AprilTag's tag36_11_00000.png shows it (row 1 of the data, left to right).
    let g = TagFamily::Tag36h11.pattern(0).unwrap();
    assert_eq!(g.len(), 8);
    assert!(
        g[0].iter().all(|c| !c) && g[7].iter().all(|c| !c),
        "black border"
    );
    assert_eq!(
        g[1][1..7].iter().map(|&b| u8::from(b)).collect::<Vec<_>>(),
        [1, 1, 0, 1, 0, 1]
    );
    assert!(TagFamily::Tag36h11.pattern(587).is_none());
    assert_eq!(TagFamily::Tag25h9.pattern(0).unwrap().len(), 7);
}

#[test]
fn rendered_tags_are_found_with_their_id_and_exact_corners() {
    let size = (320, 240);
    for (family, id, roll, half, tilt) in [
        (TagFamily::Tag36h11, 0, 0.0, 40.0, 0.0),
        (TagFamily::Tag36h11, 17, 33.0, 30.0, 0.0008),
        (TagFamily::Tag36h11, 586, 101.0, 50.0, -0.001),
        (TagFamily::Tag36h11, 123, 200.0, 17.0, 0.0005),
        (TagFamily::Tag36h11, 5, 271.0, 60.0, 0.0015),
        (TagFamily::Tag25h9, 7, 12.0, 35.0, 0.0),
        (TagFamily::Tag16h5, 3, -40.0, 35.0, 0.0),
    ] {
        let h = view([161.3, 118.7], half, roll, tilt);
        let img = render(family, id, &h, size, false);
        let found = detect(&img, size, family);
        assert_eq!(found.len(), 1, "{family} {id} roll {roll}: {found:?}");
        let d = &found[0];
        assert_eq!((d.id, d.hamming), (id, 0));
        let want = corners_of(&h);
        for (got, want) in d.corners_px.iter().zip(want) {
            let e = (got[0] - want[0]).hypot(got[1] - want[1]);
            assert!(
                e < 0.05,
                "{family} {id} roll {roll}: corner {got:?} vs {want:?} ({e:.3} px)"
            );
        }
    }
}

#[test]
fn a_mirrored_tag_is_not_read() {
    let size = (320, 240);
    for id in [0, 17, 300] {
        let h = view([160.0, 120.0], 45.0, 10.0, 0.0);
        let img = render(TagFamily::Tag36h11, id, &h, size, true);
        let found = detect(&img, size, TagFamily::Tag36h11);
        assert!(found.iter().all(|d| d.id != id), "{found:?}");
    }
}

#[test]
fn a_partly_covered_tag_is_refused() {
    let size = (320, 240);
    let h = view([160.0, 120.0], 45.0, 0.0, 0.0);
    let mut img = render(TagFamily::Tag36h11, 17, &h, size, false);
    assert_eq!(detect(&img, size, TagFamily::Tag36h11).len(), 1);
    // A grey object over a third of the bottom edge.
    for y in 150..200 {
        for x in 150..190 {
            img[y * size.0 + x] = 90;
        }
    }
    assert!(detect(&img, size, TagFamily::Tag36h11).is_empty());
}

#[test]
fn an_empty_or_flat_image_has_no_tag() {
    let size = (64, 48);
    assert!(detect(&vec![128; 64 * 48], size, TagFamily::Tag36h11).is_empty());
    let noise: Vec<u8> = (0..64 * 48).map(|i| ((i * 7919) % 251) as u8).collect();
    assert!(detect(&noise, size, TagFamily::Tag36h11).is_empty());
}

#[test]
fn a_large_frame_is_segmented_decimated_and_small_tags_still_found() {
    let size = (1280, 800);
    for (id, half, roll, tilt) in [
        (17, 45.0, 17.0, 0.0004),
        (300, 30.0, 62.0, -0.0008),
        (5, 17.0, 8.0, 0.0),
    ] {
        let h = view([701.3, 452.8], half, roll, tilt);
        let img = render(TagFamily::Tag36h11, id, &h, size, false);
        let want = corners_of(&h);
        // The decimated segmentation puts a candidate within a couple of pixels of a big tag.
        let near = |q: &quads::Quad| {
            want.iter()
                .all(|w| q.iter().any(|p| (p[0] - w[0]).hypot(p[1] - w[1]) < 2.5))
        };
        let image = GrayView::new(size.0, size.1, &img).unwrap();
        let coarse = quads::candidate_quads(image, &TagOptions::default(), true);
        if half >= 30.0 {
            assert!(coarse.iter().any(near), "{id}: {coarse:?}");
        }
        // Decimated or not, the tag is found with exact corners.
        let found = detect(&img, size, TagFamily::Tag36h11);
        assert_eq!(found.len(), 1, "{id}: {found:?}");
        assert_eq!((found[0].id, found[0].hamming), (id, 0));
        for (got, want) in found[0].corners_px.iter().zip(want) {
            let e = (got[0] - want[0]).hypot(got[1] - want[1]);
            assert!(e < 0.05, "{id}: corner {got:?} vs {want:?} ({e:.3} px)");
        }
    }
}

#[test]
fn a_small_tag_beside_a_big_one_is_found_when_sought() {
    let size = (1280, 800);
    let big_h = view([900.0, 450.0], 45.0, 17.0, 0.0004);
    let small_h = view([300.0, 400.0], 9.0, 8.0, 0.0);
    let big = render(TagFamily::Tag36h11, 17, &big_h, size, false);
    let small = render(TagFamily::Tag36h11, 5, &small_h, size, false);
    // The two renders share the table; the left half is the small tag's.
    let img: Vec<u8> = big
        .iter()
        .zip(&small)
        .enumerate()
        .map(|(i, (b, s))| if i % size.0 < 600 { *s } else { *b })
        .collect();
    let image = GrayView::new(size.0, size.1, &img).unwrap();
    let ids = |found: &[TagDetection]| found.iter().map(|t| t.id).collect::<Vec<_>>();
    let plain = detect_tags(image, TagFamily::Tag36h11, &TagOptions::default(), None);
    assert_eq!(
        ids(&plain),
        [17],
        "the decimated pass alone sees the big tag only"
    );
    let sought = detect_tags_seeking(
        image,
        TagFamily::Tag36h11,
        &TagOptions::default(),
        None,
        Some(5),
    );
    let mut got = ids(&sought);
    got.sort_unstable();
    assert_eq!(got, [5, 17], "{sought:?}");
    let small_tag = sought.iter().find(|t| t.id == 5).unwrap();
    for (got, want) in small_tag.corners_px.iter().zip(corners_of(&small_h)) {
        let e = (got[0] - want[0]).hypot(got[1] - want[1]);
        // An 18 px tag (2 px cells): its corners are less exact than a 34 px one's 0.05 px.
        assert!(e < 0.15, "corner {got:?} vs {want:?} ({e:.3} px)");
    }
}
