//! The app's colours and sizes, in one place: every panel and the image view draw with these.
//!
//! Sizes are egui points (screen pixels at 100 % scale) unless the name says otherwise.

use egui::{Color32, Vec2, vec2};

// Colours: what a thing is.

/// Errors and failed detections.
pub const RED: Color32 = Color32::from_rgb(230, 70, 60);
/// Objects on the desk; "calibrated", "streaming".
pub const DESK: Color32 = Color32::from_rgb(70, 210, 110);
/// Objects in the air; warnings.
pub const AIR: Color32 = Color32::from_rgb(255, 170, 40);
/// The marker's edge and ends, and the loupe's cross-hair.
pub const MARKER: Color32 = Color32::from_rgb(255, 60, 200);
/// A detection with no result (no calibration yet).
pub const UNSOLVED: Color32 = Color32::LIGHT_GRAY;
/// A track's Kalman-filtered point (View › Smoothed tracks).
pub const SMOOTHED: Color32 = Color32::from_rgb(235, 235, 255);
/// The table grid (View › Table grid).
pub const TABLE_GRID: Color32 = Color32::from_rgba_premultiplied(90, 200, 255, 160);
/// Hand skeletons and grasp points.
pub const HAND: Color32 = Color32::from_rgb(120, 220, 255);
/// A hand whose object is ready to be handed over.
pub const HANDOVER: Color32 = Color32::from_rgb(255, 230, 40);
/// Where a moving track is predicted to stop.
pub const MOTION_END: Color32 = Color32::from_rgb(200, 90, 255);
/// Behind the image, and the window's clear colour.
pub const BACKGROUND: Color32 = Color32::from_gray(24);
/// The hint drawn where the image will be.
pub const HINT: Color32 = Color32::GRAY;
/// Text of the labels over the image.
pub const LABEL_TEXT: Color32 = Color32::WHITE;
/// The box behind a label over the image.
pub const LABEL_BACKGROUND: Color32 = Color32::from_black_alpha(170);
/// An exclusion zone's fill.
pub const ZONE_FILL: Color32 = Color32::from_rgba_unmultiplied_const(220, 40, 40, 50);
/// An exclusion zone's outline (and the one being painted).
pub const ZONE_STROKE: Color32 = Color32::from_rgb(220, 60, 60);
/// An exclusion zone's name.
pub const ZONE_TEXT: Color32 = Color32::from_rgb(255, 120, 120);
/// The pixel grid.
pub const GRID: Color32 = Color32::from_black_alpha(60);
/// The loupe's frame behind its pixels.
pub const LOUPE_BACKGROUND: Color32 = Color32::BLACK;
/// The loupe's border.
pub const LOUPE_BORDER: Color32 = Color32::WHITE;

// Panels and widgets.

/// Initial width of the calibration side panel.
pub const SIDE_PANEL_WIDTH: f32 = 330.0;
/// Initial width of the results panel.
pub const RESULTS_PANEL_WIDTH: f32 = 520.0;
/// The label in front of a form field.
pub const FIELD_LABEL_SIZE: Vec2 = vec2(130.0, 18.0);
/// A form field.
pub const FIELD_WIDTH: f32 = 110.0;
/// The slot beside a field that holds its error mark, points.
pub const ERROR_SLOT_WIDTH: f32 = 18.0;
/// One distortion coefficient's field.
pub const DISTORTION_FIELD_WIDTH: f32 = 48.0;
/// The path field of a path dialog.
pub const PATH_FIELD_WIDTH: f32 = 360.0;
/// The re-marking comparison window.
pub const REMARK_WINDOW_WIDTH: f32 = 460.0;
/// Where the re-marking window sits, from the window's bottom-right corner.
pub const REMARK_WINDOW_OFFSET: [f32; 2] = [-12.0, -36.0];
/// Drag speed of a marker end's u / v fields, pixels per point dragged.
pub const MARKER_DRAG_SPEED_PX: f64 = 0.05;
/// Narrowest results column.
pub const TABLE_COLUMN_MIN_WIDTH: f32 = 34.0;
/// Results table header row.
pub const TABLE_HEADER_HEIGHT: f32 = 20.0;
/// Results table row.
pub const TABLE_ROW_HEIGHT: f32 = 18.0;
/// The tape-measure field in a results row.
pub const TAPE_FIELD_WIDTH: f32 = 56.0;

// The image and its overlays.

/// A detection box's outline.
pub const BOX_STROKE_WIDTH: f32 = 2.0;
/// The contact point (box bottom centre).
pub const CONTACT_RADIUS: f32 = 3.5;
/// Labels over the image (detections, marker ends).
pub const LABEL_FONT_SIZE: f32 = 13.0;
/// Between a label and its box, and the margin and corner radius of the box behind it.
pub const LABEL_PADDING: f32 = 2.0;
/// The marker's bottom edge and its end circles.
pub const MARKER_STROKE_WIDTH: f32 = 2.0;
/// A marker end's circle.
pub const MARKER_END_RADIUS: f32 = 6.0;
/// Half the length of a marker end's cross.
pub const MARKER_CROSS_HALF: f32 = 9.0;
/// A marker end's cross, the pixel grid, the loupe's cross-hair and border.
pub const THIN_STROKE_WIDTH: f32 = 1.0;
/// Where a marker end's name sits from its centre.
pub const MARKER_NAME_OFFSET: Vec2 = vec2(8.0, -16.0);
/// A press this close to a marker end drags it.
pub const MARKER_GRAB_RADIUS: f32 = 10.0;
/// An exclusion zone's outline.
pub const ZONE_STROKE_WIDTH: f32 = 1.5;
/// An exclusion zone's name.
pub const ZONE_FONT_SIZE: f32 = 12.0;
/// Where a zone's name sits from its first corner.
pub const ZONE_NAME_OFFSET: Vec2 = vec2(4.0, 4.0);
/// The "no frame yet" hint.
pub const HINT_FONT_SIZE: f32 = 16.0;
/// Margin of the empty view's text from the view's edges, points.
pub const EMPTY_VIEW_MARGIN: f32 = 24.0;
/// Wheel zoom: the zoom factor is `exp(scroll × this)` per point scrolled.
pub const WHEEL_ZOOM_PER_POINT: f32 = 0.003;
/// The loupe is shown while placing points only below this zoom (screen points per pixel).
pub const LOUPE_BELOW_ZOOM: f32 = 6.0;
/// The pixel grid is drawn from this zoom on (screen points per pixel).
pub const GRID_FROM_ZOOM: f32 = 8.0;
/// Image pixels the loupe shows either side of its centre.
pub const LOUPE_HALF_PX: f32 = 10.5;
/// The loupe's magnification, screen points per image pixel.
pub const LOUPE_SCALE: f32 = 8.0;
/// The loupe's distance from the cursor.
pub const LOUPE_OFFSET: f32 = 24.0;
/// The loupe's frame margin and corner radius.
pub const LOUPE_FRAME: f32 = 2.0;

// The window.

/// Initial window size when none is given.
pub const WINDOW_SIZE: [f32; 2] = [1400.0, 860.0];
