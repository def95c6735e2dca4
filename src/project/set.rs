//! `--set NODE.PARAM=VALUE`: command-line overrides of a loaded project's params, for running
//! one project over many inputs (a Slurm array, GNU parallel) without editing the file.
//!
//! NODE is a node's name or numeric id; PARAM is a param name, with dots for nested fields
//! (`view.camera.azimuth`, `field.shape.fm`); VALUE is RON, as it would be written in the
//! project file (`'"sub-01.nii.gz"'`, `120`, `Z`, `(64, 64, 64)`); where the param holds a
//! string, a bare value is that string (`preset=magma`, `path=sub-01.nii.gz`).
//!
//! The override is spliced into the node's params as RON text (the full params, as a project
//! save writes them) at the addressed field, and the result goes through the very path a
//! project file's params take: the module's RON parser, then its `validate`. So an override
//! is accepted exactly when the same text in the file would be, and errors name the node,
//! the param and what was expected.

use crate::graph::Network;

/// One parsed `NODE.PATH=VALUE`.
#[derive(Clone, Debug, PartialEq)]
pub struct SetArg {
    pub node: String,
    pub path: Vec<String>,
    pub value: String,
}

/// Parses `NODE.PARAM[.FIELD…]=VALUE`.
pub fn parse_set(arg: &str) -> Result<SetArg, String> {
    let (lhs, value) = arg.split_once('=').ok_or_else(|| {
        format!("--set {arg}: expected NODE.PARAM=VALUE (e.g. --set iso.isovalue=120)")
    })?;
    let (node, path) = lhs.split_once('.').ok_or_else(|| {
        format!("--set {arg}: expected NODE.PARAM=VALUE, found no `.` between node and param")
    })?;
    let path: Vec<String> = path.split('.').map(|s| s.trim().to_string()).collect();
    if node.trim().is_empty() || path.iter().any(|s| s.is_empty()) {
        return Err(format!("--set {arg}: empty node or param name in `{lhs}`"));
    }
    if value.trim().is_empty() {
        return Err(format!(
            "--set {arg}: empty value (VALUE is RON, e.g. 120 or '\"a.nii\"')"
        ));
    }
    Ok(SetArg {
        node: node.trim().to_string(),
        path,
        value: value.trim().to_string(),
    })
}

/// Params set on the command line, per node, not yet validated: with the `--set`s that
/// touched them, in order.
type Pending = std::collections::BTreeMap<u64, (Box<dyn crate::graph::Params>, Vec<String>)>;

/// Applies `--set` arguments in order; returns one line per override applied. Each value
/// must fit its param's type at once; the rules between params (`format` against `path`'s
/// extension, `min ≤ max`) are checked once every `--set` of a node is in, as a file's
/// params are checked together, so that their order does not matter.
pub fn apply_sets(net: &mut Network, args: &[String]) -> Result<Vec<String>, String> {
    let mut done = Vec::new();
    let mut pending = Pending::new();
    for a in args {
        let s = match named_with_separators(net, a) {
            Some((node, rest)) => {
                let mut s = parse_set(&format!("n.{rest}"))?;
                s.node = node;
                s
            }
            None => parse_set(a)?,
        };
        let (id, params, line) = apply_one(net, &s, a, &pending)?;
        let mut args = pending.remove(&id).map_or_else(Vec::new, |(_, v)| v);
        args.push(a.clone());
        pending.insert(id, (params, args));
        done.push(line);
    }
    for (id, (params, args)) in pending {
        let arg = args.join(" --set ");
        let Some(node) = net.node(id) else { continue };
        let ctx = format!("node {} \"{}\" ({})", node.id, node.name, node.type_id);
        if let Err(pe) = params.validate() {
            let hint = net
                .registry()
                .get(&node.type_id)
                .and_then(|m| m.param_docs().into_iter().find(|d| d.name == pe.field))
                .map_or(String::new(), |d| format!(" (expected {})", d.doc));
            return Err(format!("--set {arg}: {ctx}: {pe}{hint}"));
        }
        net.set_params(id, params)
            .map_err(|e| format!("--set {arg}: {ctx}: {e}"))?;
    }
    Ok(done)
}

/// A node whose name holds a `.` or `=` (`slice.z`) and starts `arg` followed by a `.`: its
/// name and the rest of `arg` (`PARAM=VALUE`); the longest such name when several do.
fn named_with_separators(net: &Network, arg: &str) -> Option<(String, String)> {
    // Only where the rest names one of that node's params (`view.camera.azimuth` is the
    // viewer `view`'s camera even beside a node named `view.camera` without such a param).
    net.nodes()
        .filter(|n| n.name.contains(['.', '=']))
        .filter(|n| {
            let Some(rest) = arg
                .strip_prefix(n.name.as_str())
                .and_then(|r| r.strip_prefix('.'))
            else {
                return false;
            };
            let param = rest.split(['.', '=']).next().unwrap_or("").trim();
            n.params.to_json().get(param).is_some()
        })
        .max_by_key(|n| n.name.len())
        .map(|n| (n.name.clone(), arg[n.name.len() + 1..].to_string()))
}

/// One `--set` on top of what earlier ones set (`pending`): the node, its new params (their
/// types checked, their rules not yet) and the line that says what was set.
fn apply_one(
    net: &Network,
    s: &SetArg,
    arg: &str,
    pending: &Pending,
) -> Result<(u64, Box<dyn crate::graph::Params>, String), String> {
    let by_name: Vec<u64> = net
        .nodes()
        .filter(|n| n.name == s.node)
        .map(|n| n.id)
        .collect();
    // A number that names one node and numbers another could mean either: say so rather
    // than pick one silently.
    let by_id = s
        .node
        .parse::<u64>()
        .ok()
        .filter(|id| net.node(*id).is_some());
    if let (Some(id), [named]) = (by_id, by_name.as_slice()) {
        if *named != id {
            let what = |id: u64| {
                net.node(id).map_or(format!("node {id}"), |n| {
                    format!("node {id} \"{}\"", n.name)
                })
            };
            return Err(format!(
                "--set {arg}: `{}` is ambiguous: it is the name of {} and the id of {}; \
                 use {}'s id ({named}) or {}'s name",
                s.node,
                what(*named),
                what(id),
                what(*named),
                what(id)
            ));
        }
    }
    let id = match by_name.as_slice() {
        [id] => *id,
        [] => match s
            .node
            .parse::<u64>()
            .ok()
            .filter(|id| net.node(*id).is_some())
        {
            Some(id) => id,
            None => {
                let mut known: Vec<String> = net
                    .nodes()
                    .map(|n| format!("{} \"{}\"", n.id, n.name))
                    .collect();
                known.sort();
                return Err(format!(
                    "--set {arg}: no node named or numbered `{}`; nodes: {}",
                    s.node,
                    known.join(", ")
                ));
            }
        },
        many => {
            return Err(format!(
                "--set {arg}: {} nodes are named `{}` (ids {:?}): use the id",
                many.len(),
                s.node,
                many
            ))
        }
    };
    let node = net
        .node(id)
        .ok_or_else(|| format!("--set {arg}: node {id} vanished"))?;
    let ctx = format!("node {} \"{}\" ({})", node.id, node.name, node.type_id);
    if node.placeholder().is_some() {
        return Err(format!(
            "--set {arg}: {ctx} is a placeholder (an unknown module type, or params of a newer \
             type_version); its params cannot be set"
        ));
    }
    let module = net
        .registry()
        .get(&node.type_id)
        .cloned()
        .ok_or_else(|| format!("--set {arg}: {ctx}: unknown module type"))?;
    let text = pending
        .get(&id)
        .map_or_else(|| node.params.to_ron(), |(p, _)| p.to_ron());
    let dotted = s.path.join(".");
    let span = value_span(&text, &s.path).map_err(|m| format!("--set {arg}: {ctx}: {m}"))?;
    // Where the param holds a string now, a bare value is that string (`preset=magma`, as a
    // shell makes `preset="magma"` of it): quoted for RON, unless it is quoted already.
    let value = if text[span.clone()].trim_start().starts_with('"') && !s.value.starts_with('"') {
        format!("{:?}", s.value)
    } else {
        s.value.clone()
    };
    let new_text = format!("{}{}{}", &text[..span.start], value, &text[span.end..]);
    let doc = module
        .param_docs()
        .into_iter()
        .find(|d| d.name == s.path[0])
        .map_or(String::new(), |d| format!(" (expected {})", d.doc));
    let params = module.parse_params(&new_text).map_err(|e| {
        format!(
            "--set {arg}: {ctx}: param `{dotted}`: value `{}` does not fit: {}{doc}",
            s.value,
            e.code.to_string().trim_end_matches('.')
        )
    })?;
    Ok((id, params, format!("{ctx}: {dotted} = {}", s.value)))
}

/// A minimal scanner over RON text as `Params::to_ron` writes it: finds the byte range of
/// the value at a field path (`(a: (b: 1))` with path `[a, b]` → the `1`).
pub(crate) fn value_span(text: &str, path: &[String]) -> Result<std::ops::Range<usize>, String> {
    let b = text.as_bytes();
    let mut start = 0usize;
    let mut end = b.len();
    let mut walked = String::new();
    for seg in path {
        // The value must be a struct: optional identifier (an enum's struct variant, or
        // `Some`), then `( key: value, … )`.
        let mut i = skip_ws(b, start);
        while i < end && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
            i += 1;
        }
        i = skip_ws(b, i);
        let what = if walked.is_empty() {
            "the params".to_string()
        } else {
            format!("`{walked}`")
        };
        if i >= end || b[i] != b'(' {
            return Err(format!(
                "{what} has no field `{seg}`: it is `{}`, not a struct",
                text[start..end].trim()
            ));
        }
        i += 1;
        let mut keys = Vec::new();
        let mut found = None;
        loop {
            i = skip_ws(b, i);
            if i >= end || b[i] == b')' {
                break;
            }
            let k0 = i;
            while i < end && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            let key = &text[k0..i];
            i = skip_ws(b, i);
            if key.is_empty() || i >= end || b[i] != b':' {
                // A tuple struct or tuple: no named fields here.
                return Err(format!(
                    "{what} has no field `{seg}`: it is `{}`, without named fields",
                    text[start..end].trim()
                ));
            }
            i += 1;
            let v0 = skip_ws(b, i);
            let v1 = skip_value(b, v0, end);
            keys.push(key.to_string());
            if key == seg {
                found = Some((v0, trim_end(b, v0, v1)));
            }
            i = skip_ws(b, v1);
            if i < end && b[i] == b',' {
                i += 1;
            }
        }
        let Some((v0, v1)) = found else {
            return Err(if walked.is_empty() {
                format!("no param `{seg}`; its params are: {}", keys.join(", "))
            } else {
                format!("{what} has no field `{seg}`; fields: {}", keys.join(", "))
            });
        };
        start = v0;
        end = v1;
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(seg);
    }
    Ok(start..end)
}

fn skip_ws(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && b[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

fn trim_end(b: &[u8], s: usize, mut e: usize) -> usize {
    while e > s && b[e - 1].is_ascii_whitespace() {
        e -= 1;
    }
    e
}

/// End of the value starting at `i`: up to a `,` or closing bracket at depth 0.
fn skip_value(b: &[u8], mut i: usize, end: usize) -> usize {
    let mut depth = 0i32;
    while i < end {
        match b[i] {
            b'"' => {
                i += 1;
                while i < end && b[i] != b'"' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
            }
            b'\'' => {
                i += 1;
                while i < end && b[i] != b'\'' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
            }
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => {
                if depth == 0 {
                    return i;
                }
                depth -= 1;
            }
            b',' if depth == 0 => return i,
            _ => {}
        }
        i += 1;
    }
    end.min(i)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn spans_of_nested_fields() {
        let t = "(\n    shape: MarschnerLobb(fm: 6.0, alpha: 0.25),\n    dims: (128, 128, 128),\n    name: \"a, (b)\",\n    cam: (azimuth: 30.0, z: [1, 2]),\n)";
        assert_eq!(&t[value_span(t, &p(&["dims"])).unwrap()], "(128, 128, 128)");
        assert_eq!(&t[value_span(t, &p(&["shape", "fm"])).unwrap()], "6.0");
        assert_eq!(&t[value_span(t, &p(&["name"])).unwrap()], "\"a, (b)\"");
        assert_eq!(&t[value_span(t, &p(&["cam", "z"])).unwrap()], "[1, 2]");
        assert_eq!(&t[value_span(t, &p(&["cam", "azimuth"])).unwrap()], "30.0");
        let e = value_span(t, &p(&["cam", "zoom"])).unwrap_err();
        assert!(
            e.contains("`cam` has no field `zoom`") && e.contains("azimuth, z"),
            "{e}"
        );
        let e = value_span(t, &p(&["dims", "x"])).unwrap_err();
        assert!(e.contains("without named fields"), "{e}");
        let e = value_span(t, &p(&["nope"])).unwrap_err();
        assert!(e.contains("shape, dims, name, cam"), "{e}");
    }

    /// A bare value for a param that holds a string is that string (as a shell leaves
    /// `preset=magma`); a quoted one is taken as it is; other params still read RON.
    #[test]
    fn a_bare_value_of_a_string_param_is_a_string() {
        let registry = std::sync::Arc::new(crate::graph::Registry::builtin());
        let text = include_str!("../../projects/quickstart.ron");
        let mut net = crate::project::load_str(text, "quickstart.ron", registry).unwrap();
        let preset = |net: &Network| {
            let n = net.node_by_name("colors").unwrap();
            n.params.to_ron()
        };
        apply_sets(&mut net, &["colors.preset=magma".into()]).unwrap();
        assert!(
            preset(&net).contains("preset: \"magma\""),
            "{}",
            preset(&net)
        );
        apply_sets(&mut net, &["colors.preset=\"hot\"".into()]).unwrap();
        assert!(preset(&net).contains("preset: \"hot\""), "{}", preset(&net));
        let e = apply_sets(&mut net, &["colors.preset=nosuchmap".into()]).unwrap_err();
        assert!(e.contains("nosuchmap"), "{e}");
        let e = apply_sets(&mut net, &["axial.position=abc".into()]).unwrap_err();
        assert!(e.contains("position"), "{e}");
    }

    /// Rules between params hold for a node's `--set`s together, whatever their order: a
    /// path whose extension names no format, then the format (review30: the first had been
    /// refused alone); a rule broken after all of them is still refused, naming the last.
    #[test]
    fn rules_between_params_are_checked_after_every_set_of_a_node() {
        let registry = std::sync::Arc::new(crate::graph::Registry::builtin());
        let text = "Project(format_version: 1, nodes: [\
            Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1),\
            Node(id: 2, name: \"iso\", type_id: \"surface.isosurface\", type_version: 1),\
            Node(id: 3, name: \"stl\", type_id: \"io.export_mesh\", type_version: 1, params: (path: \"m.ply\"))],\
            links: [Link(from: (1, \"field\"), to: (2, \"field\")), Link(from: (2, \"mesh\"), to: (3, \"mesh\"))])";
        let mut net = crate::project::load_str(text, "p.ron", registry).unwrap();
        let sets = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let before = net.node_by_name("stl").unwrap().params.to_ron();
        let e = apply_sets(
            &mut net,
            &sets(&["stl.path=brain.dat", "iso.isovalue=0.25"]),
        )
        .unwrap_err();
        assert!(e.starts_with("--set stl.path=brain.dat: node 3"), "{e}");
        // A rule broken by the sets of a node together names them all.
        let e =
            apply_sets(&mut net, &sets(&["stl.format=Auto", "stl.path=brain.dat"])).unwrap_err();
        assert!(
            e.starts_with("--set stl.format=Auto --set stl.path=brain.dat: node 3"),
            "{e}"
        );
        // Nothing of a refused node's sets is applied.
        assert_eq!(net.node_by_name("stl").unwrap().params.to_ron(), before);
        apply_sets(&mut net, &sets(&["stl.path=brain.dat", "stl.format=Stl"]))
            .unwrap_or_else(|e| panic!("{e}"));
        let p = net.node_by_name("stl").unwrap().params.to_ron();
        assert!(p.contains("\"brain.dat\"") && p.contains("Stl"), "{p}");
    }

    /// A node named with a dot (`slice.z`) is addressed by its name, the longest that fits.
    #[test]
    fn a_node_name_with_dots_is_found() {
        let registry = std::sync::Arc::new(crate::graph::Registry::builtin());
        let text = include_str!("../../projects/quickstart.ron")
            .replace("name: \"axial\"", "name: \"slice.z\"")
            .replace("name: \"colors\"", "name: \"slice\"");
        let mut net = crate::project::load_str(&text, "q.ron", registry).unwrap();
        apply_sets(&mut net, &["slice.z.position=0.25".into()]).unwrap();
        let z = net.node_by_name("slice.z").unwrap().params.to_ron();
        assert!(z.contains("position: 0.25"), "{z}");
        // The shorter name still takes what is its own.
        apply_sets(&mut net, &["slice.preset=magma".into()]).unwrap();
        let c = net.node_by_name("slice").unwrap().params.to_ron();
        assert!(c.contains("\"magma\""), "{c}");
        // A dotted name whose node has no such param leaves the path to the shorter name:
        // `view.camera.azimuth` is the viewer's camera beside a node named `view.camera`.
        let id = net.node_by_name("slice").unwrap().id;
        net.rename(id, "view.camera").unwrap();
        apply_sets(&mut net, &["view.camera.azimuth=40".into()]).unwrap();
        let v = net.node_by_name("view").unwrap().params.to_ron();
        assert!(v.contains("azimuth: 40.0"), "{v}");
    }

    /// A NODE that is one node's name and another node's id is refused, naming both, rather
    /// than silently taking the name (review17 D8).
    #[test]
    fn a_name_that_is_another_nodes_id_is_ambiguous() {
        let registry = std::sync::Arc::new(crate::graph::Registry::builtin());
        let text =
            include_str!("../../projects/quickstart.ron").replace("name: \"axial\"", "name: \"4\"");
        let mut net = crate::project::load_str(&text, "q.ron", registry).unwrap();
        let named = net.node_by_name("4").unwrap().id;
        assert_ne!(named, 4);
        let other = net.node(4).expect("a node with id 4").name.clone();
        let e = apply_sets(&mut net, &["4.position=0.3".into()]).unwrap_err();
        assert!(
            e.contains(&format!("node {named} \"4\""))
                && e.contains(&format!("node 4 \"{other}\""))
                && e.contains("ambiguous"),
            "{e}"
        );
        // The other spellings still reach each one.
        apply_sets(&mut net, &[format!("{named}.position=0.3")]).unwrap();
        let z = net.node(named).unwrap().params.to_ron();
        assert!(z.contains("position: 0.3"), "{z}");
    }

    #[test]
    fn parse_forms() {
        assert_eq!(
            parse_set("view.camera.azimuth=45").unwrap(),
            SetArg {
                node: "view".into(),
                path: p(&["camera", "azimuth"]),
                value: "45".into()
            }
        );
        assert_eq!(
            parse_set("a.path=\"x=y.nii\"").unwrap().value,
            "\"x=y.nii\""
        );
        assert!(parse_set("noeq").is_err());
        assert!(parse_set("nodot=1").is_err());
        assert!(parse_set("a.=1").is_err());
        assert!(parse_set("a.b=").is_err());
    }
}
