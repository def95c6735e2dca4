//! Transfer-function editor for `color.colormap`: the field's histogram (linear or log
//! counts) behind the opacity curve, draggable control points (x = normalised value,
//! y = opacity), a colour strip, presets and a colour picker for the selected point.
//!
//! It edits the colormap node's params only: the colormap and the nodes it feeds re-run,
//! nothing upstream (the field keeps its revision, so no volume is uploaded again).

use egui::{Color32, Pos2, Rect, Sense, Stroke, Ui};

use super::worker::Histogram;
use crate::data::{ControlPoint, PRESETS};
use crate::modules::color::colormap::{build, ColormapParams, RangeMode};

/// Editor state kept across frames.
pub struct TfState {
    /// Histogram counts on a log scale: the default, since the background of a scan is
    /// often most of its voxels (75 % of the MNI template), and on a linear scale its one
    /// bin flattens every other.
    pub log_scale: bool,
    pub selected: Option<usize>,
}

impl Default for TfState {
    fn default() -> Self {
        TfState {
            log_scale: true,
            selected: None,
        }
    }
}

/// The points the editor shows: explicit ones, or the preset's (seeded on first edit).
pub fn effective_points(p: &ColormapParams) -> Vec<ControlPoint> {
    if !p.points.is_empty() {
        return p.points.clone();
    }
    build(p, (0.0, 1.0))
        .map(|tf| tf.points().to_vec())
        .unwrap_or_default()
}

fn lerp_point(points: &[ControlPoint], x: f64) -> ControlPoint {
    let mut rgb = [1.0f32; 3];
    let mut opacity = 0.5;
    if let Some(i) = points.iter().position(|p| p.x >= x) {
        if i == 0 {
            rgb = points[0].rgb;
            opacity = points[0].opacity;
        } else {
            let (a, b) = (&points[i - 1], &points[i]);
            let t = if b.x > a.x {
                ((x - a.x) / (b.x - a.x)) as f32
            } else {
                0.0
            };
            for ((c, ca), cb) in rgb.iter_mut().zip(a.rgb).zip(b.rgb) {
                *c = ca + (cb - ca) * t;
            }
            opacity = a.opacity + (b.opacity - a.opacity) * t;
        }
    } else if let Some(last) = points.last() {
        rgb = last.rgb;
        opacity = last.opacity;
    }
    ControlPoint { x, rgb, opacity }
}

/// A dragged point's position to 1/10 000 of the map's range (finer than a pixel of any
/// plot), so that a saved project reads `x: 0.5986`, not `x: 0.5986078977584839`.
fn tidy_x(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

/// An opacity or colour channel to 1/10 000 (finer than the 1/255 of an 8-bit colour):
/// the nearest f32 to a 4-decimal number, which RON writes in those decimals.
fn tidy_f32(v: f32) -> f32 {
    (v * 1e4).round() / 1e4
}

fn to_color(rgb: [f32; 3]) -> Color32 {
    let c = rgb.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
    Color32::from_rgb(c[0], c[1], c[2])
}

/// Shows the editor; returns new params when the user changed something.
pub fn tf_ui(
    ui: &mut Ui,
    p: &ColormapParams,
    hist: Option<&Histogram>,
    state: &mut TfState,
) -> Option<ColormapParams> {
    let mut out: Option<ColormapParams> = None;
    ui.horizontal(|ui| {
        ui.menu_button("Presets", |ui| {
            for name in PRESETS {
                if ui.button(*name).clicked() {
                    out = Some(ColormapParams {
                        preset: name.to_string(),
                        points: vec![],
                        ..p.clone()
                    });
                    state.selected = None;
                    ui.close();
                }
            }
        });
        ui.weak(if p.points.is_empty() {
            p.preset.clone()
        } else {
            format!("{} points", p.points.len())
        });
        ui.checkbox(&mut state.log_scale, "log")
            .on_hover_text("histogram counts on a log scale (uncheck for linear)");
    });
    let mut points = effective_points(p);
    let width = ui.available_width().clamp(120.0, 600.0);
    let (rect, resp) = ui.allocate_exact_size(egui::vec2(width, 120.0), Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, Color32::from_gray(24));
    // Histogram.
    if let Some(h) = hist {
        let f = |c: u64| {
            if state.log_scale {
                (c as f64 + 1.0).ln()
            } else {
                c as f64
            }
        };
        let maxc = h.counts.iter().map(|&c| f(c)).fold(0.0, f64::max).max(1e-9);
        let n = h.counts.len().max(1) as f32;
        for (i, &c) in h.counts.iter().enumerate() {
            let x0 = rect.left() + rect.width() * i as f32 / n;
            let x1 = rect.left() + rect.width() * (i + 1) as f32 / n;
            let y = rect.bottom() - rect.height() * (f(c) / maxc) as f32;
            painter.rect_filled(
                Rect::from_min_max(Pos2::new(x0, y), Pos2::new(x1, rect.bottom())),
                0.0,
                Color32::from_gray(70),
            );
        }
    }
    let to_screen = |cp: &ControlPoint| {
        Pos2::new(
            rect.left() + rect.width() * cp.x as f32,
            rect.bottom() - rect.height() * cp.opacity,
        )
    };
    let line: Vec<Pos2> = points.iter().map(to_screen).collect();
    painter.add(egui::Shape::line(
        line.clone(),
        Stroke::new(1.5, Color32::WHITE),
    ));
    let pointer = resp.interact_pointer_pos().or(resp.hover_pos());
    // The control point within 10 px of a position, the nearest.
    let nearest_to = |pp: egui::Pos2| {
        line.iter()
            .enumerate()
            .map(|(i, q)| (i, q.distance(pp)))
            .filter(|(_, d)| *d < 10.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    };
    let nearest = pointer.and_then(nearest_to);
    let mut changed = false;
    if resp.drag_started() {
        // The point nearest to where the press began: by the time a drag starts the pointer
        // is past the drag threshold, and a quick drag had left every point behind.
        let origin = ui.input(|i| i.pointer.press_origin()).or(pointer);
        state.selected = origin.and_then(nearest_to);
    }
    if resp.dragged() {
        if let (Some(i), Some(pp)) = (state.selected, pointer) {
            if i < points.len() {
                let lo = if i == 0 { 0.0 } else { points[i - 1].x };
                let hi = if i + 1 == points.len() {
                    1.0
                } else {
                    points[i + 1].x
                };
                let x = f64::from((pp.x - rect.left()) / rect.width()).clamp(lo, hi);
                let y = ((rect.bottom() - pp.y) / rect.height()).clamp(0.0, 1.0);
                // Kept within the neighbours after rounding: points stay in order.
                points[i].x = tidy_x(x).clamp(lo, hi);
                points[i].opacity = tidy_f32(y);
                changed = true;
            }
        }
    } else if resp.clicked() {
        match (nearest, pointer) {
            (Some(i), _) => state.selected = Some(i),
            (None, Some(pp)) => {
                // Add a point on the curve's colour at this value.
                let x = tidy_x(f64::from((pp.x - rect.left()) / rect.width()).clamp(0.0, 1.0));
                let mut cp = lerp_point(&points, x);
                cp.rgb = cp.rgb.map(tidy_f32);
                cp.opacity = tidy_f32(((rect.bottom() - pp.y) / rect.height()).clamp(0.0, 1.0));
                let at = points.iter().position(|q| q.x > x).unwrap_or(points.len());
                points.insert(at, cp);
                state.selected = Some(at);
                changed = true;
            }
            _ => {}
        }
    } else if resp.secondary_clicked() {
        if let Some(i) = nearest {
            if points.len() > 2 {
                points.remove(i);
                state.selected = None;
                changed = true;
            }
        }
    }
    for (i, (q, cp)) in line.iter().zip(&points).enumerate() {
        let sel = state.selected == Some(i);
        painter.circle(
            *q,
            if sel { 6.0 } else { 4.5 },
            to_color(cp.rgb),
            Stroke::new(if sel { 2.0 } else { 1.0 }, Color32::WHITE),
        );
    }
    // Colour strip.
    let (strip, _) = ui.allocate_exact_size(egui::vec2(width, 14.0), Sense::hover());
    if let Ok(tf) = build(
        &ColormapParams {
            points: points.clone(),
            ..p.clone()
        },
        (0.0, 1.0),
    ) {
        let n = 64;
        for i in 0..n {
            let t = (i as f64 + 0.5) / n as f64;
            let c = tf.sample(t);
            let x0 = strip.left() + strip.width() * i as f32 / n as f32;
            let x1 = strip.left() + strip.width() * (i + 1) as f32 / n as f32;
            ui.painter().rect_filled(
                Rect::from_min_max(Pos2::new(x0, strip.top()), Pos2::new(x1, strip.bottom())),
                0.0,
                to_color([c[0], c[1], c[2]]),
            );
        }
    }
    match hist {
        Some(h) => ui.small(histogram_caption(h)),
        None => ui.small("connect a field to this map's `field` input to see its histogram"),
    };
    // The map's range in data units: a point's x as the value it colours.
    let range = match p.range {
        RangeMode::Fixed(lo, hi) => Some((lo, hi)),
        RangeMode::FromData => hist.map(|h| (h.min, h.max)),
    };
    ui.small("drag a point · click to add · right-click to remove");
    if let Some(i) = state.selected.filter(|&i| i < points.len()) {
        ui.horizontal(|ui| {
            ui.label(match range {
                Some((lo, hi)) => format!(
                    "point {} of {}, at value {:.4}",
                    i + 1,
                    points.len(),
                    lo + points[i].x * (hi - lo)
                ),
                None => format!(
                    "point {} of {}, at x {:.4}",
                    i + 1,
                    points.len(),
                    points[i].x
                ),
            });
            let mut c = points[i]
                .rgb
                .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
            if ui.color_edit_button_srgb(&mut c).changed() {
                points[i].rgb = c.map(|v| tidy_f32(f32::from(v) / 255.0));
                changed = true;
            }
            let mut a = points[i].opacity;
            if ui
                .add(egui::Slider::new(&mut a, 0.0..=1.0).text("opacity"))
                .changed()
            {
                points[i].opacity = tidy_f32(a);
                changed = true;
            }
        });
    }
    if changed {
        out = Some(ColormapParams {
            points,
            ..p.clone()
        });
    }
    out
}

/// What the plot's x axis spans and where the input's values lie on it.
fn histogram_caption(h: &Histogram) -> String {
    let mut s = format!(
        "x: the map's range {:.4} – {:.4} · input {:.4} – {:.4}",
        h.min, h.max, h.data_min, h.data_max
    );
    let all = h.below + h.above + h.counts.iter().sum::<u64>();
    let pct = |n: u64| 100.0 * n as f64 / all.max(1) as f64;
    for (n, side) in [(h.below, "below"), (h.above, "above")] {
        if n > 0 {
            s += &format!(" · {:.1} % {side} the range", pct(n));
        }
    }
    s
}
