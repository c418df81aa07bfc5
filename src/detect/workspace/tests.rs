#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::float_cmp)]

use super::morph::sweep;
use super::*;

#[test]
fn sweep_erodes_and_dilates() {
    let src = [0, 1, 1, 1, 0, 1, 0, 0];
    let mut dst = [0; 8];
    sweep(&src, &mut dst, 1, true);
    assert_eq!(dst, [0, 0, 1, 0, 0, 0, 0, 0]);
    sweep(&src, &mut dst, 1, false);
    assert_eq!(dst, [1, 1, 1, 1, 1, 1, 1, 0]);
    sweep(&src, &mut dst, 2, false);
    assert_eq!(dst, [1, 1, 1, 1, 1, 1, 1, 1]);
    sweep(&src, &mut dst, 2, true);
    assert_eq!(dst, [0, 0, 0, 0, 0, 0, 0, 0]);
    // Wider than the row: clipped at both ends.
    sweep(&[1, 1], &mut dst[..2], 5, true);
    assert_eq!(dst[..2], [1, 1]);
}

const W: u32 = 80;
const H: u32 = 80;
const TABLE: [u8; 3] = [150, 120, 90];

/// A table-coloured RGB image with `paint` applied.
fn image(paint: impl Fn(u32, u32) -> Option<[u8; 3]>) -> Vec<u8> {
    (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .flat_map(|(x, y)| paint(x, y).unwrap_or(TABLE))
        .collect()
}

fn detect(options: WorkspaceOptions, frame: &[u8]) -> Vec<BoxDetection> {
    let background = image(|_, _| None);
    let pixels = |bytes| PixelsRef {
        width_px: W,
        height_px: H,
        channels: 3,
        bytes,
    };
    let mut d = WorkspaceDetector::new(&pixels(&background), options).unwrap();
    d.detect(0, &pixels(frame)).unwrap()
}

/// A 30 × 30 block (columns and rows 20..50) and, under it, a base rim one pixel wide running
/// diagonally down to row 55 (what an object whose lower body is the table's shade leaves).
fn block_with_rim(x: u32, y: u32) -> Option<[u8; 3]> {
    let block = (20..50).contains(&x) && (20..50).contains(&y);
    let rim = (50..56).contains(&y) && x == 30 + (y - 50);
    (block || rim).then_some([40, 60, 200])
}

#[test]
fn reconstruction_gives_back_a_thin_base_rim_the_opening_took() {
    let frame = image(block_with_rim);
    let boxes = detect(WorkspaceOptions::default(), &frame);
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert_eq!(boxes[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 55.5]);
    // Without it the opening cuts the rim off.
    let opened = detect(
        WorkspaceOptions {
            reconstruct_px: 0,
            close_radius_px: 0,
            ..WorkspaceOptions::default()
        },
        &frame,
    );
    assert_eq!(opened.len(), 1, "{opened:?}");
    assert_eq!(opened[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 49.5]);
    // A rim longer than the reconstruction's reach comes back only as far as it reaches.
    let short = detect(
        WorkspaceOptions {
            reconstruct_px: 3,
            ..WorkspaceOptions::default()
        },
        &frame,
    );
    assert_eq!(short[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 52.5]);
}

#[test]
fn speckle_apart_from_an_object_stays_out() {
    // The block, and single differing pixels 2 px beside it and below it (within the merge gap,
    // not touching it): the opening takes them and nothing gives them back.
    let frame = image(|x, y| {
        let speckle = (x, y) == (52, 30) || (x, y) == (35, 52) || (x, y) == (70, 70);
        let block = (20..50).contains(&x) && (20..50).contains(&y);
        (block || speckle).then_some([40, 60, 200])
    });
    let boxes = detect(WorkspaceOptions::default(), &frame);
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert_eq!(boxes[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 49.5]);
}

/// A 30 × 30 object (columns and rows 20..50) that stands out only here and there: 2 pixels in 5
/// its own colour, the rest the table darkened with its chromaticity kept (what the shadow test
/// takes), as a grey object on a table of its colour reads.
fn scattered_block(x: u32, y: u32) -> Option<[u8; 3]> {
    let block = (20..50).contains(&x) && (20..50).contains(&y);
    block.then(|| {
        if (x * 7 + y * 13) % 5 < 2 {
            [90, 50, 30]
        } else {
            shadow()
        }
    })
}

#[test]
fn the_closing_keeps_a_scattered_object_whole() {
    let frame = image(scattered_block);
    let boxes = detect(WorkspaceOptions::default(), &frame);
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert_eq!(boxes[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 49.5]);
    // Without it the opening finds no solid core in the scatter.
    let unclosed = detect(
        WorkspaceOptions {
            close_radius_px: 0,
            ..WorkspaceOptions::default()
        },
        &frame,
    );
    assert!(
        unclosed
            .iter()
            .all(|b| b.bbox_xyxy_px != [19.5, 19.5, 49.5, 49.5]),
        "{unclosed:?}"
    );
    // Under it, a shadow: the closing moves no outer edge into it.
    let shaded = image(|x, y| {
        scattered_block(x, y)
            .or_else(|| ((15..55).contains(&x) && (50..60).contains(&y)).then(shadow))
    });
    let boxes = detect(WorkspaceOptions::default(), &shaded);
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert_eq!(boxes[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 49.5]);
}

#[test]
fn a_shadow_under_an_object_stays_out() {
    // The block, and under it the table darkened to 60 % (its chromaticity kept) for 10 rows.
    let frame = image(|x, y| {
        if let Some(c) = block_with_rim(x, y) {
            return Some(c);
        }
        ((15..55).contains(&x) && (50..60).contains(&y))
            .then(|| TABLE.map(|c| (f64::from(c) * 0.6).round() as u8))
    });
    let boxes = detect(WorkspaceOptions::default(), &frame);
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert_eq!(boxes[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 55.5]);
    // The shadow alone is no object.
    let shadow = image(|x, y| {
        ((15..55).contains(&x) && (50..60).contains(&y))
            .then(|| TABLE.map(|c| (f64::from(c) * 0.6).round() as u8))
    });
    assert!(detect(WorkspaceOptions::default(), &shadow).is_empty());
}

/// The table darkened to 60 %, its chromaticity kept (what the shadow test takes).
fn shadow() -> [u8; 3] {
    TABLE.map(|c| (f64::from(c) * 0.6).round() as u8)
}

/// A 30 × 30 block (columns and rows 20..50), a band of rows 50..53 under it that is either
/// shadow or bare table, and a base rim two rows high (53..55, columns 25..45) the opening takes
/// and nothing connects to the block.
fn block_over_rim(gap: Option<[u8; 3]>) -> Vec<u8> {
    image(|x, y| {
        let block = (20..50).contains(&x) && (20..50).contains(&y);
        let rim = (25..45).contains(&x) && (53..55).contains(&y);
        if block || rim {
            Some([40, 60, 200])
        } else if (15..55).contains(&x) && (50..53).contains(&y) {
            gap
        } else {
            None
        }
    })
}

#[test]
fn the_contact_search_finds_a_base_rim_below_a_shaded_gap() {
    let boxes = detect(WorkspaceOptions::default(), &block_over_rim(Some(shadow())));
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert_eq!(boxes[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 54.5]);
    // The closing alone joins it too, through the shadow (a gap under 5 px) ...
    let closed = detect(
        WorkspaceOptions {
            contact_search_px: 0,
            ..WorkspaceOptions::default()
        },
        &block_over_rim(Some(shadow())),
    );
    assert_eq!(closed.len(), 1, "{closed:?}");
    assert_eq!(closed[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 54.5]);
    // ... and without either the opening takes the rim.
    let off = detect(
        WorkspaceOptions {
            contact_search_px: 0,
            close_radius_px: 0,
            ..WorkspaceOptions::default()
        },
        &block_over_rim(Some(shadow())),
    );
    assert_eq!(off.len(), 1, "{off:?}");
    assert_eq!(off[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 49.5]);
    // Across bare table the rim is not the block's.
    let bare = detect(WorkspaceOptions::default(), &block_over_rim(None));
    assert_eq!(bare.len(), 1, "{bare:?}");
    assert_eq!(bare[0].bbox_xyxy_px, [19.5, 19.5, 49.5, 49.5]);
}

#[test]
fn the_contact_search_does_not_join_an_object_standing_below() {
    // Two blocks one above the other, 7 rows of shadow between them (more than the merge gap,
    // less than the contact search's reach): two boxes, the upper one's bottom where it ends.
    let frame = image(|x, y| {
        let upper = (20..50).contains(&x) && (5..30).contains(&y);
        let lower = (25..55).contains(&x) && (37..70).contains(&y);
        if upper || lower {
            Some([40, 60, 200])
        } else {
            ((15..60).contains(&x) && (30..37).contains(&y)).then(shadow)
        }
    });
    let mut boxes: Vec<[f64; 4]> = detect(WorkspaceOptions::default(), &frame)
        .iter()
        .map(|b| b.bbox_xyxy_px)
        .collect();
    boxes.sort_by(|a, b| a[1].total_cmp(&b[1]));
    assert_eq!(
        boxes,
        [[19.5, 4.5, 49.5, 29.5], [24.5, 36.5, 54.5, 69.5]],
        "{boxes:?}"
    );
}
