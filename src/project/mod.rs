//! Projects: networks saved as readable RON.
//!
//! Schema (format_version 1):
//! ```ron
//! Project(
//!     format_version: 1,
//!     nodes: [
//!         Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1,
//!              pos: (40.0, 80.0), params: (dims: (64, 64, 64), ...)),
//!     ],
//!     links: [
//!         Link(from: (1, "field"), to: (3, "field")),
//!     ],
//! )
//! ```
//! Params are written in full (defaults included). Saves are deterministic (nodes by id,
//! links sorted) and atomic (temporary file + rename); load → save → load is the identity.
//! Each node's params go through its module's migration hook when `type_version` is older.
//! Every load error names the file, line:column, the node, and what was expected.
//!
//! A node whose `type_id` this build does not know, or whose `type_version` is newer than its
//! module's here, loads as a placeholder ([`crate::graph::PlaceholderParams`]) with a located
//! warning: it keeps its type version and params text, which save writes back byte for byte;
//! links to it are kept by port name.

use std::path::Path;
use std::sync::Arc;

use serde::Deserialize;

pub mod set;

use crate::graph::{GraphError, Network, Registry};
use crate::util::line_col;

/// The project format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// A located load error: `FILE:LINE:COL: [node …: ]message`.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectError {
    pub file: String,
    pub line: usize,
    pub col: usize,
    /// `node 3 "axial" (slice.ortho)` or `link 2`, when the error belongs to one.
    pub context: Option<String>,
    pub message: String,
}

impl std::fmt::Display for ProjectError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Line 0 is no place in the file (it could not be read): the file alone.
        if self.line == 0 {
            write!(f, "{}: ", self.file)?;
        } else {
            write!(f, "{}:{}:{}: ", self.file, self.line, self.col)?;
        }
        if let Some(c) = &self.context {
            write!(f, "{c}: ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ProjectError {}

#[derive(Deserialize)]
#[serde(rename = "Project", deny_unknown_fields)]
struct ProjectFile<'a> {
    format_version: u32,
    #[serde(borrow)]
    nodes: Vec<&'a ron::value::RawValue>,
    #[serde(borrow, default)]
    links: Vec<&'a ron::value::RawValue>,
}

#[derive(Deserialize)]
#[serde(rename = "Node", deny_unknown_fields)]
struct NodeFile<'a> {
    id: u64,
    name: String,
    type_id: String,
    type_version: u32,
    #[serde(default)]
    pos: (f32, f32),
    /// Missing: every param takes its default, as `params: ()`.
    #[serde(borrow, default, deserialize_with = "present")]
    params: Option<&'a ron::value::RawValue>,
}

/// A field that is there as itself, not as RON's `Some(…)` (its absence is the `None`).
fn present<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<&'de ron::value::RawValue>, D::Error> {
    <&ron::value::RawValue>::deserialize(d).map(Some)
}

#[derive(Deserialize)]
#[serde(rename = "Link", deny_unknown_fields)]
struct LinkFile {
    from: (u64, String),
    to: (u64, String),
}

/// The farthest a node's `pos` may be from the origin on each axis. A node's position is
/// where the editor draws it: far beyond any network's extent, the graph view's float
/// arithmetic (egui-snarl's wire layout) fails, at 1e37 with a panic, so such a file (made
/// by hand or a script) is refused at load, located, rather than crashing the editor.
pub const MAX_POS: f32 = 1e6;

/// Whether `pos` is finite and within [`MAX_POS`] on both axes.
fn pos_ok(pos: (f32, f32)) -> bool {
    [pos.0, pos.1]
        .iter()
        .all(|v| v.is_finite() && v.abs() <= MAX_POS)
}

/// Turns ron's messages into plain sentences ("Unexpected field named `x` in `Foo`…").
fn ron_message(e: &ron::error::SpannedError) -> String {
    // ron says "Unexpected missing field named `minor` in `Torus`": say it plainly.
    if let ron::Error::MissingStructField { field, outer } = &e.code {
        return match outer {
            Some(o) => format!("`{o}` needs its field `{field}`, which is missing"),
            None => format!("missing field `{field}`"),
        };
    }
    let m = e.code.to_string();
    m.trim_end_matches('.').to_string()
}

struct Locator<'t> {
    text: &'t str,
    file: String,
}

impl<'t> Locator<'t> {
    /// Byte offset of a sub-slice of the text (falls back to 0 if it is not one).
    fn offset_of(&self, sub: &str) -> usize {
        let base = self.text.as_ptr() as usize;
        let p = sub.as_ptr() as usize;
        if p >= base && p + sub.len() <= base + self.text.len() {
            p - base
        } else {
            0
        }
    }
    fn at(&self, offset: usize, context: Option<String>, message: String) -> ProjectError {
        let (line, col) = line_col(self.text, offset);
        ProjectError {
            file: self.file.clone(),
            line,
            col,
            context,
            message,
        }
    }
    /// Maps a ron error inside `sub` (a slice of the text) to a file position.
    fn ron_err(
        &self,
        sub: &str,
        e: &ron::error::SpannedError,
        context: Option<String>,
        expected: &str,
    ) -> ProjectError {
        let (bl, bc) = line_col(self.text, self.offset_of(sub));
        let (l, c) = (e.span.start.line.max(1), e.span.start.col.max(1));
        let (mut line, mut col) = if l == 1 {
            (bl, bc + c - 1)
        } else {
            (bl + l - 1, c)
        };
        let mut message = ron_message(e);
        // ron reads `48.0` where an integer goes as `48`, then stumbles on `.0` ("Expected
        // comma"): say what was meant, at the number.
        let at = self.offset_of(sub) + span_offset(sub, &e.span.start);
        if let Some((start, number)) = float_for_int(self.text, at, &message) {
            message = format!("expected an integer, found `{number}`");
            (line, col) = line_col(self.text, start);
        }
        // ron's "Integer is out of bounds" names neither the number nor the bounds: a
        // negative count, or one past the type's largest value.
        if matches!(e.code, ron::Error::IntegerOutOfBounds) {
            if let Some((start, number)) = int_token_at(self.text, at) {
                message = if number.starts_with('-') {
                    format!("expected a whole number ≥ 0, found `{number}`")
                } else {
                    format!("integer `{number}` is too large here")
                };
                (line, col) = line_col(self.text, start);
            }
        }
        // A string missing its closing quote runs on to the next quote, swallowing the keys
        // between (`name: "view, type_id: "…`), and ron stumbles later: say so, at its start.
        if let Some(start) = swallowing_string(sub, at - self.offset_of(sub)) {
            message = format!(
                "{message}; the string that opens here runs on over `key:` text: is its \
                 closing quote missing?"
            );
            (line, col) = line_col(self.text, self.offset_of(sub) + start);
        }
        if !expected.is_empty() {
            message = format!("{message} (expected {expected})");
        }
        ProjectError {
            file: self.file.clone(),
            line,
            col,
            context,
            message,
        }
    }
}

/// The offset of the last string literal in `text` before `before` whose content holds
/// `, key:` (an identifier and a colon after a comma) and that ends in the token the error is
/// in: a string whose closing quote is missing has run on over the next fields.
fn swallowing_string(text: &str, before: usize) -> Option<usize> {
    literals(text)
        .into_iter()
        // Ending where ron stumbles: the error is in the token right after the closing quote
        // (the word the next real string began with), not somewhere later on the line.
        .filter(|l| {
            l.string
                && l.closed
                && l.end <= before
                && text.get(l.end..before).is_some_and(|gap| {
                    !gap.contains(|c: char| c.is_whitespace() || ",:()[]".contains(c))
                })
        })
        .filter(|l| {
            let content = text.get(l.start..l.end).unwrap_or("");
            content.split(',').skip(1).any(|rest| {
                let rest = rest.trim_start();
                let key = rest
                    .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .unwrap_or(rest.len());
                key > 0 && rest[key..].trim_start().starts_with(':')
            })
        })
        .map(|l| l.start)
        .next_back()
}

/// Byte offset in `text` of a ron position (1-based line, column in characters).
fn span_offset(text: &str, pos: &ron::error::Position) -> usize {
    let mut off = 0;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if i + 1 == pos.line.max(1) {
            return off
                + line
                    .char_indices()
                    .nth(pos.col.max(1) - 1)
                    .map_or(line.len(), |(b, _)| b);
        }
        off += line.len();
    }
    text.len()
}

/// Where ron stopped at `at` in `text` with `message` after an integer, the decimal point of
/// a number such as `48.0` (an integer field or tuple element given a float; an exponent,
/// `1e3`, ron already calls an invalid digit): the number's start and its text. `None` for
/// any other error.
fn float_for_int(text: &str, at: usize, message: &str) -> Option<(usize, String)> {
    if !message.starts_with("Expected") || at == 0 || at >= text.len() {
        return None;
    }
    let b = text.as_bytes();
    if b[at] != b'.'
        || !b[at - 1].is_ascii_digit()
        || !b.get(at + 1).is_some_and(u8::is_ascii_digit)
    {
        return None;
    }
    let mut start = at;
    while start > 0 && (b[start - 1].is_ascii_digit() || b[start - 1] == b'_') {
        start -= 1;
    }
    if start > 0 && matches!(b[start - 1], b'-' | b'+') {
        start -= 1;
    }
    let mut end = at + 1;
    while end < b.len()
        && (b[end].is_ascii_alphanumeric()
            || b[end] == b'_'
            || (matches!(b[end], b'+' | b'-') && matches!(b[end - 1], b'e' | b'E')))
    {
        end += 1;
    }
    Some((start, text[start..end].to_string()))
}

/// The integer literal (sign included) that the byte offset `at` is in or just after.
fn int_token_at(text: &str, at: usize) -> Option<(usize, String)> {
    let b = text.as_bytes();
    let digit = |c: u8| c.is_ascii_digit() || c == b'_';
    let mut end = at.min(b.len());
    while end < b.len() && digit(b[end]) {
        end += 1;
    }
    let mut start = end;
    while start > 0 && digit(b[start - 1]) {
        start -= 1;
    }
    if start == end {
        return None;
    }
    if start > 0 && matches!(b[start - 1], b'-' | b'+') {
        start -= 1;
    }
    Some((start, text[start..end].to_string()))
}

/// The value text at the start of `rest`, up to the next delimiter (at most 40 characters),
/// to show what was found where something else was expected.
fn found_token(rest: &str) -> String {
    let rest = rest.trim_start();
    let end = rest
        .char_indices()
        .find(|&(i, c)| c == '\n' || (i > 0 && matches!(c, ',' | ')' | ']' | '}')))
        .map_or(rest.len(), |(i, _)| i);
    let t = rest[..end].trim_end();
    match t.char_indices().nth(40) {
        Some((i, _)) => format!("{}…", &t[..i]),
        None => t.to_string(),
    }
}

/// Finds `name:` as a field key inside `text` (for locating a bad param).
fn find_key(text: &str, name: &str) -> Option<usize> {
    if name.is_empty() {
        return None; // `find("")` matches everywhere and would never advance
    }
    let bytes = text.as_bytes();
    let mut start = 0;
    while let Some(i) = text[start..].find(name) {
        let at = start + i;
        let before_ok =
            at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let rest = text[at + name.len()..].trim_start();
        if before_ok && rest.starts_with(':') {
            return Some(at);
        }
        start = at + name.len();
    }
    None
}

/// A syntax error of the project text, located and said as plainly as can be: an
/// unterminated string where it opened (ron reports it lines later, where the string's
/// swallowed text stops parsing), the node the error is in, and nesting deeper than ron reads
/// in words.
fn syntax_error(loc: &Locator, e: &ron::error::SpannedError) -> ProjectError {
    let text = loc.text;
    let off = span_offset(text, &e.span.start);
    if matches!(e.code, ron::error::Error::UnclosedBlockComment) {
        // ron stops where the text ends, past everything the comment swallowed: say where
        // it opens, and name a node only when it opens inside one.
        if let Some(c) = literals(text).into_iter().find(|l| !l.string && !l.closed) {
            return loc.at(
                c.start,
                inside_node(text, c.start),
                "unclosed block comment: the `/*` here has no matching `*/` (comments nest: \
                 each `/*` needs its own), so the rest of the file is comment"
                    .into(),
            );
        }
    }
    if let Some(q) = unclosed_string(text, off) {
        let (l, c) = (e.span.start.line, e.span.start.col);
        let message = format!(
            "unterminated string: the string that opens here runs past the end of its line \
             (a closing `\"` missing?; the text after it stops parsing at {l}:{c}: {})",
            ron_message(e)
        );
        return loc.at(q, enclosing_node(text, q), message);
    }
    if matches!(e.code, ron::error::Error::ExceededRecursionLimit) {
        return loc.at(
            off,
            enclosing_node(text, off),
            "brackets nested too deeply (a project nests a few levels; this is not one)".into(),
        );
    }
    match enclosing_node(text, off) {
        Some(node) => loc.ron_err(text, e, Some(node), ""),
        None => loc.ron_err(
            text,
            e,
            None,
            "Project(format_version: N, nodes: [Node(..), ..], links: [Link(..), ..])",
        ),
    }
}

/// A comment or a string literal of the project text, as RON reads them: `start..end` in
/// bytes, `end` past the closing delimiter (the text's end for one never closed).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Literal {
    start: usize,
    end: usize,
    string: bool,
    closed: bool,
}

/// The comments and string literals of `text`, in order: line and nested block comments,
/// strings with escapes (which may run over lines, as RON allows), raw strings and character
/// literals (a lone quote is left to ron).
fn literals(text: &str) -> Vec<Literal> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let start = i;
        let (end, string, closed) = match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                let end = text[i..].find('\n').map_or(b.len(), |n| i + n);
                (end, false, true)
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let (mut depth, mut j) = (1, i + 2);
                while j < b.len() && depth > 0 {
                    if b[j..].starts_with(b"/*") {
                        depth += 1;
                        j += 2;
                    } else if b[j..].starts_with(b"*/") {
                        depth -= 1;
                        j += 2;
                    } else {
                        j += 1;
                    }
                }
                (j, false, depth == 0)
            }
            b'r' if (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
                && matches!(b.get(i + 1), Some(b'"' | b'#')) =>
            {
                let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
                let open = i + 1 + hashes;
                if b.get(open) != Some(&b'"') {
                    i += 1;
                    continue;
                }
                let close = format!("\"{}", "#".repeat(hashes));
                match text[open + 1..].find(&close) {
                    Some(n) => (open + 1 + n + close.len(), true, true),
                    None => (b.len(), true, false),
                }
            }
            b'\'' => {
                let end = if b.get(i + 1) == Some(&b'\\') {
                    i + 3
                } else {
                    i + 2
                };
                i = if b.get(end) == Some(&b'\'') {
                    end + 1
                } else {
                    i + 1
                };
                continue;
            }
            b'"' => {
                let mut j = i + 1;
                loop {
                    match b.get(j) {
                        None => break (b.len(), true, false),
                        Some(b'\\') => j += 2,
                        Some(b'"') => break (j + 1, true, true),
                        Some(_) => j += 1,
                    }
                }
            }
            _ => {
                i += 1;
                continue;
            }
        };
        out.push(Literal {
            start,
            end: end.min(b.len()),
            string,
            closed,
        });
        i = end.max(i + 1);
    }
    out
}

/// The byte offset of the string literal before `off` that most likely lacks its closing
/// quote: one never closed, or one that runs over a line break (project strings, names and
/// paths, are one line) and closes on the line where ron stopped, that is, at what was meant
/// to open the next string. A string over several lines that closes well before the error is
/// a valid one, and not blamed.
fn unclosed_string(text: &str, off: usize) -> Option<usize> {
    let line_of = |at: usize| {
        let from = text[..at].rfind('\n').map_or(0, |n| n + 1);
        let to = text[at..].find('\n').map_or(text.len(), |n| at + n);
        from..=to
    };
    literals(text)
        .into_iter()
        .take_while(|l| l.start < off)
        .find(|l| {
            l.string
                && (!l.closed
                    || (text[l.start..l.end].contains('\n') && line_of(l.end - 1).contains(&off)))
        })
        .map(|l| l.start)
}

/// `text` with every comment and string literal blanked out (same length, same offsets), so
/// that a search for `Node(` finds only the project's own.
fn code_only(text: &str) -> String {
    let mut b = text.as_bytes().to_vec();
    for l in literals(text) {
        b[l.start..l.end].fill(b' ');
    }
    String::from_utf8(b).unwrap_or_default()
}

/// `node 3 "axial" (slice.ortho)` for the `Node(` the offset `off` is in (the last one that
/// starts before it, when no `links` list starts in between), with what of its id, name and
/// type can be read.
fn enclosing_node(text: &str, off: usize) -> Option<String> {
    let code = code_only(text);
    let before = &code[..off.min(code.len())];
    let start = before.rfind("Node(")?;
    if before[start..].contains("links:") {
        return None;
    }
    let node = &text[start..];
    let field = |key: &str| {
        let at = find_key(node, key)?;
        let rest = node[at + key.len()..]
            .trim_start()
            .strip_prefix(':')?
            .trim_start();
        let v = match rest.strip_prefix('"') {
            Some(q) => format!("\"{}\"", &q[..q.find(['"', '\n'])?]),
            None => rest[..rest.find(|c: char| !c.is_ascii_digit())?].to_string(),
        };
        (!v.is_empty()).then_some(v)
    };
    let id = field("id")?;
    let mut ctx = format!("node {id}");
    if let Some(name) = field("name") {
        ctx = format!("{ctx} {name}");
    }
    if let Some(t) = field("type_id") {
        ctx = format!("{ctx} ({})", t.trim_matches('"'));
    }
    Some(ctx)
}

/// [`enclosing_node`] for an offset that is inside that node's parentheses, `None` for one
/// after the node has closed (between nodes, before `links:`). Brackets are counted in the
/// text without its comments and strings, so a node whose text a comment swallows is open.
fn inside_node(text: &str, off: usize) -> Option<String> {
    let ctx = enclosing_node(text, off)?;
    let code = code_only(text);
    let start = code[..off.min(code.len())].rfind("Node(")? + "Node".len();
    let mut depth = 0usize;
    for c in code[start..off.min(code.len())].chars() {
        match c {
            '(' | '[' | '{' => depth += 1,
            ')' | ']' | '}' => {
                depth = depth.saturating_sub(1);
                if depth == 0 {
                    return None;
                }
            }
            _ => {}
        }
    }
    Some(ctx)
}

/// A loaded project and what the user should be told although it did not stop the load
/// (unknown module types kept as placeholders), each located like an error.
pub struct Loaded {
    pub network: Network,
    pub warnings: Vec<ProjectError>,
    /// Where each node stands in the text, to locate what is found after the load.
    pub locations: NodeLocations,
}

/// Where each node of a loaded project stands in its text, so that a problem found after the
/// load (an unconnected input, a missing file, two sinks writing one file) is reported as
/// `FILE:LINE:COL` like a load error.
#[derive(Clone, Debug, Default)]
pub struct NodeLocations {
    file: String,
    text: String,
    /// Byte range of each node's `Node(…)` text.
    nodes: std::collections::BTreeMap<u64, std::ops::Range<usize>>,
    /// The params (node, top-level key) whose value came from `--set`, not the file.
    set_by_cli: std::collections::BTreeSet<(u64, String)>,
}

impl NodeLocations {
    /// Locations for a network not read from a file: [`NodeLocations::at`] gives `file`.
    pub fn unknown(file: &str) -> Self {
        NodeLocations {
            file: file.to_string(),
            ..Default::default()
        }
    }
    /// Records that param `key` of node `id` was given with `--set`.
    pub fn mark_set(&mut self, id: u64, key: &str) {
        self.set_by_cli.insert((id, key.to_string()));
    }
    /// Said after a message about param `key` of node `id` whose value came from `--set`: its
    /// location is the param's in the file, the value is not the file's.
    pub fn set_note(&self, id: u64, key: &str) -> &'static str {
        if self.set_by_cli.contains(&(id, key.to_string())) {
            " (the value given with --set)"
        } else {
            ""
        }
    }
    /// Whether node `id` is in the text.
    pub fn knows(&self, id: u64) -> bool {
        self.nodes.contains_key(&id)
    }
    /// `FILE:LINE:COL` of node `id`'s `key:` (a param or node field), else of the node;
    /// the file alone when the node is not in the text.
    pub fn at(&self, id: u64, key: Option<&str>) -> String {
        let Some(r) = self.nodes.get(&id) else {
            return self.file.clone();
        };
        let node = &self.text[r.clone()];
        let off = key
            .and_then(|k| find_key(node, k))
            .map_or(r.start, |o| r.start + o);
        let (line, col) = line_col(&self.text, off);
        format!("{}:{line}:{col}", self.file)
    }
}

/// Parses a project from text. `file` names it in errors; relative paths in params are the
/// caller's business (set `Evaluator::base_dir` to the project's folder). Warnings are
/// dropped; see [`load_str_report`].
pub fn load_str(text: &str, file: &str, registry: Arc<Registry>) -> Result<Network, ProjectError> {
    load_str_report(text, file, registry).map(|l| l.network)
}

/// Parses a project from text, returning the network and the load's warnings.
pub fn load_str_report(
    text: &str,
    file: &str,
    registry: Arc<Registry>,
) -> Result<Loaded, ProjectError> {
    let mut warnings = Vec::new();
    let loc = Locator {
        text,
        file: file.to_string(),
    };
    let pf: ProjectFile = ron::from_str(text).map_err(|e| syntax_error(&loc, &e))?;
    if pf.format_version != FORMAT_VERSION {
        let off = find_key(text, "format_version").unwrap_or(0);
        let msg = if pf.format_version > FORMAT_VERSION {
            format!(
                "format_version {} was written by a newer voxflow; this one reads {FORMAT_VERSION}",
                pf.format_version
            )
        } else {
            format!(
                "unknown format_version {} (expected {FORMAT_VERSION})",
                pf.format_version
            )
        };
        return Err(loc.at(off, None, msg));
    }
    let mut net = Network::new(registry.clone());
    let mut locations = NodeLocations {
        file: file.to_string(),
        text: text.to_string(),
        ..Default::default()
    };
    let mut names: std::collections::HashMap<String, u64> = Default::default();
    for (i, raw) in pf.nodes.iter().enumerate() {
        let src = raw.get_ron();
        let node_ctx = format!("node #{}", i + 1);
        let nf: NodeFile = ron::from_str(src).map_err(|e| {
            loc.ron_err(
                src,
                &e,
                Some(node_ctx.clone()),
                "Node(id, name, type_id, type_version; pos and params may be left out)",
            )
        })?;
        let ctx = format!("node {} \"{}\" ({})", nf.id, nf.name, nf.type_id);
        let node_off = loc.offset_of(src) + src.len() - src.trim_start().len();
        locations
            .nodes
            .insert(nf.id, node_off..loc.offset_of(src) + src.len());
        // Two nodes of one name run, but a name no longer says which one is meant.
        match names.get(&nf.name) {
            Some(&first) => {
                let off = find_key(src, "name").map_or(node_off, |o| loc.offset_of(src) + o);
                warnings.push(loc.at(
                    off,
                    Some(ctx.clone()),
                    format!(
                        "node {first} has this name too: `--set` refuses the name as ambiguous \
                         (use the id, {}), and messages tell the two apart only by id",
                        nf.id
                    ),
                ));
            }
            None => {
                names.insert(nf.name.clone(), nf.id);
            }
        }
        if !pos_ok(nf.pos) {
            let off = find_key(src, "pos").map_or(node_off, |o| loc.offset_of(src) + o);
            return Err(loc.at(
                off,
                Some(ctx),
                format!(
                    "pos ({:?}, {:?}) must be finite and within ±{MAX_POS} on each axis (where the \
                     editor draws the node; further out its view cannot show it)",
                    nf.pos.0, nf.pos.1
                ),
            ));
        }
        // The params' text (`()` when left out: every param its default) and where errors in
        // it are located (the end of the node when it is left out).
        let (psrc, ptext_src) = match nf.params {
            Some(p) => (p.get_ron(), p.get_ron()),
            None => (&src[src.len()..], "()"),
        };
        let Some(module) = registry.get(&nf.type_id) else {
            let off = find_key(src, "type_id").map_or(node_off, |o| loc.offset_of(src) + o);
            let known: Vec<_> = registry.type_ids().collect();
            net.insert_placeholder(
                nf.id,
                &nf.type_id,
                nf.type_version,
                &nf.name,
                ptext_src.trim(),
                [nf.pos.0, nf.pos.1],
            )
            .map_err(|e| {
                let off = find_key(src, "id").map_or(node_off, |o| loc.offset_of(src) + o);
                loc.at(off, Some(ctx.clone()), e.to_string())
            })?;
            let near = near_type(&nf.type_id, &known)
                .map(|k| format!("did you mean \"{k}\"? "))
                .unwrap_or_default();
            warnings.push(loc.at(
                off,
                Some(ctx),
                format!(
                    "unknown module type \"{}\" ({near}saved by a newer voxflow?): kept as a \
                     placeholder that never runs and saves back unchanged; known types: {}",
                    nf.type_id,
                    known.join(", ")
                ),
            ));
            continue;
        };
        let current = module.info().type_version;
        if nf.type_version > current {
            // Written by a newer voxflow: no migration goes forward, so it is kept as a
            // placeholder like an unknown type (never runs, saved back unchanged) rather than
            // making the whole project unreadable. Its type is known, so it goes in through
            // `insert_node` (`insert_placeholder` is for unknown types only).
            let off = find_key(src, "type_version").map_or(node_off, |o| loc.offset_of(src) + o);
            let params = crate::graph::PlaceholderParams {
                type_version: nf.type_version,
                text: ptext_src.trim().replace("\r\n", "\n"),
            };
            net.insert_node(
                nf.id,
                &nf.type_id,
                &nf.name,
                Box::new(params),
                [nf.pos.0, nf.pos.1],
            )
            .map_err(|e| {
                let off = find_key(src, "id").map_or(node_off, |o| loc.offset_of(src) + o);
                loc.at(off, Some(ctx.clone()), e.to_string())
            })?;
            warnings.push(loc.at(
                off,
                Some(ctx),
                format!(
                    "params are type_version {}, newer than this voxflow's {current}; kept as a \
                     placeholder that never runs and saves back unchanged (the nodes after it \
                     cannot run; update voxflow to run it)",
                    nf.type_version
                ),
            ));
            continue;
        }
        let migrated;
        let ptext = if nf.type_version != current {
            migrated = module.migrate(nf.type_version, ptext_src).map_err(|m| {
                let off =
                    find_key(src, "type_version").map_or(node_off, |o| loc.offset_of(src) + o);
                loc.at(off, Some(ctx.clone()), m)
            })?;
            migrated.as_str()
        } else {
            ptext_src
        };
        let same_layout =
            ptext.len() == psrc.len() && ptext.match_indices('\n').eq(psrc.match_indices('\n'));
        let params = module.parse_params(ptext).map_err(|e| {
            let docs = module.param_docs();
            let fields: Vec<_> = docs.iter().map(|d| d.name).collect();
            // Positions inside migrated text map back to the file only where the migration
            // kept its layout (a key renamed in place, padded): else point at params.
            if !same_layout {
                let expected = if fields.is_empty() {
                    String::new()
                } else {
                    format!("params with fields {}", fields.join(", "))
                };
                return loc.ron_err(psrc.trim(), &e, Some(ctx.clone()), &expected);
            }
            // The param the error is in: the last top-level key before it (nested fields
            // are not in the docs, so a nested error names the param that holds it).
            // An error at a key (an unknown or repeated field) is about that key, not the
            // param before it.
            let at = span_offset(ptext, &e.span.start);
            let at_key = {
                let t = ptext[at.min(ptext.len())..].trim_start();
                let n = t.len()
                    - t.trim_start_matches(|c: char| c.is_alphanumeric() || c == '_')
                        .len();
                n > 0 && t[n..].trim_start().starts_with(':')
            };
            let param = docs
                .iter()
                .filter_map(|d| find_key(ptext, d.name).filter(|&o| o <= at).map(|o| (o, d)))
                .max_by_key(|(o, _)| *o)
                .map(|(_, d)| d)
                .filter(|_| !at_key);
            let mut err = loc.ron_err(psrc, &e, Some(ctx.clone()), "");
            match param {
                Some(d)
                    if err.message.starts_with("expected an integer")
                        || matches!(e.code, ron::Error::IntegerOutOfBounds) =>
                {
                    // Already at the number (`48.0`), said plainly by `ron_err`.
                    err.message =
                        format!("param `{}`: {} (expected {})", d.name, err.message, d.doc);
                }
                Some(d) => {
                    // ron's position may be the blank before the value: point at the value.
                    let rest = &ptext[at.min(ptext.len())..];
                    let skip = rest.len() - rest.trim_start().len();
                    (err.line, err.col) = line_col(loc.text, loc.offset_of(psrc) + at + skip);
                    let found = found_token(rest);
                    let found = if found.is_empty() || !err.message.starts_with("Expected") {
                        String::new()
                    } else {
                        format!(", found `{found}`")
                    };
                    err.message = format!(
                        "param `{}`: {}{found} (expected {})",
                        d.name, err.message, d.doc
                    );
                }
                None if !fields.is_empty() => {
                    err.message = format!(
                        "{} (expected params with fields {})",
                        err.message,
                        fields.join(", ")
                    );
                }
                None => {}
            }
            err
        })?;
        if let Err(pe) = params.validate() {
            let off =
                find_key(ptext, &pe.field).map_or(loc.offset_of(psrc), |o| loc.offset_of(psrc) + o);
            let docs = module.param_docs();
            let hint = docs
                .iter()
                .find(|d| d.name == pe.field)
                .map_or(String::new(), |d| format!(" (expected {})", d.doc));
            return Err(loc.at(off, Some(ctx), format!("{pe}{hint}")));
        }
        net.insert_node(nf.id, &nf.type_id, &nf.name, params, [nf.pos.0, nf.pos.1])
            .map_err(|e| {
                let off = find_key(src, "id").map_or(node_off, |o| loc.offset_of(src) + o);
                loc.at(off, Some(ctx), e.to_string())
            })?;
    }
    for (i, raw) in pf.links.iter().enumerate() {
        let src = raw.get_ron();
        let link_off = loc.offset_of(src) + src.len() - src.trim_start().len();
        let ctx = format!("link #{}", i + 1);
        let lf: LinkFile = ron::from_str(src).map_err(|e| {
            loc.ron_err(
                src,
                &e,
                Some(ctx.clone()),
                "Link(from: (node_id, \"port\"), to: (node_id, \"port\"))",
            )
        })?;
        net.connect(lf.from.0, &lf.from.1, lf.to.0, &lf.to.1)
            .map_err(|e| {
                let which = match &e {
                    GraphError::NoNode(id) if *id == lf.to.0 => "to",
                    GraphError::NoPort { dir: "input", .. } | GraphError::InputTaken { .. } => "to",
                    _ => "from",
                };
                let off = find_key(src, which).map_or(link_off, |o| loc.offset_of(src) + o);
                let name = |id: u64| {
                    net.node(id)
                        .map_or(format!("{id}"), |n| format!("{id} \"{}\"", n.name))
                };
                let ctx = format!(
                    "{ctx} ({}.{} -> {}.{})",
                    name(lf.from.0),
                    lf.from.1,
                    name(lf.to.0),
                    lf.to.1
                );
                loc.at(off, Some(ctx), e.to_string())
            })?;
    }
    Ok(Loaded {
        network: net,
        warnings,
        locations,
    })
}

/// The known type an unknown `type_id` most likely misspells: a near miss is most likely a
/// typo (a few edits away, or one a longer form of the other: "slice.orthogonal").
pub fn near_type<'a>(t: &str, known: &[&'a str]) -> Option<&'a str> {
    known
        .iter()
        .map(|k| {
            let prefix = k.len().min(t.len()) >= 6 && (k.starts_with(t) || t.starts_with(k));
            (if prefix { 0 } else { strsim::levenshtein(t, k) }, *k)
        })
        .fold(None::<(usize, &str, bool)>, |best, (d, k)| match best {
            Some((b, _, _)) if d > b => best,
            Some((b, bk, _)) if d == b => Some((b, bk, true)),
            _ => Some((d, k, false)),
        })
        // A tie names no one type (review41: `surface` is as near every `surface.*`).
        .filter(|&(d, _, tie)| !tie && d <= (t.len() / 4).max(2))
        .map(|(_, k, _)| k)
}

/// Loads a project file (warnings dropped; see [`load_report`]).
pub fn load(path: &Path, registry: Arc<Registry>) -> Result<Network, ProjectError> {
    load_report(path, registry).map(|l| l.network)
}

/// Loads a project file, returning the network and the load's warnings.
pub fn load_report(path: &Path, registry: Arc<Registry>) -> Result<Loaded, ProjectError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ProjectError {
        file: file.clone(),
        line: 0,
        col: 0,
        context: None,
        message: format!("cannot read: {e}"),
    })?;
    let text = project_text(&bytes).map_err(|(line, col, message)| ProjectError {
        file: file.clone(),
        line,
        col,
        context: None,
        message,
    })?;
    // Classic Mac OS text ends its lines in CR alone. ron takes a CR for a space, so the first
    // `//` comment ran on to the end of the file and the error was "expected `(`" at 1:3; one
    // such line end in an LF file ran a comment into the next line (review41). A CR alone is
    // read as a line end, as editors show it (CRLF stays as it is).
    let lone = text
        .char_indices()
        .any(|(i, c)| c == '\r' && !text[i + 1..].starts_with('\n'));
    if lone {
        let unix = text.replace("\r\n", "\n").replace('\r', "\n");
        let mut loaded = load_str_report(&unix, &file, registry)?;
        loaded.warnings.insert(
            0,
            ProjectError {
                file,
                line: 1,
                col: 1,
                context: None,
                message: "lines ending in CR alone (classic Mac OS) are read as lines; \
                          a save writes LF"
                    .into(),
            },
        );
        return Ok(loaded);
    }
    load_str_report(text, &file, registry)
}

/// The text of a project file: UTF-8, without the byte-order mark some editors write first.
/// Err: the line and column of the first byte that is not UTF-8, and a message.
fn project_text(bytes: &[u8]) -> Result<&str, (usize, usize, String)> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        let valid = std::str::from_utf8(&bytes[..at]).unwrap_or_default();
        let (line, col) = line_col(valid, valid.len());
        let message = format!(
            "byte 0x{:02X} at byte offset {at} is not UTF-8 (a project file is UTF-8 text)",
            bytes[at]
        );
        (line, col, message)
    })
}

fn quote(s: &str) -> String {
    ron::to_string(s).unwrap_or_else(|_| format!("{s:?}"))
}

fn indent(text: &str, by: &str) -> String {
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        if i > 0 {
            out.push('\n');
            if !line.is_empty() {
                out.push_str(by);
            }
        }
        out.push_str(line);
    }
    out
}

/// The project text of a network: deterministic (nodes by id, links sorted), params in full.
pub fn to_string(net: &Network) -> String {
    let mut s = String::from("Project(\n");
    s.push_str(&format!(
        "    format_version: {FORMAT_VERSION},\n    nodes: [\n"
    ));
    for n in net.nodes() {
        let (version, params) = match n.placeholder() {
            // Written back exactly as it was read.
            Some(p) => (p.type_version, p.text.clone()),
            None => (
                net.registry()
                    .get(&n.type_id)
                    .map_or(1, |m| m.info().type_version),
                indent(&n.params.to_ron(), "            "),
            ),
        };
        s.push_str(&format!(
            "        Node(\n            id: {},\n            name: {},\n            type_id: {},\n            type_version: {},\n            pos: ({}, {}),\n            params: {},\n        ),\n",
            n.id,
            quote(&n.name),
            quote(&n.type_id),
            version,
            // Whole graph units: a dragged node's position is a layout, not a measurement.
            n.pos[0].round() + 0.0,
            n.pos[1].round() + 0.0,
            params,
        ));
    }
    s.push_str("    ],\n    links: [\n");
    for l in net.links() {
        s.push_str(&format!(
            "        Link(from: ({}, {}), to: ({}, {})),\n",
            l.from.0,
            quote(&l.from.1),
            l.to.0,
            quote(&l.to.1)
        ));
    }
    s.push_str("    ],\n)\n");
    s
}

/// Saves atomically (temporary file + rename).
pub fn save(net: &Network, path: &Path) -> std::io::Result<()> {
    crate::util::write_atomic(path, to_string(net).as_bytes())
}

#[cfg(test)]
mod tests;
