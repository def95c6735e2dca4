//! Typed parameter metadata: what kind of value each param is (number with range, step and
//! unit; choice among variants; colour; vector; path; …), declared by each module next to its
//! params struct. The editor's inspector builds its widgets from it and `voxflow modules
//! --json` prints it; modules never import egui.
//!
//! Params are addressed through their serde JSON form (`serde_json::to_value` of the params
//! struct): a [`ParamMeta::path`] is a `.`-separated path into that value, e.g. `"camera.zoom"`,
//! `"dims"` (a JSON array) or `"shape.MarschnerLobb.fm"` (a field of an enum variant with
//! data, which serde writes externally tagged as `{"MarschnerLobb": {"fm": …}}`). Editing a
//! param is: read the JSON value, change the value at the path, parse it back with
//! [`super::Module::params_from_json`], validate. Fields without metadata are still editable
//! through a generic widget chosen by their JSON type.

use serde::Serialize;

/// The kind of a parameter and the constraints its widget enforces.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ParamKind {
    /// A real or integer number in `[min, max]` (infinite bounds allowed), dragged in `step`s,
    /// shown with `unit` (may be empty); `log` for a logarithmic slider.
    Number {
        min: f64,
        max: f64,
        step: f64,
        unit: &'static str,
        integer: bool,
        log: bool,
    },
    /// A fixed-length array of numbers (dims, a point, a size), each in `[min, max]`.
    Vector {
        len: usize,
        min: f64,
        max: f64,
        step: f64,
        unit: &'static str,
        integer: bool,
    },
    /// `true` / `false`.
    Bool,
    /// One of a fixed set of values: a unit enum variant (JSON string) or a named string such
    /// as a colour-map preset.
    Choice { variants: Vec<&'static str> },
    /// An enum whose variants carry data (JSON `{"Variant": {…}}` or a bare string for unit
    /// variants): the widget picks the variant; its fields have their own metadata under
    /// `path.Variant.field`. `defaults` holds the RON-free JSON text of each variant's default
    /// value, so switching variant yields valid params.
    Variant {
        variants: Vec<&'static str>,
        defaults: Vec<&'static str>,
    },
    /// Linear RGB, 0 – 1 (a 3-element array).
    Color,
    /// Free text.
    Text,
    /// A file or folder path; `extensions` filter the file dialog (empty = any); `save` for an
    /// output path; `folder` when a folder is expected or allowed.
    Path {
        extensions: Vec<&'static str>,
        save: bool,
        folder: bool,
    },
    /// An optional value (`null` when absent) whose inner value has the given kind.
    Optional { inner: Box<ParamKind> },
    /// Edited by a dedicated editor (e.g. transfer-function control points) or not at all in
    /// the inspector.
    Custom { editor: &'static str },
}

/// Metadata of one parameter (or nested field).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParamMeta {
    /// `.`-separated path into the params' JSON value.
    pub path: &'static str,
    /// Short label for the inspector.
    pub label: &'static str,
    pub kind: ParamKind,
    /// One-line help shown on hover.
    pub doc: &'static str,
}

impl ParamMeta {
    pub fn new(path: &'static str, label: &'static str, kind: ParamKind) -> Self {
        ParamMeta {
            path,
            label,
            kind,
            doc: "",
        }
    }
    /// Adds a hover text.
    pub fn doc(mut self, doc: &'static str) -> Self {
        self.doc = doc;
        self
    }
}

/// A real number in `[min, max]` with a drag step and unit.
pub fn number(min: f64, max: f64, step: f64, unit: &'static str) -> ParamKind {
    ParamKind::Number {
        min,
        max,
        step,
        unit,
        integer: false,
        log: false,
    }
}

/// A real number on a logarithmic slider (`min > 0`).
pub fn log_number(min: f64, max: f64, unit: &'static str) -> ParamKind {
    ParamKind::Number {
        min,
        max,
        step: 0.0,
        unit,
        integer: false,
        log: true,
    }
}

/// An integer in `[min, max]`.
pub fn integer(min: f64, max: f64) -> ParamKind {
    ParamKind::Number {
        min,
        max,
        step: 1.0,
        unit: "",
        integer: true,
        log: false,
    }
}

/// A fixed-length vector of reals.
pub fn vector(len: usize, min: f64, max: f64, step: f64, unit: &'static str) -> ParamKind {
    ParamKind::Vector {
        len,
        min,
        max,
        step,
        unit,
        integer: false,
    }
}

/// A fixed-length vector of integers (dims, sizes).
pub fn int_vector(len: usize, min: f64, max: f64) -> ParamKind {
    ParamKind::Vector {
        len,
        min,
        max,
        step: 1.0,
        unit: "",
        integer: true,
    }
}

/// One of a set of names.
pub fn choice(variants: &[&'static str]) -> ParamKind {
    ParamKind::Choice {
        variants: variants.to_vec(),
    }
}

/// An input file path with the given extensions.
pub fn open_path(extensions: &[&'static str], folder: bool) -> ParamKind {
    ParamKind::Path {
        extensions: extensions.to_vec(),
        save: false,
        folder,
    }
}

/// An output file path with the given extensions.
pub fn save_path(extensions: &[&'static str]) -> ParamKind {
    ParamKind::Path {
        extensions: extensions.to_vec(),
        save: true,
        folder: false,
    }
}

/// An optional value of the given kind.
pub fn optional(inner: ParamKind) -> ParamKind {
    ParamKind::Optional {
        inner: Box::new(inner),
    }
}

/// The value at a `.`-separated path in a params JSON value.
pub fn json_get<'a>(v: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.')
        .filter(|s| !s.is_empty())
        .try_fold(v, |v, key| match v {
            serde_json::Value::Object(m) => m.get(key),
            serde_json::Value::Array(a) => key.parse::<usize>().ok().and_then(|i| a.get(i)),
            _ => None,
        })
}

/// The mutable value at a `.`-separated path in a params JSON value.
pub fn json_get_mut<'a>(
    v: &'a mut serde_json::Value,
    path: &str,
) -> Option<&'a mut serde_json::Value> {
    path.split('.')
        .filter(|s| !s.is_empty())
        .try_fold(v, |v, key| match v {
            serde_json::Value::Object(m) => m.get_mut(key),
            serde_json::Value::Array(a) => key.parse::<usize>().ok().and_then(|i| a.get_mut(i)),
            _ => None,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_reach_nested_values() {
        let mut v = serde_json::json!({"camera": {"zoom": 1.0}, "dims": [1, 2, 3],
            "shape": {"MarschnerLobb": {"fm": 6.0}}});
        assert_eq!(json_get(&v, "camera.zoom"), Some(&serde_json::json!(1.0)));
        assert_eq!(json_get(&v, "dims.2"), Some(&serde_json::json!(3)));
        assert_eq!(
            json_get(&v, "shape.MarschnerLobb.fm"),
            Some(&serde_json::json!(6.0))
        );
        assert_eq!(json_get(&v, "camera.nope"), None);
        *json_get_mut(&mut v, "dims.0").unwrap() = serde_json::json!(9);
        assert_eq!(json_get(&v, "dims.0"), Some(&serde_json::json!(9)));
    }
}
