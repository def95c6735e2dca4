//! The param metadata of every registered module is checked against its params: each path
//! exists (in the default, or once the variant / optional it names is selected), the default
//! lies in its range, every bound and every choice parses back through `params_from_json`
//! and validates, every variant default parses and validates, and every top-level field has
//! metadata.

use std::collections::BTreeSet;
use std::sync::Arc;

use serde_json::{json, Value as J};
use voxflow::graph::meta::{json_get, json_get_mut, variant_default, variant_of};
use voxflow::graph::{Module, ParamKind, ParamMeta, Registry};

/// `(type_id, path)` of params whose valid values depend on another field, so a bound or choice
/// alone need not validate (it must still parse).
const COUPLED: &[(&str, &str)] = &[
    ("source.analytic", "shape.Torus.major"),
    ("source.analytic", "shape.Torus.minor"),
    // A format must agree with the path's extension (or be Auto): each is valid with its own.
    ("io.export_mesh", "format"),
];

struct Ctx<'a> {
    module: &'a dyn Module,
    metas: &'a [ParamMeta],
}

impl Ctx<'_> {
    fn id(&self) -> &str {
        self.module.info().type_id
    }
    fn meta(&self, path: &str) -> Option<&ParamMeta> {
        self.metas.iter().find(|m| m.path == path)
    }
    /// Parses JSON params and writes them back (fills defaults); errors name the module.
    fn roundtrip(&self, v: J) -> Result<J, String> {
        self.module
            .params_from_json(v.clone())
            .map(|p| p.to_json())
            .map_err(|e| format!("{}: {v} does not parse: {e}", self.id()))
    }
    fn validates(&self, v: &J) -> Result<(), String> {
        let p = self.module.params_from_json(v.clone())?;
        p.validate().map_err(|e| e.to_string())
    }
    /// Params in which `path` exists: variants and optionals on the way are selected.
    fn reveal(&self, base: &J, path: &str) -> Result<J, String> {
        let segs: Vec<&str> = path.split('.').collect();
        let mut v = base.clone();
        for i in 1..=segs.len() {
            let prefix = segs[..i].join(".");
            if json_get(&v, &prefix).is_some() {
                continue;
            }
            let parent = segs[..i - 1].join(".");
            let kind = self.meta(&parent).map(|m| &m.kind);
            let new = match kind {
                Some(k @ ParamKind::Variant { .. }) => {
                    variant_default(k, segs[i - 1]).ok_or_else(|| {
                        format!("{}: `{parent}` has no variant {}", self.id(), segs[i - 1])
                    })?
                }
                Some(ParamKind::Optional { inner }) if matches!(**inner, ParamKind::Custom { editor } if editor == voxflow::graph::meta::FIELDS) =>
                {
                    json!({})
                }
                _ => return Err(format!("{}: path `{path}` not in {v}", self.id())),
            };
            *json_get_mut(&mut v, &parent).ok_or("parent vanished")? = new;
            v = self.roundtrip(v)?;
            if json_get(&v, &prefix).is_none() {
                return Err(format!(
                    "{}: `{prefix}` missing after selecting it in {v}",
                    self.id()
                ));
            }
        }
        Ok(v)
    }
    /// Sets `path` to `x` in `v`, parses back, checks the value arrived, and validates
    /// (unless `coupled`).
    fn set_ok(&self, v: &J, path: &str, x: J, coupled: bool) -> Result<(), String> {
        let mut e = v.clone();
        *json_get_mut(&mut e, path).ok_or("path vanished")? = x.clone();
        let back = self.roundtrip(e)?;
        let got = json_get(&back, path).cloned().unwrap_or(J::Null);
        if !json_close(&got, &x) {
            return Err(format!(
                "{}: `{path}` set to {x} reads back as {got}",
                self.id()
            ));
        }
        if !coupled {
            self.validates(&back)
                .map_err(|m| format!("{}: `{path}` = {x} does not validate: {m}", self.id()))?;
        }
        Ok(())
    }
}

fn json_close(a: &J, b: &J) -> bool {
    match (a, b) {
        (J::Number(x), J::Number(y)) => {
            let (x, y) = (
                x.as_f64().unwrap_or(f64::NAN),
                y.as_f64().unwrap_or(f64::NAN),
            );
            (x - y).abs() <= 1e-6 * x.abs().max(y.abs()).max(1e-30)
        }
        (J::Array(x), J::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| json_close(a, b))
        }
        _ => a == b,
    }
}

fn num(x: f64, integer: bool) -> J {
    if integer && x >= 0.0 {
        json!(x as u64)
    } else if integer {
        json!(x as i64)
    } else {
        json!(x)
    }
}

fn in_range(x: &J, min: f64, max: f64) -> bool {
    x.as_f64().is_some_and(|x| x >= min && x <= max)
}

/// Checks one kind at `path` of params `v` (where the path exists).
fn check_kind(c: &Ctx, v: &J, path: &str, kind: &ParamKind) -> Result<(), String> {
    let id = c.id();
    let cur = json_get(v, path).ok_or_else(|| format!("{id}: `{path}` missing"))?;
    let coupled = COUPLED.contains(&(id, path));
    match kind {
        ParamKind::Number {
            min,
            max,
            integer,
            log,
            ..
        } => {
            if !in_range(cur, *min, *max) {
                return Err(format!("{id}: `{path}` = {cur} outside [{min}, {max}]"));
            }
            if *log && *min <= 0.0 {
                return Err(format!("{id}: `{path}` log slider needs min > 0"));
            }
            for b in [*min, *max].into_iter().filter(|b| b.is_finite()) {
                c.set_ok(v, path, num(b, *integer), coupled)?;
            }
        }
        ParamKind::Vector {
            len,
            min,
            max,
            integer,
            ..
        } => {
            let a = cur
                .as_array()
                .ok_or_else(|| format!("{id}: `{path}` is not an array"))?;
            if a.len() != *len || !a.iter().all(|x| in_range(x, *min, *max)) {
                return Err(format!(
                    "{id}: `{path}` = {cur} is not {len} values in [{min}, {max}]"
                ));
            }
            for b in [*min, *max].into_iter().filter(|b| b.is_finite()) {
                c.set_ok(v, path, J::Array(vec![num(b, *integer); *len]), coupled)?;
            }
        }
        ParamKind::Bool => {
            for b in [true, false] {
                c.set_ok(v, path, json!(b), false)?;
            }
        }
        ParamKind::Choice { variants } => {
            if !cur.as_str().is_some_and(|s| variants.contains(&s)) {
                return Err(format!("{id}: `{path}` = {cur} not among {variants:?}"));
            }
            for name in variants {
                c.set_ok(v, path, json!(name), coupled)?;
            }
        }
        ParamKind::Variant { variants, defaults } => {
            if variants.len() != defaults.len() {
                return Err(format!("{id}: `{path}` needs one default per variant"));
            }
            if !variant_of(cur).is_some_and(|s| variants.contains(&s)) {
                return Err(format!("{id}: `{path}` = {cur} not among {variants:?}"));
            }
            for name in variants {
                let d = variant_default(kind, name)
                    .ok_or_else(|| format!("{id}: `{path}` default of {name} is not JSON"))?;
                if variant_of(&d) != Some(name) {
                    return Err(format!("{id}: `{path}` default {d} is not variant {name}"));
                }
                c.set_ok(v, path, d, false)?;
            }
        }
        ParamKind::Color => {
            let ok = cur
                .as_array()
                .is_some_and(|a| a.len() == 3 && a.iter().all(|x| in_range(x, 0.0, 1.0)));
            if !ok {
                return Err(format!(
                    "{id}: `{path}` = {cur} is not an RGB triple in 0 – 1"
                ));
            }
            c.set_ok(v, path, json!([0.0, 0.0, 0.0]), false)?;
            c.set_ok(v, path, json!([1.0, 1.0, 1.0]), false)?;
        }
        ParamKind::Text | ParamKind::Path { .. } => {
            if !cur.is_string() {
                return Err(format!("{id}: `{path}` = {cur} is not a string"));
            }
        }
        ParamKind::Optional { inner } => {
            c.set_ok(v, path, J::Null, false)?;
            let example = match &**inner {
                ParamKind::Number {
                    min, max, integer, ..
                } => Some(num(
                    if min.is_finite() {
                        *min
                    } else if max.is_finite() {
                        *max
                    } else {
                        0.0
                    },
                    *integer,
                )),
                ParamKind::Vector {
                    len, min, integer, ..
                } => Some(J::Array(vec![
                    num(
                        if min.is_finite() { *min } else { 0.0 },
                        *integer
                    );
                    *len
                ])),
                ParamKind::Choice { variants } => variants.first().map(|s| json!(s)),
                ParamKind::Custom { .. } => Some(json!({})),
                _ => None,
            };
            let example =
                example.ok_or_else(|| format!("{id}: `{path}`: untested optional kind"))?;
            let mut on = v.clone();
            *json_get_mut(&mut on, path).ok_or("path vanished")? = example;
            let on = c.roundtrip(on)?;
            if !matches!(**inner, ParamKind::Custom { .. }) {
                check_kind(c, &on, path, inner)?;
            }
        }
        ParamKind::Custom { editor } => {
            if editor.is_empty() {
                return Err(format!("{id}: `{path}` names no editor"));
            }
        }
    }
    Ok(())
}

/// The default params, with empty required paths filled (io.load needs a file).
fn base_params(c: &Ctx) -> J {
    let mut v = c.module.default_params().to_json();
    for m in c.metas {
        if let ParamKind::Path { extensions, .. } = &m.kind {
            if let Some(x) = json_get_mut(&mut v, m.path) {
                if x.as_str() == Some("") {
                    *x = json!(format!("data.{}", extensions.first().unwrap_or(&"bin")));
                }
            }
        }
    }
    v
}

#[test]
fn every_module_has_consistent_param_metadata() {
    let reg = Arc::new(Registry::builtin());
    let mut errors = Vec::new();
    for module in reg.iter() {
        let metas = module.param_meta();
        let c = Ctx {
            module: module.as_ref(),
            metas: &metas,
        };
        let id = c.id();
        if metas.is_empty() {
            errors.push(format!("{id}: no param metadata"));
            continue;
        }
        let mut seen = BTreeSet::new();
        for m in &metas {
            if !seen.insert(m.path) {
                errors.push(format!("{id}: `{}` declared twice", m.path));
            }
            if m.label.is_empty() {
                errors.push(format!("{id}: `{}` has no label", m.path));
            }
        }
        // `Network::add_node` inserts the defaults: they must validate.
        if let Err(e) = module.default_params().validate() {
            errors.push(format!("{id}: default params do not validate: {e}"));
        }
        let base = base_params(&c);
        if let Err(e) = c.validates(&base) {
            errors.push(format!("{id}: base params {base} do not validate: {e}"));
            continue;
        }
        // Every top-level field is described (the inspector shows nothing generic).
        if let J::Object(fields) = &base {
            for k in fields.keys() {
                let covered = metas
                    .iter()
                    .any(|m| m.path == k || m.path.starts_with(&format!("{k}.")));
                if !covered {
                    errors.push(format!("{id}: field `{k}` has no metadata"));
                }
            }
        }
        for m in &metas {
            let r = c.reveal(&base, m.path).and_then(|v| {
                c.validates(&v).map_err(|e| {
                    format!("{id}: params revealing `{}` do not validate: {e}", m.path)
                })?;
                check_kind(&c, &v, m.path, &m.kind)
            });
            if let Err(e) = r {
                errors.push(e);
            }
        }
    }
    assert!(
        errors.is_empty(),
        "{} problems:\n{}",
        errors.len(),
        errors.join("\n")
    );
}

#[test]
fn the_checker_catches_a_wrong_range() {
    // A module with a range its validate() rejects must be reported.
    let reg = Registry::builtin();
    let m = reg.get("view.viewer").expect("viewer");
    let metas = vec![ParamMeta::new(
        "camera.elevation",
        "Elevation",
        voxflow::graph::meta::number(-180.0, 180.0, 1.0, "°"),
    )];
    let c = Ctx {
        module: m.as_ref(),
        metas: &metas,
    };
    let base = base_params(&c);
    let kind = &metas[0].kind;
    assert!(check_kind(&c, &base, "camera.elevation", kind).is_err());
    // And a path that does not exist.
    assert!(c.reveal(&base, "camera.nope").is_err());
}
