//! The image panel: the frame with its overlays (boxes, labels, the marker, exclusion zones,
//! sheet corners); zoom, pan, and clicks or drags that place the marker's ends, the sheet's corners
//! or an exclusion zone.

use egui::{FontId, Sense, Stroke, StrokeKind, Ui, vec2};

use crate::formats::FrameRecord;
use crate::solver::{DetectionError, Solution, Support};
use crate::ui::work::{End, Purpose};
use crate::ui::{App, Command, accuracy, theme};

/// A result as the label shows it: the distance ± σ, or why there is none.
fn outcome_text(o: &Result<Solution, DetectionError>) -> String {
    match o {
        Ok(s) => crate::formats::distance_text(s.depth.depth_m, s.depth.sigma_depth_m),
        Err(e) => e.to_string(),
    }
}

/// The boxes, contact points and labels of this frame's detections.
fn overlay_ui(
    painter: &egui::Painter,
    app: &App,
    record: &FrameRecord,
    outcomes: Option<&crate::formats::FrameOutcomes>,
) {
    let v = &app.work.view;
    let o = app.state.overlay;
    for (i, d) in record.detections.iter().enumerate() {
        let outcome = outcomes.and_then(|os| os.get(i));
        let color = match outcome {
            Some(Ok(s)) if s.support == Support::Desk => theme::DESK,
            Some(Ok(_)) => theme::AIR,
            Some(Err(_)) => theme::RED,
            None => theme::UNSOLVED,
        };
        if matches!(outcome, Some(Err(_))) && !o.errors {
            continue;
        }
        let [x0, y0, x1, y1] = d.bbox_xyxy_px;
        let rect =
            egui::Rect::from_min_max(v.screen_from_image([x0, y0]), v.screen_from_image([x1, y1]));
        if o.boxes {
            painter.rect_stroke(
                rect,
                0.0,
                Stroke::new(theme::BOX_STROKE_WIDTH, color),
                StrokeKind::Middle,
            );
        }
        if o.contact {
            painter.circle_filled(
                v.screen_from_image([0.5 * (x0 + x1), y1]),
                theme::CONTACT_RADIUS,
                color,
            );
        }
        if o.labels {
            let who = format!(
                "#{} {}",
                d.track_id.map_or("—".to_owned(), |t| t.to_string()),
                d.label.as_deref().unwrap_or("")
            );
            let text = match outcome {
                Some(Ok(s)) => {
                    format!("{who} · {} · {}", s.support.as_str(), outcome_text(&Ok(*s)))
                }
                Some(Err(e)) => format!("{who} · {e}"),
                None => who,
            };
            let galley = painter.layout_no_wrap(
                text,
                FontId::proportional(theme::LABEL_FONT_SIZE),
                theme::LABEL_TEXT,
            );
            let pos = rect.left_top() - vec2(0.0, galley.size().y + theme::LABEL_PADDING);
            painter.rect_filled(
                egui::Rect::from_min_size(pos, galley.size()).expand(theme::LABEL_PADDING),
                theme::LABEL_PADDING,
                theme::LABEL_BACKGROUND,
            );
            painter.galley(pos, galley, theme::LABEL_TEXT);
        }
    }
}

/// The marker's bottom edge and its two ends.
fn marker_overlay_ui(painter: &egui::Painter, app: &App) {
    let v = &app.work.view;
    let ends = [app.work.form.marker_left_px, app.work.form.marker_right_px];
    let edge = Stroke::new(theme::MARKER_STROKE_WIDTH, theme::MARKER);
    let cross = Stroke::new(theme::THIN_STROKE_WIDTH, theme::MARKER);
    let (dx, dy) = (
        vec2(theme::MARKER_CROSS_HALF, 0.0),
        vec2(0.0, theme::MARKER_CROSS_HALF),
    );
    if let [Some(l), Some(r)] = ends {
        painter.line_segment([v.screen_from_image(l), v.screen_from_image(r)], edge);
    }
    for (p, name) in ends.iter().zip(["L", "R"]) {
        if let Some(p) = p {
            let s = v.screen_from_image(*p);
            painter.circle_stroke(s, theme::MARKER_END_RADIUS, edge);
            painter.line_segment([s - dx, s + dx], cross);
            painter.line_segment([s - dy, s + dy], cross);
            painter.text(
                s + theme::MARKER_NAME_OFFSET,
                egui::Align2::LEFT_TOP,
                name,
                FontId::monospace(theme::LABEL_FONT_SIZE),
                theme::MARKER,
            );
        }
    }
}

/// No frame to show (e.g. `deskrange gui --profile P` alone): say what is open and offer what
/// to open next, as buttons, in the middle of the view.
fn empty_view_ui(ui: &mut Ui, rect: egui::Rect, app: &App, commands: &mut Vec<Command>) {
    let opened = app.work.profile_path.as_ref().map(|p| {
        format!(
            "Profile {} is open; it needs its camera's frames.",
            p.display()
        )
    });
    let mut child = ui.new_child(
        egui::UiBuilder::new()
            .max_rect(rect.shrink(theme::EMPTY_VIEW_MARGIN))
            .layout(egui::Layout::top_down(egui::Align::Center)),
    );
    child.add_space(rect.height() * 0.4);
    let hint = |t: &str| {
        egui::RichText::new(t)
            .size(theme::HINT_FONT_SIZE)
            .color(theme::HINT)
    };
    if let Some(o) = opened {
        child.label(hint(&o));
    }
    child.label(hint(
        "No frame yet: open images, a folder or a video (File > Open images…), drop files here, or connect a camera or stream (Live source, in the side panel).",
    ));
    if child.button("Open images…").clicked() {
        commands.push(Command::OpenDialog(Purpose::OpenImages));
    }
    if child.button("Load demo").clicked() {
        commands.push(Command::LoadDemo);
    }
}

/// The image with its overlays; zoom with the wheel, pan by dragging, click or drag marker ends.
pub fn image_panel_ui(ui: &mut Ui, app: &mut App, commands: &mut Vec<Command>) {
    egui::CentralPanel::default().show(ui, |ui| {
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        app.work.view.set_rect(rect);
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, theme::BACKGROUND);
        let Some(texture) = app
            .work
            .playback
            .texture
            .as_ref()
            .map(egui::TextureHandle::id)
        else {
            empty_view_ui(ui, rect, app, commands);
            return;
        };
        let image_rect = app.work.view.image_rect();
        painter.image(
            texture,
            image_rect,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            egui::Color32::WHITE,
        );
        if app.state.overlay.grid {
            app.work.view.grid_ui(&painter);
        }
        if let Some((record, outcomes)) = app.current_detections() {
            overlay_ui(&painter, app, record, outcomes);
            if app.state.overlay.boxes {
                crate::ui::hands::hands_overlay_ui(&painter, app, record);
            }
        }
        crate::ui::table_grid::table_grid_overlay_ui(&painter, app);
        crate::ui::fused_view::fused_view_overlay_ui(&painter, app);
        crate::ui::camera_calib::corners_overlay_ui(&painter, app);
        if app.state.overlay.smooth
            && let Some(i) = app.current_record_index()
        {
            crate::ui::smooth::smoothed_overlay_ui(&painter, app, i);
        }
        if app.state.overlay.mask {
            super::mask::mask_overlay_ui(&painter, app);
        }
        if app.state.overlay.marker {
            marker_overlay_ui(&painter, app);
        }
        accuracy::sheet_overlay_ui(&painter, app);
        crate::ui::compare::compare_overlay_ui(&painter, app);
        // Input.
        let hover = response.hover_pos();
        app.work.pointer.cursor_px = hover.map(|p| app.work.view.image_from_screen(p));
        if let Some(p) = hover {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let factor = zoom * (scroll * theme::WHEEL_ZOOM_PER_POINT).exp();
            if (factor - 1.0).abs() > 1e-4 {
                app.work.view.zoom_about(p, factor);
            }
        }
        let near_end = |app: &App, s: egui::Pos2| -> Option<End> {
            [
                (End::Left, app.work.form.marker_left_px),
                (End::Right, app.work.form.marker_right_px),
            ]
            .into_iter()
            .filter_map(|(e, p)| p.map(|p| (e, app.work.view.screen_from_image(p).distance(s))))
            .filter(|(_, d)| *d <= theme::MARKER_GRAB_RADIUS)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(e, _)| e)
        };
        zones_overlay_ui(&painter, app);
        if app.work.pointer.painting_zone {
            zone_painting_ui(&painter, &response, app, commands);
            return;
        }
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(p) = response.interact_pointer_pos()
        {
            app.work.pointer.drag = near_end(app, p);
        }
        if response.dragged() {
            match (app.work.pointer.drag, response.interact_pointer_pos()) {
                (Some(end), Some(p)) if response.dragged_by(egui::PointerButton::Primary) => {
                    let at = app.work.view.image_from_screen(p);
                    commands.push(Command::MoveMarkerEnd(end, at));
                }
                _ => app.work.view.pan(response.drag_delta()),
            }
        }
        if response.drag_stopped() {
            app.work.pointer.drag = None;
        }
        if response.clicked()
            && app.work.sheet.picking
            && let Some(p) = response.interact_pointer_pos()
        {
            let at = app.work.view.image_from_screen(p);
            commands.push(Command::PlaceSheetCorner(at));
        } else if response.clicked()
            && let (Some(end), Some(p)) = (app.work.pointer.pick, response.interact_pointer_pos())
        {
            let at = app.work.view.image_from_screen(p);
            commands.push(Command::PlaceMarkerEnd(end, at));
        }
        let pointer = &app.work.pointer;
        if (pointer.pick.is_some() || pointer.drag.is_some() || app.work.sheet.picking)
            && app.work.view.zoom < theme::LOUPE_BELOW_ZOOM
            && let (Some(p), Some(at)) = (hover, pointer.cursor_px)
        {
            app.work.view.loupe_ui(&painter, texture, p, at);
        }
    });
}

/// The false-hit filter's exclusion zones.
fn zones_overlay_ui(painter: &egui::Painter, app: &App) {
    for z in &app.state.detect.filter.zones {
        let points: Vec<egui::Pos2> = z
            .polygon_px
            .iter()
            .map(|p| app.work.view.screen_from_image(*p))
            .collect();
        painter.add(egui::Shape::convex_polygon(
            points.clone(),
            theme::ZONE_FILL,
            Stroke::new(theme::ZONE_STROKE_WIDTH, theme::ZONE_STROKE),
        ));
        if let Some(first) = points.first() {
            painter.text(
                *first + theme::ZONE_NAME_OFFSET,
                egui::Align2::LEFT_TOP,
                format!("excluded: {}", z.name),
                FontId::proportional(theme::ZONE_FONT_SIZE),
                theme::ZONE_TEXT,
            );
        }
    }
}

/// Dragging paints a rectangular exclusion zone (the false-hit filter's).
fn zone_painting_ui(
    painter: &egui::Painter,
    response: &egui::Response,
    app: &mut App,
    commands: &mut Vec<Command>,
) {
    let at = response
        .interact_pointer_pos()
        .map(|p| app.work.view.image_from_screen(p));
    if response.drag_started_by(egui::PointerButton::Primary) {
        // Where the button went down, not where the drag was recognised.
        let origin = response.ctx.input(|i| i.pointer.press_origin());
        app.work.pointer.zone_start_px = origin.map(|p| app.work.view.image_from_screen(p)).or(at);
    }
    if let (Some(a), Some(b)) = (app.work.pointer.zone_start_px, at) {
        let r = egui::Rect::from_two_pos(
            app.work.view.screen_from_image(a),
            app.work.view.screen_from_image(b),
        );
        painter.rect_stroke(
            r,
            0.0,
            Stroke::new(theme::ZONE_STROKE_WIDTH, theme::ZONE_STROKE),
            StrokeKind::Middle,
        );
        if response.drag_stopped() {
            commands.push(Command::FinishZone(a, b));
        }
    }
}
