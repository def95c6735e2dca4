//! The inspector: widgets for a node's params, generated from the module's typed metadata
//! ([`ParamMeta`]) and, for fields without metadata, from the JSON type of the value.
//!
//! Editing works on the params' JSON form: change the value at a path, parse it back with
//! [`Module::params_from_json`], validate; invalid values are shown with the validation error
//! and not applied.

use std::collections::BTreeSet;

use egui::Ui;
use serde_json::Value as J;

use crate::graph::meta::units;
use crate::graph::meta::{json_get, json_get_mut};
use crate::graph::{Module, ParamKind, ParamMeta, Params};

/// A request from the inspector to open a file dialog for the param at `path`.
#[derive(Clone, Debug, PartialEq)]
pub struct PathRequest {
    pub path: String,
    pub extensions: Vec<&'static str>,
    pub save: bool,
    pub folder: bool,
}

/// What the inspector produced this frame.
#[derive(Default)]
pub struct ParamsOutcome {
    /// New, valid params and the path of the param that changed.
    pub changed: Option<(Box<dyn Params>, String)>,
    /// The user changed a value that does not parse or validate: the message.
    pub invalid: Option<String>,
    /// A file dialog was asked for.
    pub browse: Option<PathRequest>,
    /// A custom editor was asked for (e.g. `"transfer_function"`).
    pub custom: Option<&'static str>,
}

fn num(v: &J) -> f64 {
    v.as_f64().unwrap_or(0.0)
}

fn set_num(v: &mut J, x: f64, integer: bool) {
    *v = if integer {
        J::from(x.round() as i64)
    } else {
        serde_json::Number::from_f64(x).map_or(J::Null, J::Number)
    };
}

/// The inspector's parser of typed numbers: egui's own rules (spaces ignored, U+2212 is a
/// minus), remembering in `bad` a text that is not a number, so that a commit of it (Enter
/// or focus leaving) is said rather than silently dropped ([`report_bad_number`]).
fn number_parser(bad: &std::cell::Cell<Option<String>>) -> impl Fn(&str) -> Option<f64> + '_ {
    move |text: &str| {
        let clean: String = text
            .chars()
            .filter(|c| !c.is_whitespace())
            .map(|c| if c == '\u{2212}' { '-' } else { c })
            .collect();
        let x = clean.parse::<f64>().ok();
        bad.set(x.is_none().then(|| text.trim().to_string()));
        x
    }
}

/// Key of the message of a typed text that is not a number, left for [`params_ui`].
fn bad_number_key() -> egui::Id {
    egui::Id::new("voxflow-inspector-bad-number")
}

/// After a number widget: if the text it parsed last is not a number and the widget no longer
/// has focus, the user committed it (egui then keeps the old value): leave a message.
fn report_bad_number(
    ui: &Ui,
    resp: &egui::Response,
    bad: &std::cell::Cell<Option<String>>,
    label: &str,
) {
    if let Some(t) = bad.take() {
        if !resp.has_focus() {
            let msg = format!("\"{t}\" is not a number: {label} kept its value");
            ui.ctx().data_mut(|d| d.insert_temp(bad_number_key(), msg));
        }
    }
}

/// Shows one number editor; returns whether it changed.
fn number_ui(ui: &mut Ui, v: &mut J, kind: &ParamKind, label: &str) -> bool {
    let (min, max, step, unit, integer, log) = match kind {
        ParamKind::Number {
            min,
            max,
            step,
            unit,
            integer,
            log,
        } => (*min, *max, *step, shown_unit(ui, unit), *integer, *log),
        _ => (
            f64::NEG_INFINITY,
            f64::INFINITY,
            0.0,
            String::new(),
            v.is_i64() || v.is_u64(),
            false,
        ),
    };
    let mut x = num(v);
    let bad = std::cell::Cell::new(None);
    let finite = min.is_finite() && max.is_finite();
    // The slider shares the row with its number box and unit, sized to what the row leaves
    // so that the row never widens the panel; where that leaves under 50 px for the slider,
    // the unit goes to the hover text instead.
    let unit_w = ui.fonts_mut(|f| {
        f.layout_no_wrap(
            unit.to_string(),
            egui::FontId::default(),
            egui::Color32::WHITE,
        )
        .size()
        .x
    });
    let room = row_room(ui) - 60.0;
    let unit_fits = room - unit_w >= 50.0;
    let slider_w = if unit_fits { room - unit_w } else { room };
    let resp = if finite {
        // A typed value outside the slider's range is not clamped to it: it goes to the
        // params' validation, which applies it or shows why not (clamping had turned a
        // typed 9000 into 8192 without a word). Dragging the slider stays in the range.
        let mut s = egui::Slider::new(&mut x, min..=max)
            .logarithmic(log)
            .clamping(egui::SliderClamping::Never)
            .custom_parser(number_parser(&bad));
        if unit_fits {
            s = s.text(unit.as_str());
        }
        if integer {
            s = s.integer();
        } else if step > 0.0 {
            s = s.step_by(step);
        }
        ui.spacing_mut().slider_width = slider_w.clamp(40.0, 160.0);
        ui.add(s)
    } else {
        let speed = if step > 0.0 {
            step
        } else {
            (x.abs() * 0.01).max(0.01)
        };
        // Not clamped to the range either (see the vectors in `kind_ui`).
        let mut d = egui::DragValue::new(&mut x)
            .speed(speed)
            .custom_formatter(number_text)
            .custom_parser(number_parser(&bad));
        if !unit.is_empty() {
            d = d.suffix(format!(" {unit}"));
        }
        if integer {
            d = d.fixed_decimals(0);
        }
        ui.add(d)
    };
    report_bad_number(ui, &resp, &bad, label);
    let resp = if finite && !unit_fits && !unit.is_empty() {
        resp.on_hover_text(format!("{label} ({unit})"))
    } else {
        resp.on_hover_text(label)
    };
    if resp.changed() {
        set_num(v, x, integer);
        true
    } else {
        false
    }
}

/// Where the inspector's column ends, set by the side panel each frame ([`set_right_edge`]).
fn right_edge_id() -> egui::Id {
    egui::Id::new("voxflow inspector right edge")
}

/// Records the x where the inspector's column ends: a widget sizes itself to what is left of
/// its row up to there. `available_width` alone is not enough: in a grid's first frame a cell
/// has the whole remaining width, and a slider sized to that widened the side panel for good.
pub fn set_right_edge(ui: &Ui) {
    let right = ui.max_rect().right();
    ui.data_mut(|d| d.insert_temp(right_edge_id(), right));
}

/// The width left on the current row up to the inspector's edge.
fn row_room(ui: &Ui) -> f32 {
    let edge = ui
        .data(|d| d.get_temp::<f32>(right_edge_id()))
        .unwrap_or(f32::INFINITY);
    ui.available_width().min(edge - ui.cursor().min.x)
}

/// Widget for a value of a known kind. Returns whether the value changed.
fn kind_ui(
    ui: &mut Ui,
    meta: &ParamMeta,
    kind: &ParamKind,
    v: &mut J,
    out: &mut ParamsOutcome,
) -> bool {
    let id = ui.id().with(meta.path);
    match kind {
        ParamKind::Number { .. } => number_ui(ui, v, kind, meta.label),
        ParamKind::Vector {
            len,
            min,
            max,
            step,
            unit,
            integer,
        } => {
            let mut changed = false;
            let Some(arr) = v.as_array_mut() else {
                ui.label(format!("{v}"));
                return false;
            };
            ui.horizontal(|ui| {
                for (i, e) in arr.iter_mut().enumerate().take(*len) {
                    // Vectors use drag values (sliders are too wide side by side), not
                    // clamped to the range: a value outside it goes to the params'
                    // validation, which refuses it with the reason shown (clamping had
                    // turned a typed 9000 into 8192 without a word).
                    let mut x = num(e);
                    let speed = if *step > 0.0 {
                        *step
                    } else {
                        (x.abs() * 0.01).max(0.01)
                    };
                    let bad = std::cell::Cell::new(None);
                    let mut d = egui::DragValue::new(&mut x)
                        .speed(speed)
                        .fixed_decimals(if *integer { 0 } else { 3 })
                        .custom_formatter(number_text)
                        .custom_parser(number_parser(&bad));
                    if i + 1 == *len && !unit.is_empty() {
                        d = d.suffix(format!(" {}", shown_unit(ui, unit)));
                    }
                    let r = ui.add(d);
                    report_bad_number(ui, &r, &bad, meta.label);
                    let r = r.on_hover_text(format!(
                        "{} – {}",
                        number_text(*min, 0..=3),
                        number_text(*max, 0..=3)
                    ));
                    if r.changed() {
                        set_num(e, x, *integer);
                        changed = true;
                    }
                }
            });
            changed
        }
        ParamKind::Bool => {
            let mut b = v.as_bool().unwrap_or(false);
            // The row's label names it already (the box's own text had said it twice and
            // widened the panel); the accessible name stays the label.
            let r = ui.add(egui::Checkbox::without_text(&mut b));
            let enabled = ui.is_enabled();
            r.widget_info(|| {
                egui::WidgetInfo::selected(egui::WidgetType::Checkbox, enabled, b, meta.label)
            });
            if r.changed() {
                *v = J::Bool(b);
                true
            } else {
                false
            }
        }
        ParamKind::Choice { variants } => {
            let cur = v.as_str().unwrap_or("").to_string();
            let mut changed = false;
            egui::ComboBox::from_id_salt(id)
                .selected_text(&cur)
                .show_ui(ui, |ui| {
                    for var in variants {
                        if ui.selectable_label(cur == *var, *var).clicked() && cur != *var {
                            *v = J::String(var.to_string());
                            changed = true;
                        }
                    }
                });
            changed
        }
        ParamKind::Variant { variants, defaults } => {
            let cur = match v {
                J::String(s) => s.clone(),
                J::Object(m) => m.keys().next().cloned().unwrap_or_default(),
                _ => String::new(),
            };
            let mut changed = false;
            egui::ComboBox::from_id_salt(id)
                .selected_text(&cur)
                .show_ui(ui, |ui| {
                    for (i, var) in variants.iter().enumerate() {
                        if ui.selectable_label(cur == *var, *var).clicked() && cur != *var {
                            let d = defaults
                                .get(i)
                                .and_then(|t| serde_json::from_str(t).ok())
                                .unwrap_or_else(|| J::String(var.to_string()));
                            *v = d;
                            changed = true;
                        }
                    }
                });
            changed
        }
        ParamKind::Color => {
            let mut rgb = [0.0f32; 3];
            if let Some(a) = v.as_array() {
                for (c, x) in rgb.iter_mut().zip(a) {
                    *c = num(x) as f32;
                }
            }
            // The renderers write these values straight into the 8-bit image, which the
            // screen shows as sRGB: edit them as such, so the picked colour is what appears.
            let mut c3 = rgb.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
            if ui.color_edit_button_srgb(&mut c3).changed() {
                let f = c3.map(|c| f64::from(c) / 255.0);
                *v = serde_json::json!(f);
                true
            } else {
                false
            }
        }
        ParamKind::Text => text_ui(ui, v, 0.0),
        ParamKind::Path {
            extensions,
            save,
            folder,
        } => {
            let mut changed = false;
            ui.horizontal(|ui| {
                changed = text_ui(ui, v, 72.0);
                if ui.button("Browse…").clicked() {
                    out.browse = Some(PathRequest {
                        path: meta.path.to_string(),
                        extensions: extensions.clone(),
                        save: *save,
                        folder: *folder,
                    });
                }
            });
            changed
        }
        ParamKind::Optional { inner } => {
            let mut on = !v.is_null();
            let mut changed = false;
            ui.horizontal(|ui| {
                if ui.checkbox(&mut on, "set").changed() {
                    *v = match (on, inner.as_ref()) {
                        (false, _) => J::Null,
                        // A bound over the data's range (a threshold's lower or upper) starts
                        // in its middle: its low end would keep everything or nothing.
                        (true, ParamKind::Number { min, max, .. })
                            if meta.range_from_info.is_some()
                                && min.is_finite()
                                && max.is_finite() =>
                        {
                            serde_json::json!(0.5 * (min + max))
                        }
                        (true, _) => default_of(inner),
                    };
                    changed = true;
                }
                if !v.is_null() {
                    changed |= kind_ui(ui, meta, inner, v, out);
                }
            });
            changed
        }
        ParamKind::Custom { editor } => {
            if *editor == "transfer_function" {
                ui.weak("edited below");
            } else if ui.button(format!("Edit {}…", meta.label)).clicked() {
                out.custom = Some(editor);
            }
            false
        }
    }
}

/// The number with the fewest significant digits within `tol` of `x`: "to the middle" of
/// 5e-7 … 0.9999994 sets 0.5, which a saved project then reads, not 0.4999997331814544.
fn short_near(x: f64, tol: f64) -> f64 {
    (1..=17)
        .filter_map(|d| format!("{:.*e}", d - 1, x).parse::<f64>().ok())
        .find(|r| (r - x).abs() <= tol)
        .unwrap_or(x)
}

/// A number as a drag value shows it: as egui does, but in scientific notation from 10¹² on
/// (`filter.crop`'s unbounded default, ±f64::MAX, had been written out in 309 digits and
/// widened the inspector over the whole window); ±∞ as `∞`.
fn number_text(v: f64, decimals: std::ops::RangeInclusive<usize>) -> String {
    if v.is_infinite() {
        return if v > 0.0 {
            "∞".into()
        } else {
            "−∞".into()
        };
    }
    if v.abs() >= 1e12 {
        return format!("{v:.3e}");
    }
    egui::emath::format_with_decimals_in_range(v, decimals)
}

fn default_of(kind: &ParamKind) -> J {
    match kind {
        ParamKind::Number { min, .. } => {
            serde_json::json!(if min.is_finite() { *min } else { 0.0 })
        }
        ParamKind::Vector { len, min, .. } => {
            let x = if min.is_finite() { min.max(0.0) } else { 0.0 };
            J::Array(vec![serde_json::json!(x); *len])
        }
        ParamKind::Bool => J::Bool(false),
        ParamKind::Choice { variants } | ParamKind::Variant { variants, .. } => {
            J::String(variants.first().map_or(String::new(), |s| s.to_string()))
        }
        ParamKind::Color => serde_json::json!([1.0, 1.0, 1.0]),
        ParamKind::Text | ParamKind::Path { .. } => J::String(String::new()),
        ParamKind::Optional { .. } | ParamKind::Custom { .. } => J::Null,
    }
}

/// A text or path param: edited as a draft kept while the field has focus, applied on Enter
/// or when the field loses focus. Applying every keystroke had checked each prefix
/// (`/tm` is not a mesh file, the emptied field "must not be empty") and, on each refusal,
/// put the old text back under the cursor, interleaving it with what was typed.
fn text_ui(ui: &mut Ui, v: &mut J, reserve: f32) -> bool {
    let current = v.as_str().unwrap_or("").to_string();
    let id = ui.next_auto_id().with("text draft");
    let mut draft = ui
        .data(|d| d.get_temp::<String>(id))
        .unwrap_or_else(|| current.clone());
    // As wide as the row leaves (less `reserve` for a button after it), not egui's fixed
    // 280 px: a wider field had widened the whole side panel, shifting the graph.
    let width = (row_room(ui) - reserve).max(60.0);
    let r = ui.add(egui::TextEdit::singleline(&mut draft).desired_width(width));
    if r.lost_focus() {
        ui.data_mut(|d| d.remove::<String>(id));
        if draft != current {
            *v = J::String(draft);
            return true;
        }
    } else if r.has_focus() {
        ui.data_mut(|d| d.insert_temp(id, draft));
    } else {
        ui.data_mut(|d| d.remove::<String>(id));
    }
    false
}

/// A widget for a value without metadata, by its JSON type. Returns whether it changed.
fn generic_ui(ui: &mut Ui, path: &str, v: &mut J) -> bool {
    match v {
        J::Bool(b) => ui.checkbox(b, "").changed(),
        J::Number(_) => number_ui(ui, v, &ParamKind::Bool, path),
        J::String(_) => text_ui(ui, v, 0.0),
        J::Null => {
            ui.weak("none");
            false
        }
        J::Array(a) if a.iter().all(J::is_number) && a.len() <= 4 => {
            let mut changed = false;
            ui.horizontal(|ui| {
                for e in a.iter_mut() {
                    let integer = e.is_i64() || e.is_u64();
                    let mut x = num(e);
                    let speed = (x.abs() * 0.01).max(0.01);
                    let bad = std::cell::Cell::new(None);
                    let r = ui.add(
                        egui::DragValue::new(&mut x)
                            .speed(speed)
                            .fixed_decimals(if integer { 0 } else { 3 })
                            .custom_formatter(number_text)
                            .custom_parser(number_parser(&bad)),
                    );
                    report_bad_number(ui, &r, &bad, path);
                    if r.changed() {
                        set_num(e, x, integer);
                        changed = true;
                    }
                }
            });
            changed
        }
        J::Array(a) => {
            ui.weak(format!("{} items", a.len()));
            false
        }
        J::Object(m) => {
            let mut changed = false;
            ui.vertical(|ui| {
                for (k, e) in m.iter_mut() {
                    ui.horizontal(|ui| {
                        ui.label(k.as_str());
                        changed |= generic_ui(ui, &format!("{path}.{k}"), e);
                    });
                }
            });
            changed
        }
    }
}

/// An unbounded number's kind bounded by the range the node's info gives it
/// ([`ParamMeta::range_from_info`]: a slider over a slice's extent, a field's values); the
/// kind as it is otherwise. An optional number is bounded inside (`filter.threshold`'s bounds).
fn hinted_kind(m: &ParamMeta, info: Option<&serde_json::Map<String, J>>) -> ParamKind {
    bounded_kind(&m.kind, info_range(m, info))
}

fn bounded_kind(kind: &ParamKind, range: Option<(f64, f64)>) -> ParamKind {
    match (kind, range) {
        (ParamKind::Optional { inner }, Some(_)) => ParamKind::Optional {
            inner: Box::new(bounded_kind(inner, range)),
        },
        (
            ParamKind::Number {
                min,
                max,
                unit,
                integer,
                ..
            },
            Some((lo, hi)),
        ) if !min.is_finite() && !max.is_finite() => ParamKind::Number {
            min: lo,
            max: hi,
            step: 0.0,
            unit,
            integer: *integer,
            log: false,
        },
        _ => kind.clone(),
    }
}

/// The `[lo, hi]` the node's info gives param `m` ([`ParamMeta::range_from_info`]), if any.
fn info_range(m: &ParamMeta, info: Option<&serde_json::Map<String, J>>) -> Option<(f64, f64)> {
    m.range_from_info
        .and_then(|k| info?.get(k)?.as_array().cloned())
        .and_then(|a| Some((a.first()?.as_f64()?, a.get(1)?.as_f64()?)))
        .filter(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo < hi)
}

/// Key of the length unit of the node shown ([`params_ui`]'s `world_unit`).
fn world_unit_key() -> egui::Id {
    egui::Id::new("voxflow-inspector-world-unit")
}

/// A param's unit as shown: "world units" named by the data's unit where it is known
/// ("mm", "µm²"; set by [`params_ui`]).
fn shown_unit(ui: &Ui, unit: &str) -> String {
    match ui.ctx().data(|d| d.get_temp::<String>(world_unit_key())) {
        Some(u) if unit.contains(units::WORLD) => unit.replace(units::WORLD, &u),
        _ => unit.to_string(),
    }
}

/// Shows the params of one node; `error` is the last invalid-edit message (shown in red);
/// `world_unit` is the length unit of the data the node works on, when its loaders say it
/// (lengths then read "mm" rather than "world units").
pub fn params_ui(
    ui: &mut Ui,
    module: &dyn Module,
    params: &dyn Params,
    error: Option<&str>,
    info: Option<&serde_json::Map<String, J>>,
    world_unit: Option<&str>,
) -> ParamsOutcome {
    ui.ctx().data_mut(|d| match world_unit {
        Some(u) => {
            d.insert_temp(world_unit_key(), u.to_string());
        }
        None => d.remove::<String>(world_unit_key()),
    });
    let mut out = ParamsOutcome::default();
    let original = params.to_json();
    let mut j = original.clone();
    let metas = module.param_meta();
    let mut changed_path: Option<String> = None;
    let covered: BTreeSet<&str> = metas
        .iter()
        .map(|m| m.path.split('.').next().unwrap_or(""))
        .collect();
    let mut outside = Vec::new();
    egui::Grid::new(ui.id().with("params"))
        .num_columns(2)
        .striped(true)
        .show(ui, |ui| {
            for m in &metas {
                let Some(v) = json_get_mut(&mut j, m.path) else {
                    // A field of another enum variant than the current one.
                    continue;
                };
                let depth = m.path.matches('.').count();
                let label = format!("{}{}", "  ".repeat(depth.saturating_sub(1)), m.label);
                // A param that does nothing now (a preset's opacity under explicit points)
                // is shown disabled, saying why, rather than edited to no effect.
                let why = m.ignored_reason(&original);
                let ignored = why.is_some();
                let l = ui.add_enabled(!ignored, egui::Label::new(label));
                match (&why, m.doc.is_empty()) {
                    (Some(w), _) => {
                        l.on_disabled_hover_text(format!(
                            "{}{w}",
                            if m.doc.is_empty() {
                                String::new()
                            } else {
                                format!("{}; ", m.doc)
                            }
                        ));
                    }
                    (_, false) => {
                        l.on_hover_text(m.doc);
                    }
                    _ => {}
                }
                let kind = hinted_kind(m, info);
                let edited = ui
                    .add_enabled_ui(!ignored, |ui| kind_ui(ui, m, &kind, v, &mut out))
                    .inner;
                if edited {
                    changed_path = Some(m.path.to_string());
                }
                ui.end_row();
                // A number outside what the data hold (an isovalue of 0.5, the default, on a
                // 0–255 volume gives no surface): said below the grid, with a way to the
                // middle. (A row in the grid widened its label column, so the slider moved
                // under the mouse when the row went away.)
                if let (Some((lo, hi)), Some(x), false) = (info_range(m, info), v.as_f64(), ignored)
                {
                    if x < lo || x > hi {
                        let integer = matches!(kind, ParamKind::Number { integer: true, .. });
                        outside.push((m.path, m.label, lo, hi, x, integer));
                    }
                }
            }
            if let J::Object(map) = &mut j {
                for (k, v) in map.iter_mut() {
                    if covered.contains(k.as_str()) {
                        continue;
                    }
                    ui.label(k.as_str());
                    if generic_ui(ui, k, v) {
                        changed_path = Some(k.clone());
                    }
                    ui.end_row();
                }
            }
        });
    for (path, label, lo, hi, x, integer) in outside {
        let (lo_t, hi_t) = (number_text(lo, 0..=3), number_text(hi, 0..=3));
        let mid = short_near(0.5 * (lo + hi), 1e-3 * (hi - lo));
        ui.horizontal_wrapped(|ui| {
            ui.colored_label(
                egui::Color32::from_rgb(230, 180, 80),
                format!(
                    "{label} {} is outside the data's {lo_t} – {hi_t}: nothing to show",
                    number_text(x, 0..=3)
                ),
            );
            if ui
                .small_button("to the middle")
                .on_hover_text(format!("set {label} to {}", number_text(mid, 0..=3)))
                .clicked()
            {
                if let Some(v) = json_get_mut(&mut j, path) {
                    set_num(v, mid, integer);
                    changed_path = Some(path.to_string());
                }
            }
        });
    }
    if let Some(e) = error {
        ui.colored_label(egui::Color32::from_rgb(255, 110, 100), e);
    }
    // A typed text that is not a number, committed this frame (egui kept the old value).
    if let Some(m) = ui
        .ctx()
        .data_mut(|d| d.remove_temp::<String>(bad_number_key()))
    {
        out.invalid = Some(m);
    }
    if let Some(path) = changed_path {
        if j != original {
            match module.params_from_json(j) {
                Ok(p) => match p.validate() {
                    Ok(()) => out.changed = Some((p, path)),
                    Err(e) => out.invalid = Some(e.to_string()),
                },
                Err(e) => out.invalid = Some(format!("param `{path}`: {e}")),
            }
        }
    }
    out
}

/// Params with the value at `path` replaced (a file dialog's answer), validated.
pub fn with_value(
    module: &dyn Module,
    params: &dyn Params,
    path: &str,
    value: J,
) -> Result<Box<dyn Params>, String> {
    let mut j = params.to_json();
    let slot = json_get_mut(&mut j, path).ok_or_else(|| format!("no param `{path}`"))?;
    *slot = value;
    let p = module.params_from_json(j)?;
    p.validate().map_err(|e| e.to_string())?;
    Ok(p)
}

/// The value at `path` of a node's params.
pub fn value_at(params: &dyn Params, path: &str) -> Option<J> {
    json_get(&params.to_json(), path).cloned()
}

#[cfg(test)]
mod number_text_tests {
    #[test]
    fn huge_numbers_are_short() {
        assert_eq!(super::number_text(f64::MAX, 0..=3), "1.798e308");
        assert_eq!(super::number_text(-f64::MAX, 0..=3), "-1.798e308");
        assert_eq!(super::number_text(1.5, 3..=3), "1.500");
        assert!(super::number_text(f64::MAX, 0..=3).len() < 12);
    }

    #[test]
    fn the_middle_is_a_short_number_near_it() {
        let (lo, hi) = (5e-7, 0.9999994);
        let m = super::short_near(0.5 * (lo + hi), 1e-3 * (hi - lo));
        assert_eq!(m.to_string(), "0.5");
        assert_eq!(super::short_near(1234.5678, 0.01), 1234.57);
        // Nothing shorter within the tolerance: the number itself.
        assert_eq!(super::short_near(0.123456789, 0.0), 0.123456789);
        assert_eq!(super::short_near(-3.75e-9, 1e-12), -3.75e-9);
    }
}
