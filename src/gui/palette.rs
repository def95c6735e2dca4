//! The module palette: every registered module by category (the part of the type id before
//! the dot), with a search box; used as a side panel and as the graph's right-click menu.

use std::collections::BTreeMap;

use egui::Ui;

use crate::graph::Registry;

/// Modules by category, each as (type id, display name, doc), sorted.
pub fn by_category(
    reg: &Registry,
) -> BTreeMap<&'static str, Vec<(&'static str, &'static str, &'static str)>> {
    let mut m: BTreeMap<_, Vec<_>> = BTreeMap::new();
    for module in reg.iter() {
        let info = module.info();
        let cat = info.type_id.split('.').next().unwrap_or("other");
        m.entry(cat)
            .or_default()
            .push((info.type_id, info.name, info.doc));
    }
    for v in m.values_mut() {
        v.sort();
    }
    m
}

/// Whether a module matches a search text (name, type id or doc, case-insensitive).
pub fn matches(search: &str, type_id: &str, name: &str, doc: &str) -> bool {
    let s = search.trim().to_lowercase();
    s.is_empty()
        || name.to_lowercase().contains(&s)
        || type_id.to_lowercase().contains(&s)
        || doc.to_lowercase().contains(&s)
}

/// The palette as a panel: returns the type id of a module the user clicked.
/// The palette, its list scrolling past `max_height` points.
pub fn panel(ui: &mut Ui, reg: &Registry, search: &mut String, max_height: f32) -> Option<String> {
    let mut picked = None;
    ui.horizontal(|ui| {
        ui.label("Search");
        ui.add(
            egui::TextEdit::singleline(search)
                .hint_text("module…")
                .desired_width(120.0),
        );
    });
    egui::ScrollArea::vertical()
        .id_salt("palette")
        .max_height(max_height)
        .show(ui, |ui| {
            for (cat, mods) in by_category(reg) {
                let shown: Vec<_> = mods
                    .iter()
                    .filter(|(t, n, d)| matches(search, t, n, d))
                    .collect();
                if shown.is_empty() {
                    continue;
                }
                ui.horizontal_wrapped(|ui| {
                    ui.weak(cat);
                    for (t, n, d) in shown {
                        if ui.button(*n).on_hover_text(format!("{t}\n{d}")).clicked() {
                            picked = Some(t.to_string());
                        }
                    }
                });
            }
        });
    picked
}

/// The palette as a menu (one submenu per category).
pub fn menu(ui: &mut Ui, reg: &Registry) -> Option<String> {
    let mut picked = None;
    for (cat, mods) in by_category(reg) {
        ui.menu_button(cat, |ui| {
            for (t, n, d) in mods {
                if ui.button(n).on_hover_text(format!("{t}\n{d}")).clicked() {
                    picked = Some(t.to_string());
                }
            }
        });
    }
    picked
}
