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
//!
//! Conventions the modules follow:
//! - Fields of an enum variant live under `path.Variant.field` (struct variants) or
//!   `path.Variant` (a newtype or tuple variant: its one value or its array). They exist in
//!   the JSON only while that variant is selected.
//! - An [`ParamKind::Optional`] whose inner kind is `Custom { editor: FIELDS }` holds a
//!   struct whose every field has a default: enabling it sets the value to `{}` (parsing
//!   fills the defaults); its fields have metadata under `path.field`.
//! - Numbers with infinite bounds have no natural range (a world coordinate, an isovalue):
//!   the widget is a drag value without clamping.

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
    /// The path of a list param that, while not empty, makes this one do nothing (a preset's
    /// opacity once explicit control points are set): the inspector shows it disabled.
    pub ignored_while: Option<&'static str>,
    /// The key of the node's info (`[lo, hi]`) that gives an unbounded number the range the
    /// data allow (a slice's extent along its axis, a field's values): the inspector then
    /// shows a slider over it. Typed values outside it are still validated, not clamped.
    pub range_from_info: Option<&'static str>,
    /// `(path, values)`: this param does something only while the choice at `path` is one of
    /// `values` (a volume render's isovalue, used by its Isosurface mode alone).
    pub used_only_when: Option<(&'static str, &'static [&'static str])>,
}

impl ParamMeta {
    pub fn new(path: &'static str, label: &'static str, kind: ParamKind) -> Self {
        ParamMeta {
            path,
            label,
            kind,
            doc: "",
            ignored_while: None,
            range_from_info: None,
            used_only_when: None,
        }
    }
    /// Adds a hover text.
    pub fn doc(mut self, doc: &'static str) -> Self {
        self.doc = doc;
        self
    }
    /// Marks this param as doing nothing while the list at `path` is not empty.
    pub fn ignored_while(mut self, path: &'static str) -> Self {
        self.ignored_while = Some(path);
        self
    }
    /// Takes the slider range of this (unbounded) number from the node's info `key`.
    pub fn range_from_info(mut self, key: &'static str) -> Self {
        self.range_from_info = Some(key);
        self
    }
    /// Marks this param as doing something only while the choice at `path` is one of `values`.
    pub fn used_only_when(mut self, path: &'static str, values: &'static [&'static str]) -> Self {
        self.used_only_when = Some((path, values));
        self
    }
    /// Whether this param does nothing in `params` (their JSON): see [`Self::ignored_while`]
    /// and [`Self::used_only_when`].
    pub fn is_ignored(&self, params: &serde_json::Value) -> bool {
        self.ignored_reason(params).is_some()
    }
    /// Why this param does nothing in `params`, if it does nothing.
    pub fn ignored_reason(&self, params: &serde_json::Value) -> Option<String> {
        if let Some(p) = self.ignored_while {
            if json_get(params, p)
                .and_then(|v| v.as_array())
                .is_some_and(|a| !a.is_empty())
            {
                return Some(format!("ignored while `{p}` is set (empty it to use this)"));
            }
        }
        if let Some((p, values)) = self.used_only_when {
            let cur = json_get(params, p).and_then(variant_of);
            if cur.is_some_and(|c| !values.contains(&c)) {
                return Some(format!("used only when `{p}` is {}", values.join(" or ")));
            }
        }
        None
    }
}

/// Unit names used by the built-in modules, so the inspector shows them consistently.
pub mod units {
    /// Lengths and coordinates in the field's world frame (mm for most medical data).
    pub const WORLD: &str = "world units";
    /// Grid indices / voxel counts.
    pub const VOXELS: &str = "voxels";
    pub const DEGREES: &str = "°";
    pub const PIXELS: &str = "px";
    /// Standard deviations (a smoothing kernel's half-width).
    pub const SIGMA: &str = "σ";
    pub const BYTES: &str = "bytes";
}

/// The `editor` of a [`ParamKind::Custom`] inner kind of an optional struct (see the
/// module docs).
pub const FIELDS: &str = "fields";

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

/// An enum with data: its variant names and the JSON text of each variant's default value
/// (same order). Panics on a length mismatch — a programming error caught by the
/// registry-wide metadata test, never by user input.
pub fn variant(variants: &[&'static str], defaults: &[&'static str]) -> ParamKind {
    assert_eq!(variants.len(), defaults.len(), "one default per variant");
    ParamKind::Variant {
        variants: variants.to_vec(),
        defaults: defaults.to_vec(),
    }
}

/// An integer in `[min, max]` with a unit.
pub fn integer_unit(min: f64, max: f64, unit: &'static str) -> ParamKind {
    ParamKind::Number {
        min,
        max,
        step: 1.0,
        unit,
        integer: true,
        log: false,
    }
}

/// A fixed-length vector of integers with a unit.
pub fn int_vector_unit(len: usize, min: f64, max: f64, unit: &'static str) -> ParamKind {
    ParamKind::Vector {
        len,
        min,
        max,
        step: 1.0,
        unit,
        integer: true,
    }
}

/// Edited by a dedicated editor (`"transfer_function"`, …).
pub fn custom(editor: &'static str) -> ParamKind {
    ParamKind::Custom { editor }
}

/// An optional struct whose fields all have defaults (see [`FIELDS`]).
pub fn optional_fields() -> ParamKind {
    optional(custom(FIELDS))
}

/// The default JSON value of `name` in a [`ParamKind::Variant`] (`None` for another kind,
/// an unknown variant or a default that is not valid JSON).
pub fn variant_default(kind: &ParamKind, name: &str) -> Option<serde_json::Value> {
    match kind {
        ParamKind::Variant { variants, defaults } => {
            let i = variants.iter().position(|v| *v == name)?;
            serde_json::from_str(defaults.get(i)?).ok()
        }
        _ => None,
    }
}

/// The variant a JSON value of an externally tagged enum holds: `"Unit"` or
/// `{"Variant": …}`.
pub fn variant_of(value: &serde_json::Value) -> Option<&str> {
    match value {
        serde_json::Value::String(s) => Some(s),
        serde_json::Value::Object(m) if m.len() == 1 => m.keys().next().map(String::as_str),
        _ => None,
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

    #[test]
    fn variant_helpers() {
        let k = variant(&["A", "B"], &["\"A\"", "{\"B\": [1, 2]}"]);
        assert_eq!(variant_default(&k, "A"), Some(serde_json::json!("A")));
        assert_eq!(
            variant_default(&k, "B"),
            Some(serde_json::json!({"B": [1, 2]}))
        );
        assert_eq!(variant_default(&k, "C"), None);
        assert_eq!(variant_of(&serde_json::json!("A")), Some("A"));
        assert_eq!(variant_of(&serde_json::json!({"B": [1]})), Some("B"));
        assert_eq!(variant_of(&serde_json::json!(3)), None);
    }
}
