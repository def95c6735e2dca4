//! The command line: `voxflow run | check | modules`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Parser, Subcommand};
use serde::Serialize;

use crate::graph::{Evaluator, Network, NodeStatus, Registry, Value};
use crate::project::NodeLocations;
use crate::render::CameraParams;

#[derive(Parser, Debug)]
#[command(
    name = "voxflow",
    version,
    about = "Modular dataflow for 3D scalar fields: readers, filters, slices, height fields, isosurfaces"
)]
pub struct Cli {
    /// Without a command, the node editor opens (the last project, or the quickstart).
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Open a project in the node editor (a window; needs a display).
    Open { project: PathBuf },
    /// Execute a project headless: one PNG per viewer plus report.json.
    Run {
        project: PathBuf,
        /// Output folder (default: out/<project name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render N frames orbiting the scene (viewer-NNN.png); upstream nodes run once.
        #[arg(long)]
        orbit: Option<u32>,
        /// Override a param: NODE.PARAM=VALUE (NODE: name or id; VALUE: RON; nested fields
        /// with dots, e.g. --set view.camera.azimuth=45). Repeatable.
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
    },
    /// Validate a project without rendering.
    Check {
        project: PathBuf,
        /// Override a param as `run --set` does, and validate the result.
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
        /// The output folder a run would be given (default: out/<project name>): where exports
        /// would meet each other, the report or the project's own input files.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print what a reader sees in a volume file (format, dims, type, spacing, origin, range).
    Info {
        file: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Measure run time against error: writes CSV (and a PNG plot where there is one).
    Bench {
        #[arg(value_enum)]
        family: BenchFamily,
        /// A shorter run (under a minute here).
        #[arg(long)]
        quick: bool,
        /// Output folder (default: out/bench-<family>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// List every module type with its ports and params.
    Modules {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Benchmark families of `voxflow bench`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchFamily {
    /// The `filter.*` kernels (median ms, Mvoxels/s).
    Filters,
    /// Marching cubes and tetrahedra: time against distance to the true surface.
    Isosurface,
    /// Volume rendering (raycaster methods, texture slicing): frame time against RMSE vs the
    /// f64 reference.
    Volume,
    /// Readers: load throughput (MB/s of the file, Mvoxels/s) beside a page-cache read.
    Io,
    /// Mesh tools after extraction (smooth, simplify): time against distance to the true
    /// surface and to the input mesh.
    Mesh,
}

/// Per-node line of `report.json`.
#[derive(Serialize)]
pub struct NodeReport {
    pub id: u64,
    pub name: String,
    pub type_id: String,
    /// `ok`, `failed`, `blocked` or `not needed`; why, in `error`.
    pub status: String,
    /// Why the node failed or was blocked (a viewer's PNG that could not be written too).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub runs: u64,
    pub cache_hits: u64,
    pub ms: f64,
    /// What the node measured (counts, errors), when it reported anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Map<String, serde_json::Value>>,
    /// What the node's last run told the user (e.g. absent OME-Zarr chunks).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// `report.json`.
#[derive(Serialize)]
pub struct RunReport {
    pub project: String,
    /// `running` while the run is under way (written before the first node runs, so that a
    /// run killed halfway never leaves an earlier run's report beside the files it did
    /// rewrite), then `ok`, `failed` (a node or a sink failed) or `stopped` (stopped before
    /// any node ran; `error` says why).
    pub status: String,
    pub adapter: Option<String>,
    pub frames: u32,
    pub images: Vec<String>,
    /// Every file this run wrote, the images and the exports' files (relative to the output
    /// folder when inside it), `report.json` aside. Files of an earlier run that this one did
    /// not rewrite stay in the folder and are not listed.
    pub files: Vec<String>,
    pub nodes: Vec<NodeReport>,
    pub gpu: Option<crate::render::GpuCounts>,
    /// Milliseconds spent creating the GPU device before the first node ran (not in any
    /// node's `ms`); absent when no viewer asked for one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_init_ms: Option<f64>,
    pub total_ms: f64,
    /// Why the run stopped before any node ran (the project did not load, nothing to run,
    /// two sinks writing one file), or that it has not finished (`status` `running`);
    /// absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl RunReport {
    /// The report of a run that stopped before any node ran.
    fn stopped(project: &Path, error: &str) -> Self {
        RunReport {
            project: project.display().to_string(),
            status: "stopped".into(),
            adapter: None,
            frames: 0,
            images: Vec::new(),
            files: Vec::new(),
            nodes: Vec::new(),
            gpu: None,
            gpu_init_ms: None,
            total_ms: 0.0,
            error: Some(error.to_string()),
        }
    }
    /// The report a run writes before its first node runs, replaced by the final one; what
    /// a killed run (Ctrl-C, a batch job's time limit, out of memory) leaves.
    fn running(project: &Path) -> Self {
        RunReport {
            status: "running".into(),
            ..Self::stopped(
                project,
                "the run has not finished (it is under way, or it was killed): files in this \
                 folder may be an earlier run's",
            )
        }
    }
    /// Writes `DIR/report.json` atomically.
    fn write(&self, out: &Path) -> Result<(), String> {
        let json = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        let path = out.join("report.json");
        crate::util::write_atomic(&path, json.as_bytes()).map_err(|e| {
            // An earlier run's report must not stand for this one (an `ok` on a full disk
            // would vouch for files this run never wrote); removing it needs no space.
            // (Not one the user protected: a read-only file, or a link, is left as it is.)
            let plain = std::fs::symlink_metadata(&path)
                .is_ok_and(|m| m.is_file() && !m.permissions().readonly());
            let gone = match plain && std::fs::remove_file(&path).is_ok() {
                true => "; the earlier report.json there was removed",
                false => "",
            };
            format!("cannot write {}: {e}{gone}", path.display())
        })
    }
}

/// The file name of a viewer's image: its name with path separators, the characters Windows
/// refuses and control characters as `_`, no leading dot (a viewer's name is a label, never
/// a path out of `--out`); `viewer-ID` when nothing is left.
pub fn image_stem(name: &str, id: u64) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_control() || matches!(c, '/' | '\\' | ':' | '*' | '?' | '"' | '<' | '>' | '|') {
                '_'
            } else {
                c
            }
        })
        .collect();
    let s = s.trim().trim_start_matches('.').trim();
    // File systems take 255 bytes a name: room for `-NNN.png` and a temp file's prefix.
    let mut end = s.len().min(200);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    let s = s[..end].trim_end();
    if s.is_empty() {
        format!("viewer-{id}")
    } else {
        s.to_string()
    }
}

/// A path with `.` and `..` resolved lexically (for comparing where outputs go).
fn lexical(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            c => out.push(c),
        }
    }
    out
}

/// Every file a run into `out` writes, with the sink that writes it: each viewer's PNG (each
/// frame's with `orbit`), each export's `path` (relative ones in `out`), and `report.json`
/// (node `None`).
fn planned_outputs(net: &Network, out: &Path, orbit: Option<u32>) -> Vec<(Option<u64>, PathBuf)> {
    planned_files(net, out, orbit)
        .into_iter()
        .map(|(id, p)| (id, lexical(&p)))
        .collect()
}

/// [`planned_outputs`] as the OS will resolve them (`..` after a symbolic link leads out of
/// the link's target, not back up the path's text).
fn planned_files(net: &Network, out: &Path, orbit: Option<u32>) -> Vec<(Option<u64>, PathBuf)> {
    // Absolute, so that an export's absolute path meets the viewers' images in `out`.
    let out = &std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let mut files = vec![(None, out.join("report.json"))];
    for id in net.sinks() {
        let Some(n) = net.node(id) else { continue };
        if n.params_as::<crate::modules::view::viewer::ViewerParams>()
            .is_some()
        {
            let stem = image_stem(&n.name, id);
            match orbit {
                Some(frames) => files.extend(
                    (0..frames.max(1)).map(|f| (Some(id), out.join(format!("{stem}-{f:03}.png")))),
                ),
                None => files.push((Some(id), out.join(format!("{stem}.png")))),
            }
        } else if let Some(p) = n.params.to_json().get("path").and_then(|p| p.as_str()) {
            if !p.trim().is_empty() {
                files.push((Some(id), out.join(p)));
            }
        }
    }
    files
}

/// The error reading a volume would give, as far as it is known without decoding any
/// samples: a file of unknown type, a `.raw` without its layout; for the formats whose header
/// says where the samples are (NRRD, NIfTI, MetaImage, raw, VTK, AmiraMesh) a header that does
/// not read, a geometry no field can take, sizes the file's data cannot hold, a gzip payload
/// cut short; a DICOM folder with no DICOM file. `check` then fails where `run` would. What
/// only decoding tells (TIFF pages, DICOM slices, OME-Zarr chunks) is left to `run`.
fn header_error(p: &crate::modules::io::node::LoadParams, path: &Path) -> Option<String> {
    use crate::modules::io::formats::{check_header, pick, Format};
    let opts = p.options();
    match pick(path, &opts) {
        // The formats whose header says where the samples are and how many: read, set
        // against the file's size, the samples left undecoded.
        Ok(
            Format::Nrrd
            | Format::Nifti
            | Format::Nifti2
            | Format::MetaImage
            | Format::Raw
            | Format::VtkLegacy
            | Format::Vti
            | Format::Amira,
        ) => check_header(path, &opts).err().map(|e| e.to_string()),
        // A folder taken for a DICOM series: that some file in it is one.
        Ok(Format::Dicom) if path.is_dir() => crate::modules::io::dicom::check_folder(path)
            .err()
            .map(|e| e.to_string()),
        // TIFF, DICOM files, slice folders and OME-Zarr: their readers decode as they read.
        Ok(_) => None,
        // Known from the name and the first bytes: unknown type, `.raw` without params.
        Err(e) => Some(e.to_string()),
    }
}

/// Two sinks (or a sink and the report) that would write the same file, and sinks that would
/// write over a file that an `io.load` of the network reads (`base`: the project's folder):
/// one message each, `(the node to locate it at, message)`.
/// A node as messages name it: `node 3 "axial" (slice.ortho)`.
fn node_label(net: &Network, id: u64) -> String {
    match net.node(id) {
        Some(n) => format!("node {} \"{}\" ({})", n.id, n.name, n.type_id),
        None => format!("node {id}"),
    }
}

fn output_collisions(
    net: &Network,
    base: &Path,
    out: &Path,
    orbit: Option<u32>,
) -> Vec<(u64, String)> {
    let mut found = collisions(net, planned_outputs(net, out, orbit));
    found.extend(input_overwrites(net, base, out, orbit));
    found
}

/// Exports (not viewers, not the report) that would write one file in a run into `out`: the
/// editor's File › Run exports writes only those.
pub fn export_collisions(net: &Network, out: &Path) -> Vec<(u64, String)> {
    let viewer = |id: u64| net.node(id).is_some_and(|n| n.type_id == "view.viewer");
    let files = planned_outputs(net, out, None)
        .into_iter()
        .filter(|(id, _)| id.is_some_and(|i| !viewer(i)))
        .collect();
    collisions(net, files)
}

/// Files planned by more than one writer (`None`: the run's report), one message each.
fn collisions(net: &Network, files: Vec<(Option<u64>, PathBuf)>) -> Vec<(u64, String)> {
    let what = |id: Option<u64>| id.map_or("the run's report".to_string(), |i| node_label(net, i));
    let mut seen: std::collections::BTreeMap<PathBuf, Option<u64>> = Default::default();
    let mut found = Vec::new();
    for (id, path) in files {
        match seen.get(&path) {
            Some(&first) if first != id => {
                let name = path
                    .file_name()
                    .map_or(String::new(), |f| f.to_string_lossy().into());
                let is_viewer = |i: Option<u64>| {
                    i.and_then(|i| net.node(i))
                        .is_some_and(|n| n.type_id == "view.viewer")
                };
                // The way out that applies: a viewer's image is named after the viewer.
                let hint = if first.is_none() {
                    "change the export's path: report.json is the run's own"
                } else if is_viewer(first) || is_viewer(id) {
                    "rename the viewer or change the export's path"
                } else {
                    "change one of the exports' paths"
                };
                found.push((
                    id.unwrap_or_default(),
                    format!(
                        "writes `{name}`, as {} does: one would overwrite the other ({hint})",
                        what(first)
                    ),
                ));
            }
            Some(_) => {}
            None => {
                seen.insert(path, id);
            }
        }
    }
    found
}

/// Sinks that would write over a file an `io.load` of the network reads (`base`: the
/// project's folder), or into a folder one reads whole, in a run into `out`: one message
/// each, `(the sink, message)`. (The editor's File › Run exports asks it too.)
pub fn input_overwrites(
    net: &Network,
    base: &Path,
    out: &Path,
    orbit: Option<u32>,
) -> Vec<(u64, String)> {
    let what = |id: u64| node_label(net, id);
    let mut found = Vec::new();
    // A smoothed scan saved under the scan's own name (with `--out` its folder) would replace
    // the scan for good; a file written into a folder that a reader takes whole (DICOM, PNG
    // slices) would join its input.
    let inputs: Vec<(u64, PathBuf)> = net
        .nodes()
        .filter_map(|n| Some((n.id, n.params_as::<crate::modules::io::node::LoadParams>()?)))
        .filter(|(_, p)| !p.path.trim().is_empty())
        .flat_map(|(id, p)| {
            let path = base.join(&p.path);
            read_files(p, &path).into_iter().map(move |f| (id, f))
        })
        .collect();
    for (id, path) in planned_files(net, out, orbit) {
        let Some(id) = id else { continue };
        let name = path
            .file_name()
            .map_or(String::new(), |f| f.to_string_lossy().into());
        let folder = path.parent().unwrap_or(Path::new("."));
        if let Some((load, _)) = inputs.iter().find(|(_, f)| same_file(f, &path)) {
            found.push((
                id,
                format!(
                    "writes `{name}`, which {} reads: the run would replace its own input \
                     (change the export's path or `--out`)",
                    what(*load)
                ),
            ));
        } else if let Some((load, _)) = inputs
            .iter()
            .find(|(_, f)| f.is_dir() && same_file(f, folder))
        {
            found.push((
                id,
                format!(
                    "writes `{name}` into the folder that {} reads whole: the file would join \
                     its input (change the export's path or `--out`)",
                    what(*load)
                ),
            ));
        }
    }
    found
}

/// The files (or the folder) a reader of `path` reads that a sink could name: the file, the
/// data file its header names (NIfTI's `.img`, a detached NRRD's `data file`, MetaImage's
/// `ElementDataFile`), and for a `.hdr` / `.img` the other half under every spelling the
/// NIfTI reader looks for.
fn read_files(p: &crate::modules::io::node::LoadParams, path: &Path) -> Vec<PathBuf> {
    use crate::modules::io::formats::{parse, pick, Format};
    let mut files = vec![path.to_path_buf()];
    let name = path
        .file_name()
        .map_or(String::new(), |f| f.to_string_lossy().into_owned());
    let lower = name.to_lowercase();
    for (from, others) in [
        (".hdr.gz", &[".img", ".img.gz", ".IMG"][..]),
        (".hdr", &[".img", ".img.gz", ".IMG"][..]),
        (".img.gz", &[".hdr", ".HDR", ".hdr.gz"][..]),
        (".img", &[".hdr", ".HDR", ".hdr.gz"][..]),
    ] {
        if let Some(stem) = lower
            .ends_with(from)
            .then(|| name.get(..name.len().checked_sub(from.len())?))
            .flatten()
        {
            files.extend(
                others
                    .iter()
                    .map(|e| path.with_file_name(format!("{stem}{e}"))),
            );
            break;
        }
    }
    // The header formats whose payload lies in another file (read without decoding it).
    let opts = p.options();
    if path.is_file()
        && matches!(
            pick(path, &opts),
            Ok(Format::Nrrd | Format::Nifti | Format::Nifti2 | Format::MetaImage)
        )
    {
        if let Ok(parsed) = parse(path, &opts) {
            files.push(parsed.payload.file);
        }
    }
    files
}

/// Whether two paths name one existing file (the same inode: links and `..` included).
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// Placeholders of a type this build does not know that no node reads from: they may be a
/// viewer or an export of a newer voxflow, whose output a run would silently lack. (A known
/// type's placeholder, params of a newer type_version, is a sink or not as its module says,
/// and a sink fails the run as any failed sink does.)
fn unknown_ends(net: &Network) -> Vec<u64> {
    net.nodes()
        .filter(|n| n.placeholder().is_some() && net.registry().get(&n.type_id).is_none())
        .filter(|n| !net.links().any(|l| l.from.0 == n.id))
        .map(|n| n.id)
        .collect()
}

fn status_text(s: &NodeStatus) -> String {
    match s {
        NodeStatus::Ready => "ok".into(),
        NodeStatus::Failed(e) => format!("failed: {e}"),
        NodeStatus::Blocked(e) => format!("blocked: {e}"),
        NodeStatus::NotNeeded => "not needed".into(),
    }
}

/// Runs the CLI; returns the process exit code.
pub fn main_with(cli: Cli) -> i32 {
    let Some(command) = cli.command else {
        return editor(None);
    };
    match command {
        Command::Open { project } => editor(Some(project)),
        Command::Run {
            project,
            out,
            orbit,
            set,
        } => run_cmd(&project, out, orbit, &set),
        Command::Check { project, set, out } => check_cmd(&project, &set, out),
        Command::Modules { json } => modules_cmd(json),
        Command::Info { file, json } => info_cmd(&file, json),
        Command::Bench { family, quick, out } => bench_cmd(family, quick, out),
    }
}

#[cfg(feature = "gui")]
fn editor(project: Option<PathBuf>) -> i32 {
    crate::gui::run(project)
}

#[cfg(not(feature = "gui"))]
fn editor(_project: Option<PathBuf>) -> i32 {
    eprintln!(
        "voxflow: this build has no editor (built without the `gui` feature).\n\
         Run a project headless: voxflow run PROJECT.ron (see voxflow --help)"
    );
    2
}

/// Loads a project, printing its warnings (unknown module types kept as placeholders) and,
/// on failure, the error; Err: the exit code and the error.
fn load(project: &Path, set: &[String]) -> Result<(Network, NodeLocations), (i32, String)> {
    let registry = Arc::new(Registry::builtin());
    let loaded = crate::project::load_report(project, registry).map_err(|e| {
        eprintln!("error: {e}");
        (2, e.to_string())
    })?;
    for w in &loaded.warnings {
        eprintln!("warning: {w}");
    }
    let mut net = loaded.network;
    let mut locations = loaded.locations;
    let before: Vec<(u64, serde_json::Value)> =
        net.nodes().map(|n| (n.id, n.params.to_json())).collect();
    for line in crate::project::set::apply_sets(&mut net, set).map_err(|e| {
        let e = format!("{}: {e}", project.display());
        eprintln!("error: {e}");
        (2, e)
    })? {
        eprintln!("set: {line}");
    }
    // Which params now hold a value from the command line, for the messages about them.
    for (id, old) in before {
        let Some(new) = net.node(id).map(|n| n.params.to_json()) else {
            continue;
        };
        if let (Some(a), Some(b)) = (old.as_object(), new.as_object()) {
            for (k, v) in b {
                if a.get(k) != Some(v) {
                    locations.mark_set(id, k);
                }
            }
        }
    }
    Ok((net, locations))
}

/// What `check` can tell without running, each as `FILE:LINE:COL: node …: message`: no
/// sink at all; every input a sink needs that has no link (a required port); every `io.load`
/// a sink needs whose path is empty or does not exist; a node of unknown type that a sink
/// needs, or that no node reads from (a viewer or an export of a newer voxflow); two sinks
/// that would write one file, or a sink that would write over an input, in a run into
/// `run_out`.
fn unrunnable(net: &Network, project: &Path, at: &NodeLocations, run_out: &Path) -> Vec<String> {
    let base = project.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    let sinks = net.sinks();
    if sinks.is_empty() && unknown_ends(net).is_empty() {
        out.push(format!(
            "{}: the project has no viewer or export node: a run has nothing to do",
            project.display()
        ));
    }
    for id in unknown_ends(net) {
        let Some(n) = net.node(id) else { continue };
        out.push(format!(
            "{}: node {id} \"{}\" ({}): {}",
            at.at(id, Some("type_id")),
            n.name,
            n.type_id,
            UNKNOWN_END
        ));
    }
    for id in net.schedule(&sinks) {
        let Some(n) = net.node(id) else { continue };
        let what = format!("node {id} \"{}\" ({})", n.name, n.type_id);
        if let Some(p) = n.placeholder() {
            // Located where the reason is: the type, or the newer type_version.
            let (key, why) = match net.registry().get(&n.type_id) {
                Some(m) => (
                    "type_version",
                    crate::graph::newer_version_message(p.type_version, m.info().type_version),
                ),
                None => (
                    "type_id",
                    "unknown module type (saved by a newer voxflow?)".to_string(),
                ),
            };
            out.push(format!(
                "{}: {what}: {why}: it never runs, so the nodes after it cannot",
                at.at(id, Some(key))
            ));
            continue;
        }
        let Some(m) = net.registry().get(&n.type_id) else {
            continue;
        };
        for port in m.info().inputs.iter().filter(|p| !p.optional) {
            if net.links_into(id, port.name).next().is_none() {
                out.push(format!(
                    "{}: {what}: input `{}` ({}) is not connected, and it is required",
                    at.at(id, None),
                    port.name,
                    port.ty.name()
                ));
            }
        }
        if let Some(p) = n.params_as::<crate::modules::color::colormap::ColormapParams>() {
            use crate::modules::color::colormap::RangeMode;
            if p.range == RangeMode::FromData && net.links_into(id, "field").next().is_none() {
                out.push(format!(
                    "{}: {what}: range is FromData but no field is connected to `field` \
                     (connect one or use Fixed(min, max))",
                    at.at(id, Some("range"))
                ));
            }
        }
        if let Some(p) = n.params_as::<crate::modules::io::node::LoadParams>() {
            let path = base.join(&p.path);
            let set = at.set_note(id, "path");
            if p.path.trim().is_empty() {
                out.push(format!(
                    "{}: {what}: no file chosen (`path` is empty{set})",
                    at.at(id, Some("path"))
                ));
            } else if !path.exists() {
                let relative = if Path::new(&p.path).is_absolute() {
                    ""
                } else {
                    ", relative to the project's folder"
                };
                out.push(format!(
                    "{}: {what}: `{}` does not exist ({}{relative}){set}",
                    at.at(id, Some("path")),
                    p.path,
                    path.display()
                ));
            } else if let Some(e) = header_error(p, &path) {
                out.push(format!("{}: {what}: {e}{set}", at.at(id, Some("path"))));
            }
        }
    }
    for (id, m) in output_collisions(net, base, run_out, None) {
        let n = net.node(id);
        out.push(format!(
            "{}: node {id} \"{}\" ({}): {m}",
            at.at(id, Some("path")),
            n.map_or("", |n| n.name.as_str()),
            n.map_or("", |n| n.type_id.as_str())
        ));
    }
    out
}

/// Why a node of unknown type that no node reads from fails a run.
const UNKNOWN_END: &str = "unknown module type (saved by a newer voxflow?) and no node reads \
     from it: it may be a viewer or an export whose output this build cannot write";

fn check_cmd(project: &Path, set: &[String], out: Option<PathBuf>) -> i32 {
    let out = out.unwrap_or_else(|| default_out(project));
    match load(project, set) {
        Ok((net, at)) => {
            let problems = unrunnable(&net, project, &at, &out);
            for p in &problems {
                eprintln!("error: {p}");
            }
            if !problems.is_empty() {
                return 1;
            }
            let sinks = net.sinks();
            let placeholders = net.nodes().filter(|n| n.placeholder().is_some()).count();
            let note = if placeholders > 0 {
                format!(", {placeholders} placeholders of unknown type or newer type_version")
            } else {
                String::new()
            };
            println!(
                "{}: ok ({} nodes, {} links, {} sinks{note})",
                project.display(),
                net.nodes().count(),
                net.links().count(),
                sinks.len()
            );
            0
        }
        Err((code, _)) => code,
    }
}

/// Evaluates a loaded project into `out`, returning the report (used by tests too).
pub fn run_project(
    net: &mut Network,
    project: &Path,
    out: &Path,
    orbit: Option<u32>,
    eval: &mut Evaluator,
) -> Result<RunReport, String> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    eval.base_dir = project
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    eval.out_dir = Some(out.to_path_buf());
    let sinks = net.sinks();
    let unknown = unknown_ends(net);
    // What stops a run before any node runs still replaces the folder's report.json (a
    // batch job reads why), and nothing else in it is touched.
    let stop = if sinks.is_empty() && unknown.is_empty() {
        Some("the project has no viewer or export node: nothing to run".to_string())
    } else {
        let clashes: Vec<String> = output_collisions(net, &eval.base_dir, out, orbit)
            .into_iter()
            .map(|(id, m)| {
                let n = net.node(id);
                format!(
                    "node {id} \"{}\" ({}) {m}",
                    n.map_or("", |n| n.name.as_str()),
                    n.map_or("", |n| n.type_id.as_str())
                )
            })
            .collect();
        (!clashes.is_empty()).then(|| clashes.join("\n"))
    };
    if let Some(e) = stop {
        RunReport::stopped(project, &e).write(out)?;
        return Err(e);
    }
    // From here on files are replaced one by one: until the final report, the folder's says
    // the run is under way (an earlier run's "ok" would vouch for a mix of two runs).
    RunReport::running(project).write(out)?;
    let frames = orbit.unwrap_or(1).max(1);
    let viewers: Vec<(u64, String, CameraParams)> = sinks
        .iter()
        .filter_map(|&id| {
            let n = net.node(id)?;
            let p = n.params_as::<crate::modules::view::viewer::ViewerParams>()?;
            Some((id, image_stem(&n.name, id), p.camera.clone()))
        })
        .collect();
    // The device is made before the first node runs, so that no node's `ms` holds it (a
    // failure to make one is the viewers' to report).
    let gpu_init_ms = (!viewers.is_empty() && eval.gpu.created().is_none()).then(|| {
        let t = std::time::Instant::now();
        let _ = eval.gpu.get();
        t.elapsed().as_secs_f64() * 1e3
    });
    let mut images = Vec::new();
    // One message per failed sink (a sink that fails in one frame fails in every frame).
    let mut failures: std::collections::BTreeMap<u64, String> = unknown
        .iter()
        .map(|&id| (id, format!("{}: {UNKNOWN_END}", node_label(net, id))))
        .collect();
    let mut rendered = 0;
    for f in 0..frames {
        if orbit.is_some() {
            for (id, _, cam) in &viewers {
                let cam = cam.orbited(360.0 * f as f64 / frames as f64);
                net.edit_params::<crate::modules::view::viewer::ViewerParams>(*id, |p| {
                    p.camera = cam
                })
                .map_err(|e| e.to_string())?;
            }
        }
        let mut any = false;
        for (sink, status) in eval.evaluate(net, &sinks) {
            let name = net.node(sink).map_or(String::new(), |n| n.name.clone());
            match status {
                NodeStatus::Ready => {
                    any = true;
                    if let Some(Value::Image(img)) = eval.output(sink, "image") {
                        let stem = image_stem(&name, sink);
                        let file = if orbit.is_some() {
                            format!("{stem}-{f:03}.png")
                        } else {
                            format!("{stem}.png")
                        };
                        let path = out.join(&file);
                        match img.save_png(&path) {
                            Ok(()) => images.push(file),
                            Err(e) => {
                                failures.entry(sink).or_insert_with(|| {
                                    format!(
                                        "node {sink} \"{name}\": cannot write {}: {e}",
                                        path.display()
                                    )
                                });
                            }
                        }
                    }
                }
                other => {
                    failures.entry(sink).or_insert_with(|| {
                        format!("node {sink} \"{name}\": {}", status_text(&other))
                    });
                }
            }
        }
        rendered += 1;
        // Frames go on while any sink still gives output (an export failing does not stop
        // the viewers' orbit); with none left there is nothing to render.
        if !any {
            break;
        }
    }
    // Restore the saved cameras.
    if orbit.is_some() {
        for (id, _, cam) in &viewers {
            let cam = cam.clone();
            let _ = net
                .edit_params::<crate::modules::view::viewer::ViewerParams>(*id, |p| p.camera = cam);
        }
    }
    let nodes = net
        .nodes()
        .map(|n| {
            let s = eval.node_stats(n.id);
            let (status, error) = if unknown.contains(&n.id) {
                ("failed", Some(UNKNOWN_END.to_string()))
            } else {
                match eval.status(n.id) {
                    // Ran, but its image was not written.
                    NodeStatus::Ready => match failures.get(&n.id) {
                        Some(f) => {
                            let own = format!("node {} \"{}\": ", n.id, n.name);
                            (
                                "failed",
                                Some(f.strip_prefix(&own).unwrap_or(f).to_string()),
                            )
                        }
                        None => ("ok", None),
                    },
                    NodeStatus::Failed(e) => ("failed", Some(e)),
                    NodeStatus::Blocked(e) => ("blocked", Some(e)),
                    NodeStatus::NotNeeded => ("not needed", None),
                }
            };
            NodeReport {
                id: n.id,
                name: n.name.clone(),
                type_id: n.type_id.clone(),
                status: status.to_string(),
                error,
                runs: s.runs,
                cache_hits: s.cache_hits,
                ms: (s.ms * 1000.0).round() / 1000.0,
                info: eval.info(n.id).cloned(),
                notes: eval.notes(n.id).to_vec(),
            }
        })
        .collect();
    // The files written: the images, then each export that ran (its file is written when
    // it is ready; a failed one wrote nothing).
    let abs_out = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let abs_out = lexical(&abs_out);
    let mut files = images.clone();
    for (id, path) in planned_outputs(net, out, orbit) {
        let Some(id) = id else { continue };
        let viewer = net.node(id).is_some_and(|n| {
            n.params_as::<crate::modules::view::viewer::ViewerParams>()
                .is_some()
        });
        if viewer || failures.contains_key(&id) || eval.status(id) != NodeStatus::Ready {
            continue;
        }
        let shown = path.strip_prefix(&abs_out).unwrap_or(&path);
        files.push(shown.to_string_lossy().into_owned());
    }
    // What failed, for stderr and the report: the nodes that failed come first (the
    // cause); then the sinks they kept from running. A viewer drawn without a failed input
    // (its note says so) leaves the run failed too.
    let failed_lines: Vec<String> = {
        let mut lines: Vec<String> = net
            .nodes()
            .filter_map(|n| match eval.status(n.id) {
                NodeStatus::Failed(e) if !sinks.contains(&n.id) => {
                    // A file that is not there: how to point this run elsewhere.
                    let hint = if n.type_id == "io.load" && e.contains(": no such file (") {
                        let simple = !n.name.is_empty()
                            && n.name
                                .chars()
                                .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
                            && net.nodes().filter(|m| m.name == n.name).count() == 1
                            && n.name.parse::<u64>().is_err();
                        let who = if simple {
                            n.name.clone()
                        } else {
                            n.id.to_string()
                        };
                        format!("; `--set {who}.path=FILE` points a run elsewhere")
                    } else {
                        String::new()
                    };
                    Some(format!(
                        "node {} \"{}\" ({}) failed: {e}{hint}",
                        n.id, n.name, n.type_id
                    ))
                }
                _ => None,
            })
            .collect();
        lines.extend(failures.values().cloned());
        lines
    };
    let gpu = eval.gpu.created();
    let report = RunReport {
        project: project.display().to_string(),
        status: if failed_lines.is_empty() {
            "ok"
        } else {
            "failed"
        }
        .into(),
        adapter: gpu.as_ref().map(|g| g.describe()),
        frames: rendered,
        images,
        files,
        nodes,
        gpu: gpu.map(|g| g.counts()),
        gpu_init_ms,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
        error: (!failed_lines.is_empty()).then(|| failed_lines.join("\n")),
    };
    report.write(out)?;
    if failed_lines.is_empty() {
        Ok(report)
    } else {
        Err(failed_lines.join("\n"))
    }
}

/// Where `run` writes without `--out`: `out/<project name>`.
fn default_out(project: &Path) -> PathBuf {
    let stem = project
        .file_stem()
        .map_or("project".into(), |s| s.to_string_lossy().to_string());
    PathBuf::from("out").join(stem)
}

fn run_cmd(project: &Path, out: Option<PathBuf>, orbit: Option<u32>, set: &[String]) -> i32 {
    if orbit == Some(0) {
        eprintln!("error: --orbit needs at least 1 frame");
        return 2;
    }
    let out = out.unwrap_or_else(|| default_out(project));
    // An --out this run cannot write into is the command line's fault (exit 2, as a bad
    // --set), said before anything loads: no node failed.
    if let Err(e) = usable_out(&out) {
        eprintln!("error: {e}");
        return 2;
    }
    let (mut net, at) = match load(project, set) {
        Ok(n) => n,
        Err((code, e)) => {
            // The folder's report says why (a report of an earlier run would say "ok").
            if std::fs::create_dir_all(&out).is_ok() {
                if let Err(w) = RunReport::stopped(project, &e).write(&out) {
                    eprintln!("warning: {w}");
                }
            }
            return code;
        }
    };
    let mut eval = Evaluator::default();
    // A progress bar on a terminal (loads, isosurfaces …), none when output is piped.
    let bar = Arc::new(crate::progress::TermProgress::stderr());
    if !bar.is_hidden() {
        let labels: std::collections::BTreeMap<u64, String> = net
            .nodes()
            .map(|n| {
                (
                    n.id,
                    format!("node {} \"{}\" ({})", n.id, n.name, n.type_id),
                )
            })
            .collect();
        let b = bar.clone();
        eval.on_progress = Some(Box::new(move |id, f| {
            b.update(labels.get(&id).map_or("", String::as_str), f)
        }));
    }
    let result = run_project(&mut net, project, &out, orbit, &mut eval);
    bar.finish();
    match result {
        Ok(r) => {
            for n in &r.nodes {
                println!(
                    "  {:>3} {:<18} {:<20} runs {:>2}  hits {:>2}  {:>9.2} ms  {}",
                    n.id,
                    escape_controls(&n.name),
                    escape_controls(&n.type_id),
                    n.runs,
                    n.cache_hits,
                    n.ms,
                    n.status
                );
                for note in &n.notes {
                    println!("        note: {note}");
                }
            }
            // Exports count too (their files may lie outside --out, named as the project has
            // them).
            let exported = r.files.len().saturating_sub(r.images.len());
            println!(
                "wrote {} image(s){} and report.json to {} ({:.0} ms{})",
                r.images.len(),
                if exported > 0 {
                    format!(", {exported} exported file(s)")
                } else {
                    String::new()
                },
                out.display(),
                r.total_ms,
                r.adapter.map_or(String::new(), |a| format!(", GPU: {a}"))
            );
            if let Some(n) = orbit {
                for note in stale_frames(&out, &r.images, n) {
                    println!("note: {note}");
                }
            }
            0
        }
        Err(e) => {
            for line in e.lines() {
                eprintln!("error: {}", located(line, &at));
            }
            1
        }
    }
}

/// Frames in `out` beyond this run's `n` that an earlier, longer `--orbit` left (nothing is
/// deleted): one line per viewer, so that `ffmpeg -i view-%03d.png` is not fed them unawares.
fn stale_frames(out: &Path, images: &[String], n: u32) -> Vec<String> {
    let stems: std::collections::BTreeSet<&str> = images
        .iter()
        .filter_map(|f| f.strip_suffix(".png")?.rsplit_once('-').map(|(s, _)| s))
        .collect();
    let Ok(entries) = std::fs::read_dir(out) else {
        return Vec::new();
    };
    let mut extra: std::collections::BTreeMap<&str, Vec<u32>> = Default::default();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((stem, num)) = name.strip_suffix(".png").and_then(|b| b.rsplit_once('-')) else {
            continue;
        };
        let Some(&stem) = stems.get(stem) else {
            continue;
        };
        if let Ok(k) = num.parse::<u32>() {
            if num.len() >= 3 && k >= n {
                extra.entry(stem).or_default().push(k);
            }
        }
    }
    extra
        .into_iter()
        .map(|(stem, mut ks)| {
            ks.sort_unstable();
            format!(
                "{} frame(s) of \"{stem}\" from an earlier run remain in {} ({stem}-{:03}.png … \
                 {stem}-{:03}.png): this run wrote {n}",
                ks.len(),
                out.display(),
                ks[0],
                ks[ks.len() - 1]
            )
        })
        .collect()
}

/// `s` with its control characters escaped as in Rust source (`\n`, `\t`, `\u{7}`), the
/// rest as it is: a name is one cell of the node table, which a line break or a tab in it
/// (legal RON escapes) would break.
fn escape_controls(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Makes `out` a folder this run can write into: created when missing, however deep; Err
/// says why not, naming the cause (the path or one above it is a file, or the folder is not
/// writable: a temporary file in it cannot be made).
fn usable_out(out: &Path) -> Result<(), String> {
    let shown = out.display();
    if out.exists() && !out.is_dir() {
        return Err(format!("--out {shown} exists and is not a folder"));
    }
    // A link to a folder that is gone ("File exists" from the OS said nothing of it).
    if let (Ok(m), Err(_)) = (std::fs::symlink_metadata(out), std::fs::metadata(out)) {
        if m.file_type().is_symlink() {
            let to =
                std::fs::read_link(out).map_or_else(|_| "?".into(), |t| t.display().to_string());
            return Err(format!(
                "--out {shown} is a symbolic link to {to}, which does not exist"
            ));
        }
    }
    if let Err(e) = std::fs::create_dir_all(out) {
        let file = out
            .ancestors()
            .skip(1)
            .find(|a| !a.as_os_str().is_empty() && a.exists() && !a.is_dir());
        return Err(match file {
            Some(f) => format!(
                "--out {shown}: {} is a file, not a folder, so the folder cannot be made",
                f.display()
            ),
            None => format!("--out {shown}: cannot create the folder: {e}"),
        });
    }
    // The report's own temporary file: made and removed, as a write of the report would.
    let probe = crate::util::atomic_temp_path(&out.join("report.json"))
        .map_err(|e| format!("--out {shown}: {e}"))?;
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(format!("--out {shown} is not writable: {e}")),
    }
}

/// A run's error line `node 3 "axial" …` as `FILE:LINE:COL: node 3 "axial" …`, at the node
/// in the project file (lines about no node as they are).
fn located(line: &str, at: &NodeLocations) -> String {
    let id = line
        .strip_prefix("node ")
        .and_then(|r| r.split_once(' '))
        .and_then(|(id, _)| id.parse::<u64>().ok());
    // A node that failed for its type is located at its `type_id`, as `check` locates it.
    let key = (line.contains("failed: unknown module type") || line.ends_with(UNKNOWN_END))
        .then_some("type_id");
    match id {
        Some(id) if at.knows(id) => format!("{}: {line}", at.at(id, key)),
        _ => line.to_string(),
    }
}

fn info_cmd(file: &Path, json: bool) -> i32 {
    let bar = crate::progress::TermProgress::stderr();
    let label = match std::fs::metadata(file) {
        Ok(m) if m.is_file() => format!(
            "reading {} ({:.1} MB)",
            file.display(),
            m.len() as f64 / 1e6
        ),
        _ => format!("reading {}", file.display()),
    };
    let progress = |f: f32| bar.update(&label, f);
    let opts = crate::modules::io::LoadOptions {
        progress: (!bar.is_hidden()).then_some(&progress as &(dyn Fn(f32) + Sync)),
        ..Default::default()
    };
    let result = crate::modules::io::info(file, &opts);
    bar.finish();
    match result {
        Ok(info) => {
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&info.to_json()).unwrap_or_default()
                );
            } else {
                println!("{info}");
            }
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}

fn bench_cmd(family: BenchFamily, quick: bool, out: Option<PathBuf>) -> i32 {
    let name = match family {
        BenchFamily::Filters => "filters",
        BenchFamily::Isosurface => "isosurface",
        BenchFamily::Volume => "volume",
        BenchFamily::Io => "io",
        BenchFamily::Mesh => "mesh",
    };
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("bench-{name}")));
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("error: cannot create {}: {e}", out.display());
        return 1;
    }
    let result = match family {
        BenchFamily::Filters => {
            let rows = crate::modules::filter::bench::run_bench(quick);
            for r in &rows {
                println!("{r}");
            }
            let csv = out.join("filters.csv");
            let png = out.join("filters.png");
            crate::modules::filter::bench::write_csv(&rows, &csv)
                .map_err(|e| e.to_string())
                .and_then(|_| {
                    crate::modules::filter::bench::plot(&rows)
                        .save_png(&png)
                        .map_err(|e| format!("cannot write {}: {e}", png.display()))
                })
                .map(|_| vec![csv, png])
        }
        BenchFamily::Isosurface if std::env::var_os("VOXFLOW_BENCH_SERVE").is_some() => {
            crate::modules::surface::bench::serve().map(|_| Vec::new())
        }
        BenchFamily::Isosurface => {
            crate::modules::surface::bench::run_bench(quick, &out).and_then(|rows| {
                println!("{}", crate::modules::surface::bench::HEADER);
                for r in &rows {
                    println!("{}", r.csv());
                }
                let png = out.join("isosurface.png");
                isosurface_plot(&rows)
                    .save_png(&png)
                    .map_err(|e| format!("cannot write {}: {e}", png.display()))?;
                Ok(vec![out.join("isosurface.csv"), png])
            })
        }
        BenchFamily::Volume => {
            use crate::modules::volume::bench;
            bench::run_bench(quick, &out).and_then(|rows| {
                println!("{}", bench::HEADER);
                for r in &rows {
                    println!("{}", r.csv());
                }
                let png = out.join("volume.png");
                bench::plot(&rows)
                    .save_png(&png)
                    .map_err(|e| format!("cannot write {}: {e}", png.display()))?;
                Ok(vec![out.join("volume.csv"), png])
            })
        }
        BenchFamily::Io => {
            use crate::modules::io::bench;
            bench::run_bench(quick).and_then(|rows| {
                println!("{}", bench::TABLE_HEADER);
                for r in &rows {
                    println!("{r}");
                }
                let csv = out.join("io.csv");
                bench::write_csv(&rows, &csv).map_err(|e| e.to_string())?;
                Ok(vec![csv])
            })
        }
        BenchFamily::Mesh => {
            use crate::modules::surface::bench_mesh as bench;
            bench::run_bench(quick, &out).map(|rows| {
                if let Some((ok, d)) = bench::requirement(&rows) {
                    println!(
                        "requirement (simplify to 10 % of the 256³ sphere within 0.5 voxel): {} (max {d:.4} voxel)",
                        if ok { "met" } else { "NOT met" }
                    );
                }
                vec![out.join("mesh.csv")]
            })
        }
    };
    match result {
        Ok(files) => {
            for f in files {
                println!("wrote {}", f.display());
            }
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}

/// Run time against error: one series per method × field (threads = 1), points in order of
/// resolution, labelled with n.
fn isosurface_plot(rows: &[crate::modules::surface::bench::BenchRow]) -> crate::data::Image {
    use crate::plot::{render, PlotSpec, Series};
    let mut series: Vec<Series> = Vec::new();
    for r in rows
        .iter()
        .filter(|r| r.threads == 1 && r.method != "read_floor" && r.mean_dist.is_finite())
    {
        let name = format!("{} {}", r.method, r.field);
        crate::plot::add_point(&mut series, &name, (r.ms, r.mean_dist), r.n.to_string());
    }
    render(&PlotSpec {
        title: "isosurface: run time against error (1 thread, labels = samples per axis)".into(),
        x_label: "median extraction time [ms]".into(),
        y_label: "mean distance to the true surface [voxels]".into(),
        x_log: true,
        y_log: true,
        series,
        width: 900,
        height: 640,
    })
}

fn modules_cmd(json: bool) -> i32 {
    let registry = Registry::builtin();
    if json {
        let list: Vec<serde_json::Value> = registry
            .iter()
            .map(|m| {
                let i = m.info();
                let port = |p: &crate::graph::PortSpec| {
                    serde_json::json!({"name": p.name, "type": p.ty.name(), "optional": p.optional, "multi": p.multi, "doc": p.doc})
                };
                serde_json::json!({
                    "type_id": i.type_id, "name": i.name, "type_version": i.type_version, "doc": i.doc,
                    "sink": i.sink,
                    "inputs": i.inputs.iter().map(port).collect::<Vec<_>>(),
                    "outputs": i.outputs.iter().map(port).collect::<Vec<_>>(),
                    "default_params": m.default_params().to_ron(),
                    "params": m.param_docs().iter().map(|d| serde_json::json!({"name": d.name, "range": d.doc})).collect::<Vec<_>>(),
                    "default_params_json": m.default_params().to_json(),
                    "meta": serde_json::to_value(m.param_meta()).unwrap_or_default(),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&list).unwrap_or_default()
        );
        return 0;
    }
    for m in registry.iter() {
        let i = m.info();
        println!(
            "{} — {} (type_version {}){}",
            i.type_id,
            i.name,
            i.type_version,
            if i.sink { " [sink]" } else { "" }
        );
        println!("    {}", i.doc);
        for p in &i.inputs {
            let tag = if p.multi {
                ", many"
            } else if p.optional {
                ", optional"
            } else {
                ""
            };
            println!(
                "    in  {:<10} {:<9} {}{}",
                p.name,
                p.ty.name(),
                p.doc,
                if tag.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", &tag[2..])
                }
            );
        }
        for p in &i.outputs {
            println!("    out {:<10} {:<9} {}", p.name, p.ty.name(), p.doc);
        }
        println!("    params (defaults):");
        for line in m.default_params().to_ron().lines() {
            println!("      {line}");
        }
        for d in m.param_docs() {
            println!("      · {}: {}", d.name, d.doc);
        }
        println!();
    }
    0
}
