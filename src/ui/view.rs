//! The image view: zoom (wheel, 1/20× to 64×) and pan (drag), a pixel grid and a loupe when
//! zoomed, and the mapping between image pixels and screen points.
//!
//! Image pixel centres sit at integer coordinates (as in OpenCV and `deskrange synth`): pixel
//! `(i, j)` covers `[i − ½, i + ½] × [j − ½, j + ½]`.

use egui::{Color32, Pos2, Rect, Stroke, StrokeKind, TextureId, Vec2, pos2, vec2};

use super::theme;

/// Zoom limits, screen points per image pixel.
pub const ZOOM_RANGE: (f32, f32) = (0.05, 64.0);

/// Zoom and pan of the image view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageView {
    /// Screen points per image pixel.
    pub zoom: f32,
    /// Screen offset of the image's top-left corner from the view's top-left corner.
    pub offset: Vec2,
    /// Fit the image to the view on the next frame.
    pub fit_pending: bool,
    /// Keep the image fitted while the view's size changes (the window or a panel resized),
    /// until the operator zooms or pans; *Zoom to fit* turns it back on.
    pub follow_fit: bool,
    /// The view's screen rectangle in the last frame.
    pub rect: Rect,
    /// The image size in pixels.
    pub image_size: [u32; 2],
}

impl Default for ImageView {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            offset: Vec2::ZERO,
            fit_pending: true,
            follow_fit: true,
            rect: Rect::NOTHING,
            image_size: [0, 0],
        }
    }
}

impl ImageView {
    /// The screen point of an image point (pixels, centres at integers).
    pub fn screen_from_image(&self, p: [f64; 2]) -> Pos2 {
        self.rect.min
            + self.offset
            + vec2(
                (p[0] as f32 + 0.5) * self.zoom,
                (p[1] as f32 + 0.5) * self.zoom,
            )
    }

    /// The image point under a screen point (sub-pixel).
    pub fn image_from_screen(&self, s: Pos2) -> [f64; 2] {
        let d = s - self.rect.min - self.offset;
        [
            f64::from(d.x / self.zoom) - 0.5,
            f64::from(d.y / self.zoom) - 0.5,
        ]
    }

    /// The image's screen rectangle.
    pub fn image_rect(&self) -> Rect {
        let [w, h] = self.image_size;
        Rect::from_min_size(
            self.rect.min + self.offset,
            vec2(w as f32 * self.zoom, h as f32 * self.zoom),
        )
    }

    /// Place the view at `rect` for this frame, fitting the image when a fit is pending or the
    /// view is following the fit and its size changed.
    pub fn set_rect(&mut self, rect: Rect) {
        let resized = (rect.size() - self.rect.size()).length() > 0.5;
        self.rect = rect;
        if self.image_size[0] > 0 && (self.fit_pending || (self.follow_fit && resized)) {
            self.fit();
        }
    }

    /// The operator moved the image by `delta` screen points: it no longer follows the fit.
    pub fn pan(&mut self, delta: Vec2) {
        if delta != Vec2::ZERO {
            self.offset += delta;
            self.follow_fit = false;
        }
    }

    /// Fit the whole image into the view, centred.
    pub fn fit(&mut self) {
        let [w, h] = self.image_size;
        if w == 0 || h == 0 || self.rect.width() <= 0.0 {
            return;
        }
        let zoom = (self.rect.width() / w as f32).min(self.rect.height() / h as f32);
        self.zoom = zoom.clamp(ZOOM_RANGE.0, ZOOM_RANGE.1);
        let size = vec2(w as f32 * self.zoom, h as f32 * self.zoom);
        self.offset = (self.rect.size() - size) * 0.5;
        self.fit_pending = false;
        self.follow_fit = true;
    }

    /// Zoom by `factor` keeping the image point under `anchor` (a screen point) in place.
    pub fn zoom_about(&mut self, anchor: Pos2, factor: f32) {
        let before = self.image_from_screen(anchor);
        self.zoom = (self.zoom * factor).clamp(ZOOM_RANGE.0, ZOOM_RANGE.1);
        let after = self.screen_from_image(before);
        self.offset += anchor - after;
        self.follow_fit = false;
    }

    /// Draw the pixel grid over the visible part of the image (only when zoomed in ≥ 8×).
    pub fn grid_ui(&self, painter: &egui::Painter) {
        if self.zoom < theme::GRID_FROM_ZOOM {
            return;
        }
        let visible = self.image_rect().intersect(self.rect);
        if !visible.is_positive() {
            return;
        }
        let a = self.image_from_screen(visible.min);
        let b = self.image_from_screen(visible.max);
        let stroke = Stroke::new(theme::THIN_STROKE_WIDTH, theme::GRID);
        let mut i = (a[0] + 0.5).floor();
        while i <= b[0] + 0.5 {
            let x = self.screen_from_image([i - 0.5, 0.0]).x;
            painter.line_segment([pos2(x, visible.min.y), pos2(x, visible.max.y)], stroke);
            i += 1.0;
        }
        let mut j = (a[1] + 0.5).floor();
        while j <= b[1] + 0.5 {
            let y = self.screen_from_image([0.0, j - 0.5]).y;
            painter.line_segment([pos2(visible.min.x, y), pos2(visible.max.x, y)], stroke);
            j += 1.0;
        }
    }

    /// A magnifier next to the cursor: 21×21 image pixels around `at` at 8 points per pixel,
    /// with a cross-hair on the exact sub-pixel point.
    pub fn loupe_ui(
        &self,
        painter: &egui::Painter,
        texture: TextureId,
        cursor: Pos2,
        at: [f64; 2],
    ) {
        let [w, h] = self.image_size;
        if w == 0 || h == 0 {
            return;
        }
        let half_px = theme::LOUPE_HALF_PX;
        let size = 2.0 * half_px * theme::LOUPE_SCALE;
        let gap = theme::LOUPE_OFFSET;
        let mut min = cursor + vec2(gap, gap);
        if min.x + size > self.rect.max.x {
            min.x = cursor.x - gap - size;
        }
        if min.y + size > self.rect.max.y {
            min.y = cursor.y - gap - size;
        }
        let screen = Rect::from_min_size(min, vec2(size, size));
        let (cx, cy) = (at[0] as f32 + 0.5, at[1] as f32 + 0.5);
        let uv = Rect::from_min_max(
            pos2((cx - half_px) / w as f32, (cy - half_px) / h as f32),
            pos2((cx + half_px) / w as f32, (cy + half_px) / h as f32),
        );
        painter.rect_filled(
            screen.expand(theme::LOUPE_FRAME),
            theme::LOUPE_FRAME,
            theme::LOUPE_BACKGROUND,
        );
        painter.image(texture, screen, uv, Color32::WHITE);
        let c = screen.center();
        let cross = Stroke::new(theme::THIN_STROKE_WIDTH, theme::MARKER);
        painter.line_segment([pos2(screen.min.x, c.y), pos2(screen.max.x, c.y)], cross);
        painter.line_segment([pos2(c.x, screen.min.y), pos2(c.x, screen.max.y)], cross);
        painter.rect_stroke(
            screen,
            theme::LOUPE_FRAME,
            Stroke::new(theme::THIN_STROKE_WIDTH, theme::LOUPE_BORDER),
            StrokeKind::Outside,
        );
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn screen_and_image_points_invert_and_zoom_keeps_the_anchor() {
        let mut v = ImageView {
            rect: Rect::from_min_size(pos2(100.0, 50.0), vec2(800.0, 500.0)),
            image_size: [1280, 800],
            ..ImageView::default()
        };
        v.fit();
        assert!((v.zoom - 0.625).abs() < 1e-6);
        let p = [613.25, 377.5];
        let s = v.screen_from_image(p);
        let back = v.image_from_screen(s);
        assert!((back[0] - p[0]).abs() < 1e-3 && (back[1] - p[1]).abs() < 1e-3);
        v.zoom_about(s, 16.0);
        let s2 = v.screen_from_image(p);
        assert!((s2 - s).length() < 1e-2);
        v.zoom_about(s, 1000.0);
        assert_eq!(v.zoom, ZOOM_RANGE.1);
    }

    #[test]
    fn the_image_follows_the_panel_until_zoomed_or_panned() {
        let mut v = ImageView {
            image_size: [1280, 800],
            ..ImageView::default()
        };
        // The first frame's panel is small; the next one has its settled size.
        v.set_rect(Rect::from_min_size(pos2(0.0, 0.0), vec2(400.0, 300.0)));
        assert!((v.zoom - 0.3125).abs() < 1e-6);
        v.set_rect(Rect::from_min_size(pos2(0.0, 0.0), vec2(1100.0, 800.0)));
        assert!((v.zoom - 1100.0 / 1280.0).abs() < 1e-6, "{}", v.zoom);
        assert!(v.image_rect().width() <= 1100.0 + 1e-3);
        // Zoomed by the operator: a resize keeps the operator's zoom.
        v.zoom_about(pos2(500.0, 400.0), 2.0);
        let zoom = v.zoom;
        v.set_rect(Rect::from_min_size(pos2(0.0, 0.0), vec2(900.0, 700.0)));
        assert_eq!(v.zoom, zoom);
        // Zoom to fit: following again.
        v.fit_pending = true;
        v.set_rect(Rect::from_min_size(pos2(0.0, 0.0), vec2(900.0, 700.0)));
        assert!((v.zoom - 900.0 / 1280.0).abs() < 1e-6);
        v.pan(vec2(10.0, 0.0));
        v.set_rect(Rect::from_min_size(pos2(0.0, 0.0), vec2(1000.0, 700.0)));
        assert!((v.zoom - 900.0 / 1280.0).abs() < 1e-6);
    }
}
