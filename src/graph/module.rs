//! What a module is: its description (type id, ports, params) and how it runs.
//!
//! Module authors implement the typed [`NodeModule`] trait (a serde params struct, `run`);
//! the registry stores them behind the object-safe [`Module`] trait through [`Typed`].

use std::any::Any;
use std::fmt::Debug;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use serde::{de::DeserializeOwned, Serialize};

use super::meta::ParamMeta;
use super::value::{Inputs, Outputs, PortSpec};
use crate::render::RenderContext;

/// A module's static description.
#[derive(Clone, Debug)]
pub struct ModuleInfo {
    /// Stable id `category.name`, stored in project files; never renamed.
    pub type_id: &'static str,
    /// Human-readable name shown in the GUI.
    pub name: &'static str,
    /// Current version of the params schema (bumped with a migration).
    pub type_version: u32,
    pub doc: &'static str,
    pub inputs: Vec<PortSpec>,
    pub outputs: Vec<PortSpec>,
    /// True for sinks (viewers, exports): evaluation is pulled from them.
    pub sink: bool,
}

/// A parameter's valid range or set, for `voxflow modules` and validation messages.
#[derive(Clone, Debug)]
pub struct ParamDoc {
    pub name: &'static str,
    pub doc: &'static str,
}

/// An out-of-range or inconsistent parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError {
    /// The offending field (first path element), used to locate it in a project file.
    pub field: String,
    pub message: String,
}

impl ParamError {
    pub fn new(field: &str, message: impl Into<String>) -> Self {
        ParamError {
            field: field.to_string(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "param `{}`: {}", self.field, self.message)
    }
}

/// Validation hook of a params struct.
pub trait ParamRules {
    /// Checks ranges and consistency. The default accepts everything.
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
    /// Human-readable ranges per field.
    fn docs() -> Vec<ParamDoc> {
        Vec::new()
    }
    /// Typed metadata of the fields (kind, range, step, unit, variants) for the editor's
    /// inspector and `voxflow modules --json`; see [`super::meta`].
    fn meta() -> Vec<ParamMeta> {
        Vec::new()
    }
}

/// Type-erased params of a node.
pub trait Params: Any + Send + Sync + Debug {
    /// RON text of the params, written in full (defaults included), struct names omitted.
    fn to_ron(&self) -> String;
    /// The params as serde JSON (the form [`ParamMeta`] paths address).
    fn to_json(&self) -> serde_json::Value;
    fn clone_box(&self) -> Box<dyn Params>;
    fn eq_dyn(&self, other: &dyn Params) -> bool;
    fn as_any(&self) -> &dyn Any;
    fn validate(&self) -> Result<(), ParamError>;
}

impl<T> Params for T
where
    T: Serialize + Clone + PartialEq + Debug + Send + Sync + ParamRules + 'static,
{
    fn to_ron(&self) -> String {
        let cfg = ron::ser::PrettyConfig::new()
            .struct_names(false)
            .indentor("    ".to_string())
            .depth_limit(1);
        // Serialising a plain params struct cannot fail (no maps with non-string keys).
        ron::ser::to_string_pretty(self, cfg)
            .map(|t| break_compound_lists(&t))
            .unwrap_or_else(|e| format!("/* {e} */ ()"))
    }
    fn to_json(&self) -> serde_json::Value {
        // Params hold finite numbers, strings, arrays and enums: always representable.
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
    fn clone_box(&self) -> Box<dyn Params> {
        Box::new(self.clone())
    }
    fn eq_dyn(&self, other: &dyn Params) -> bool {
        other.as_any().downcast_ref::<T>() == Some(self)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn validate(&self) -> Result<(), ParamError> {
        ParamRules::validate(self)
    }
}

/// Puts each element of a field's list of structs or tuples on a line of its own (a
/// colour map's control points, one per line as in a hand-written project), where the
/// pretty printer, limited to the fields' depth, had written them all on the field's line.
/// Lists of plain values (`[1, 2, 3]`) stay on one line.
fn break_compound_lists(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    for (i, line) in text.lines().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        let indent = &line[..line.len() - line.trim_start().len()];
        let mut depth = 0usize;
        let mut in_str = false;
        let mut escaped = false;
        let mut chars = line.chars().peekable();
        let mut piece = String::new();
        // The depth of the list being broken (one per line: the first list of structs).
        let mut list_depth: Option<usize> = None;
        while let Some(c) = chars.next() {
            if in_str {
                piece.push(c);
                if escaped {
                    escaped = false;
                } else if c == '\\' {
                    escaped = true;
                } else if c == '"' {
                    in_str = false;
                }
                continue;
            }
            match c {
                '"' => {
                    in_str = true;
                    piece.push(c);
                }
                '[' => {
                    depth += 1;
                    piece.push(c);
                    let next = chars.peek().copied();
                    if list_depth.is_none() && next == Some('(') {
                        list_depth = Some(depth);
                        piece.push('\n');
                        piece.push_str(indent);
                        piece.push_str("    ");
                    }
                }
                '(' => {
                    depth += 1;
                    piece.push(c);
                }
                ']' if list_depth == Some(depth) => {
                    list_depth = None;
                    depth -= 1;
                    piece.push_str(",\n");
                    piece.push_str(indent);
                    piece.push(c);
                }
                ')' | ']' => {
                    depth = depth.saturating_sub(1);
                    piece.push(c);
                }
                ',' if list_depth == Some(depth) => {
                    piece.push_str(",\n");
                    piece.push_str(indent);
                    piece.push_str("    ");
                    while chars.peek() == Some(&' ') {
                        chars.next();
                    }
                }
                _ => piece.push(c),
            }
        }
        out.push_str(&piece);
    }
    out
}

impl Clone for Box<dyn Params> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Why a node did not produce outputs.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NodeError {
    #[error("{0}")]
    Failed(String),
    #[error("cancelled")]
    Cancelled,
}

impl From<String> for NodeError {
    fn from(s: String) -> Self {
        NodeError::Failed(s)
    }
}
impl From<&str> for NodeError {
    fn from(s: &str) -> Self {
        NodeError::Failed(s.to_string())
    }
}

/// Lazily created shared GPU context: modules that never need the GPU never create it.
#[derive(Default)]
pub struct GpuProvider {
    cell: OnceLock<Result<Arc<RenderContext>, String>>,
}

impl GpuProvider {
    /// A provider that hands out an existing context (the GUI passes eframe's device).
    pub fn with_context(ctx: Arc<RenderContext>) -> Self {
        let cell = OnceLock::new();
        let _ = cell.set(Ok(ctx));
        GpuProvider { cell }
    }
    /// The shared context, creating a headless one on first use.
    pub fn get(&self) -> Result<Arc<RenderContext>, String> {
        self.cell
            .get_or_init(|| RenderContext::headless().map(Arc::new))
            .clone()
    }
    /// The context if one was created already.
    pub fn created(&self) -> Option<Arc<RenderContext>> {
        self.cell.get().and_then(|r| r.as_ref().ok().cloned())
    }
}

/// What a running node may use besides its inputs.
pub struct RunContext<'a> {
    pub gpu: &'a GpuProvider,
    /// Folder that relative input paths in params are resolved against (the project's folder).
    pub base_dir: PathBuf,
    /// Folder that relative output paths (exports) are resolved against: the run's output
    /// folder, or the project's folder when there is none.
    pub out_dir: PathBuf,
    pub cancel: &'a AtomicBool,
    /// Progress 0 – 1 reported by long kernels.
    pub progress: &'a (dyn Fn(f32) + Sync),
}

/// A key of the identity of files on disk: for each path its size, modification time (ns),
/// device and inode, or the kind of error reading its metadata (so a missing file that
/// appears changes the key). Content is not read: a rewrite that keeps size, mtime and inode
/// (or a file system with coarse timestamps rewritten within one tick) is not seen.
pub fn file_identity_key<'a>(paths: impl IntoIterator<Item = &'a std::path::Path>) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for path in paths {
        path.hash(&mut h);
        match std::fs::metadata(path) {
            Ok(m) => {
                m.len().hash(&mut h);
                m.is_dir().hash(&mut h);
                if let Ok(t) = m.modified() {
                    t.hash(&mut h);
                }
                #[cfg(unix)]
                {
                    use std::os::unix::fs::MetadataExt;
                    (m.dev(), m.ino(), m.ctime(), m.ctime_nsec()).hash(&mut h);
                }
            }
            Err(e) => format!("{:?}", e.kind()).hash(&mut h),
        }
    }
    h.finish()
}

impl RunContext<'_> {
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
    /// Resolves an output path from params against the output folder and creates the folder
    /// it will be written to.
    pub fn resolve_output(&self, p: &str) -> Result<PathBuf, String> {
        let path = std::path::Path::new(p);
        let path = if path.is_absolute() {
            path.to_path_buf()
        } else {
            self.out_dir.join(path)
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| {
                // A file where a folder must go says so (the OS says only "File exists").
                // (Followed through symlinks: a link to a file blocks as the file does.)
                let blocker = dir
                    .ancestors()
                    .find(|a| std::fs::metadata(a).is_ok_and(|m| !m.is_dir()));
                match blocker {
                    Some(f) => format!(
                        "cannot create the folder {}: {} is a file, not a folder",
                        dir.display(),
                        f.display()
                    ),
                    None => format!("cannot create {}: {e}", dir.display()),
                }
            })?;
        }
        Ok(path)
    }
    /// Resolves a path from params against the project folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let path = std::path::Path::new(p);
        if path.is_absolute() {
            path.to_path_buf()
        } else {
            self.base_dir.join(path)
        }
    }
}

/// The object-safe module interface the registry and evaluator use.
pub trait Module: Send + Sync {
    fn info(&self) -> &ModuleInfo;
    fn default_params(&self) -> Box<dyn Params>;
    /// Parses params from RON text (struct names optional, missing fields take defaults,
    /// unknown fields are errors).
    fn parse_params(&self, text: &str) -> Result<Box<dyn Params>, ron::error::SpannedError>;
    fn param_docs(&self) -> Vec<ParamDoc>;
    fn param_meta(&self) -> Vec<ParamMeta>;
    /// Parses params from their JSON form (see [`Params::to_json`]); missing fields take
    /// defaults. Does not validate.
    fn params_from_json(&self, value: serde_json::Value) -> Result<Box<dyn Params>, String>;
    /// Rewrites params saved by an older `type_version` into the current schema.
    fn migrate(&self, from_version: u32, text: &str) -> Result<String, String>;
    /// Identity of what the node reads from outside the network (a file's size, modification
    /// time and inode), or `None` when it reads nothing. The evaluator folds it into the
    /// node's cache key, so a changed file re-runs the node (and its downstream) while an
    /// unchanged one stays a cache hit. Must be cheap (metadata, not content): it is asked
    /// on every evaluation. `base_dir` resolves relative paths as [`RunContext::resolve`].
    fn external_key(&self, params: &dyn Params, base_dir: &std::path::Path) -> Option<u64>;
    fn run(
        &self,
        params: &dyn Params,
        inputs: &Inputs,
        ctx: &RunContext,
    ) -> Result<Outputs, NodeError>;
}

/// Runs one module on `inputs` outside any network, with a context of no GPU device made
/// yet, paths relative to the current folder and no cancel or progress: for the modules'
/// own unit tests.
#[cfg(test)]
pub fn run_alone<M: NodeModule>(p: &M::Params, inputs: &Inputs) -> Result<Outputs, NodeError> {
    let gpu = GpuProvider::default();
    let cancel = AtomicBool::new(false);
    let ctx = RunContext {
        gpu: &gpu,
        base_dir: ".".into(),
        out_dir: ".".into(),
        cancel: &cancel,
        progress: &|_| {},
    };
    M::run(p, inputs, &ctx)
}

/// The typed interface module authors implement.
pub trait NodeModule: Send + Sync + 'static {
    type Params: Serialize
        + DeserializeOwned
        + Default
        + Clone
        + PartialEq
        + Debug
        + Send
        + Sync
        + ParamRules
        + 'static;
    fn info() -> ModuleInfo;
    fn run(p: &Self::Params, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError>;
    /// See [`Module::external_key`]; the default reads nothing from outside.
    fn external_key(_params: &Self::Params, _base_dir: &std::path::Path) -> Option<u64> {
        None
    }
    /// Per-module version converter (Inviwo style). The default knows only the current
    /// version.
    fn migrate(from_version: u32, text: &str) -> Result<String, String> {
        let current = Self::info().type_version;
        if from_version == current {
            Ok(text.to_string())
        } else if from_version > current {
            Err(format!(
                "params are type_version {from_version}, newer than this voxflow's {current}"
            ))
        } else {
            Err(format!(
                "no migration from type_version {from_version} to {current}"
            ))
        }
    }
}

/// Adapter from a [`NodeModule`] to the object-safe [`Module`].
pub struct Typed<M: NodeModule> {
    info: ModuleInfo,
    _m: std::marker::PhantomData<fn() -> M>,
}

impl<M: NodeModule> Default for Typed<M> {
    fn default() -> Self {
        Typed {
            info: M::info(),
            _m: std::marker::PhantomData,
        }
    }
}

impl<M: NodeModule> Module for Typed<M> {
    fn info(&self) -> &ModuleInfo {
        &self.info
    }
    fn default_params(&self) -> Box<dyn Params> {
        Box::new(M::Params::default())
    }
    fn parse_params(&self, text: &str) -> Result<Box<dyn Params>, ron::error::SpannedError> {
        let p: M::Params = ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .from_str(text)?;
        Ok(Box::new(p))
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        <M::Params as ParamRules>::docs()
    }
    fn param_meta(&self) -> Vec<ParamMeta> {
        <M::Params as ParamRules>::meta()
    }
    fn params_from_json(&self, value: serde_json::Value) -> Result<Box<dyn Params>, String> {
        let p: M::Params = serde_json::from_value(value).map_err(|e| e.to_string())?;
        Ok(Box::new(p))
    }
    fn migrate(&self, from_version: u32, text: &str) -> Result<String, String> {
        M::migrate(from_version, text)
    }
    fn external_key(&self, params: &dyn Params, base_dir: &std::path::Path) -> Option<u64> {
        let p = params.as_any().downcast_ref::<M::Params>()?;
        M::external_key(p, base_dir)
    }
    fn run(
        &self,
        params: &dyn Params,
        inputs: &Inputs,
        ctx: &RunContext,
    ) -> Result<Outputs, NodeError> {
        let p = params.as_any().downcast_ref::<M::Params>().ok_or_else(|| {
            NodeError::Failed(format!(
                "internal: params of the wrong type for {}",
                self.info.type_id
            ))
        })?;
        M::run(p, inputs, ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::break_compound_lists;

    #[test]
    fn lists_of_structs_get_a_line_per_element_and_plain_lists_stay() {
        let text = "(\n    points: [(x: 0.0, rgb: (0.1, 0.2, 0.3)), (x: 1.0, rgb: (1.0, 1.0, 1.0))],\n    size: [1, 2, 3],\n    name: \"a [(b), c]\",\n)";
        let got = break_compound_lists(text);
        let want = "(\n    points: [\n        (x: 0.0, rgb: (0.1, 0.2, 0.3)),\n        (x: 1.0, rgb: (1.0, 1.0, 1.0)),\n    ],\n    size: [1, 2, 3],\n    name: \"a [(b), c]\",\n)";
        assert_eq!(got, want);
        // An empty list and a one-element list read back the same.
        assert_eq!(break_compound_lists("(\n    p: [],\n)"), "(\n    p: [],\n)");
        let one = break_compound_lists("(\n    p: [(x: 1)],\n)");
        assert_eq!(one, "(\n    p: [\n        (x: 1),\n    ],\n)");
    }
}
