//! Every invalid profile is refused with a message naming the field and the rule.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    clippy::needless_range_loop
)]

use deskrange::solver::Profile;

const GOOD: &str = r#"schema = "deskrange/profile@1"
name = "bench"

[camera]
width_px = 1280
height_px = 800
fx_px = 905.1
fy_px = 905.3
cx_px = 640.2
cy_px = 399.7
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]

[workspace]
camera_height_m = 0.58
camera_tilt_deg = 35.0
marker_width_m = 0.063
marker_distance_m = 0.52
camera_offset_m = 0.0

[marker]
left_px = [614.2, 734.8]
right_px = [700.1, 734.9]
"#;

fn refused(text: &str) -> String {
    match Profile::load_str(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn with(from: &str, to: &str) -> String {
    assert!(GOOD.contains(from), "{from}");
    GOOD.replacen(from, to, 1)
}

#[test]
fn the_good_profile_and_the_contract_example_load() {
    Profile::load_str(GOOD).unwrap();
    // The file contract's own example, world_from_camera rounded to two digits, loads too.
    let example = format!(
        "{GOOD}\n[world_from_camera]\nmatrix = [0.0, -0.57, 0.82, 0.0,  -1.0, 0.0, 0.0, 0.0,  0.0, -0.82, -0.57, 0.58,  0.0, 0.0, 0.0, 1.0]\n"
    );
    Profile::load_str(&example).unwrap();
    // The paper's Pix_mark form.
    let direct = with(
        "left_px = [614.2, 734.8]\nright_px = [700.1, 734.9]",
        "width_px = 52.0\nbottom_v_px = 790.0",
    );
    Profile::load_str(&direct).unwrap();
}

#[test]
fn each_bad_value_names_its_field_and_rule() {
    let cases: Vec<(String, &[&str])> = vec![
        (
            with("camera_height_m = 0.58", "camera_height_m = -0.5"),
            &["workspace.camera_height_m must be > 0, got -0.5"],
        ),
        (
            with("camera_height_m = 0.58", "camera_height_m = 0.0"),
            &["workspace.camera_height_m must be > 0"],
        ),
        (
            with("camera_height_m = 0.58", "camera_height_m = nan"),
            &["workspace.camera_height_m must be a finite number, got NaN"],
        ),
        (
            with("camera_height_m = 0.58", "camera_height_m = inf"),
            &["workspace.camera_height_m must be a finite number, got inf"],
        ),
        (
            with("camera_tilt_deg = 35.0", "camera_tilt_deg = 0.0"),
            &["workspace.camera_tilt_deg must be in (0°, 90°)", "got 0"],
        ),
        (
            with("camera_tilt_deg = 35.0", "camera_tilt_deg = 90.0"),
            &["workspace.camera_tilt_deg must be in (0°, 90°)", "got 90"],
        ),
        (
            with("camera_tilt_deg = 35.0", "camera_tilt_deg = -10.0"),
            &["workspace.camera_tilt_deg", "got -10"],
        ),
        (
            with("camera_tilt_deg = 35.0", "camera_tilt_deg = 120.0"),
            &["workspace.camera_tilt_deg", "got 120"],
        ),
        (
            with("camera_tilt_deg = 35.0", "camera_tilt_deg = -inf"),
            &["workspace.camera_tilt_deg must be a finite number"],
        ),
        (
            with("marker_width_m = 0.063", "marker_width_m = 0.0"),
            &["workspace.marker_width_m must be > 0, got 0"],
        ),
        (
            with("marker_distance_m = 0.52", "marker_distance_m = nan"),
            &["workspace.marker_distance_m must be a finite number"],
        ),
        (
            with("marker_distance_m = 0.52", "marker_distance_m = -1.0"),
            &["derived L", "Eq. 13", "must be > 0"],
        ),
        (
            with("camera_offset_m = 0.0", "camera_offset_m = inf"),
            &["workspace.camera_offset_m must be a finite number"],
        ),
        (
            with("right_px = [700.1, 734.9]", "right_px = [614.2, 734.9]"),
            &["marker width in pixels", "must be > 0, got 0"],
        ),
        (
            with("right_px = [700.1, 734.9]", "right_px = [700.1, nan]"),
            &["marker.right_px[1] must be a finite number"],
        ),
        (
            with("right_px = [700.1, 734.9]", ""),
            &["[marker]", "only one end"],
        ),
        (
            with(
                "right_px = [700.1, 734.9]",
                "right_px = [700.1, 734.9]\nwidth_px = 50.0",
            ),
            &["[marker]", "not both"],
        ),
        (
            with(
                "left_px = [614.2, 734.8]\nright_px = [700.1, 734.9]",
                "width_px = 0.0\nbottom_v_px = 700.0",
            ),
            &["marker.width_px must be > 0, got 0"],
        ),
        (
            with(
                "left_px = [614.2, 734.8]\nright_px = [700.1, 734.9]",
                "width_px = 50.0",
            ),
            &["width_px and bottom_v_px must come together"],
        ),
        (
            with("left_px = [614.2, 734.8]\nright_px = [700.1, 734.9]", ""),
            &["[marker]", "neither"],
        ),
        (
            with("fx_px = 905.1", "fx_px = -905.1"),
            &["camera.fx_px must be > 0, got -905.1"],
        ),
        (
            with("fy_px = 905.3", "fy_px = 0.0"),
            &["camera.fy_px must be > 0"],
        ),
        (
            with("cx_px = 640.2", "cx_px = nan"),
            &["camera.cx_px must be a finite number"],
        ),
        (
            with("width_px = 1280", "width_px = 0"),
            &["camera.width_px must be > 0"],
        ),
        (with("width_px = 1280", "width_px = -5"), &["width_px"]),
        (
            with(
                "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
                "distortion = [0.1, 0.0, 0.0]",
            ),
            &[
                "camera.distortion must be 4 or 5 coefficients",
                "got 3 coefficients",
            ],
        ),
        (
            with(
                "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
                "distortion = [0.1, nan, 0.0, 0.0]",
            ),
            &["camera.distortion[1] must be a finite number"],
        ),
        (
            with(
                "schema = \"deskrange/profile@1\"",
                "schema = \"deskrange/profile@2\"",
            ),
            &[
                "unknown schema \"deskrange/profile@2\"",
                "deskrange/profile@1",
            ],
        ),
        (
            with("schema = \"deskrange/profile@1\"", ""),
            &["schema is missing"],
        ),
        (with("[workspace]", "[workspace_typo]"), &["workspace_typo"]),
        (
            with("camera_offset_m = 0.0", "camera_ofset_m = 0.0"),
            &["camera_ofset_m"],
        ),
        (with("camera_height_m = 0.58\n", ""), &["camera_height_m"]),
        (
            with("camera_height_m = 0.58", "camera_height_m = \"tall\""),
            &["camera_height_m"],
        ),
        (
            format!("{GOOD}\n[uncertainty]\ncamera_tilt_deg = -1.0\n"),
            &["uncertainty.camera_tilt_deg must be >= 0, got -1"],
        ),
        (
            format!("{GOOD}\n[uncertainty]\nbox_edge_px = nan\n"),
            &["uncertainty.box_edge_px must be a finite number"],
        ),
        (
            format!("{GOOD}\n[world_from_camera]\nmatrix = [1.0, 0.0, 0.0]\n"),
            &[
                "world_from_camera.matrix must be 16 numbers",
                "got 3 numbers",
            ],
        ),
        (
            format!(
                "{GOOD}\n[world_from_camera]\nmatrix = [2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]\n"
            ),
            &["world_from_camera.matrix must be a rigid transform"],
        ),
        (
            format!(
                "{GOOD}\n[world_from_camera]\nmatrix = [-1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]\n"
            ),
            &[
                "world_from_camera.matrix must be a rigid transform",
                "det = -1",
            ],
        ),
        (
            format!(
                "{GOOD}\n[world_from_camera]\nmatrix = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 1.0]\n"
            ),
            &["last row is [0, 0, 0, 1]"],
        ),
        (
            format!(
                "{GOOD}\n[world_from_camera]\nmatrix = [1.0, 0.0, 0.0, nan, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]\n"
            ),
            &["world_from_camera.matrix[3] must be a finite number"],
        ),
        (
            "this is = not [toml".to_owned(),
            &["not a valid deskrange profile"],
        ),
    ];
    for (text, expected) in &cases {
        let message = refused(text);
        for part in *expected {
            assert!(message.contains(part), "expected {part:?} in {message:?}");
        }
    }
}

#[test]
fn missing_sections_are_named() {
    let start = GOOD.find("[workspace]").unwrap();
    let end = GOOD.find("[marker]").unwrap();
    let no_workspace = format!("{}{}", &GOOD[..start], &GOOD[end..]);
    assert!(refused(&no_workspace).contains("[workspace] is missing"));
    let no_marker = &GOOD[..end];
    assert!(refused(no_marker).contains("[marker] is missing"));
}

#[test]
fn a_strongly_distorted_click_outside_the_lens_model_is_refused() {
    let text = with(
        "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
        "distortion = [-0.9, 0.0, 0.0, 0.0, 0.0]",
    )
    .replace("left_px = [614.2, 734.8]", "left_px = [-4000.0, 3000.0]");
    let message = refused(&text);
    assert!(message.contains("marker.left_px"), "{message}");
}

#[test]
fn save_and_reload_round_trip() {
    let (profile, cal) = Profile::load_str(GOOD).unwrap();
    let text = profile.to_toml_string().unwrap();
    assert!(
        text.starts_with("schema = \"deskrange/profile@1\""),
        "{text}"
    );
    let (again, cal2) = Profile::load_str(&text).unwrap();
    assert_eq!(profile, again);
    assert_eq!(cal, cal2);
}
