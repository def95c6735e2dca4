//! The node editor: an eframe application over voxflow's own [`Network`].
//!
//! - The network is the model ([`Document`]); the node-graph widget is a view behind
//!   [`graph_view`]; every change is an undoable [`commands::Edit`].
//! - Evaluation runs on a [`worker`] thread over a clone of the network tagged with the edit
//!   generation; the UI never waits for it and sends at most one request per frame.
//! - Viewers render their scene on eframe's wgpu device into textures egui shows
//!   ([`viewers`]); camera drags change only the viewer's params.
//! - The inspector builds its widgets from each module's typed param metadata
//!   ([`inspector`]); colour maps get a transfer-function editor ([`tf_editor`]).

pub mod commands;
pub mod config;
pub mod file_dialog;
pub mod graph_view;
pub mod inspector;
pub mod palette;
pub mod testing;
pub mod tf_editor;
pub mod viewers;
pub mod worker;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use commands::{Edit, Gesture, History, NodeSnapshot};
use file_dialog::{Answer, FileDialog, Purpose};
use graph_view::{GraphView, NodeBadge, ViewAction};
use viewers::{ViewerGpu, Viewers};
use worker::{Outcome, Request, Worker};

use crate::graph::{GpuProvider, Link, Network, NodeId, NodeStatus, Registry};
use crate::modules::color::colormap::ColormapParams;
use crate::modules::view::viewer::ViewerParams;
use crate::render::RenderContext;

/// The project shown when none is given: built into the binary so it works from any folder.
pub const QUICKSTART: &str = include_str!("../../projects/quickstart.ron");
/// The name the built-in quickstart goes by.
pub const QUICKSTART_NAME: &str = "quickstart.ron (built in)";

/// How the editor starts.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Project to open; `None`: the last one opened, else the built-in quickstart.
    pub project: Option<PathBuf>,
    /// Settings folder (recent files); `None`: no settings are read or written.
    pub config_dir: Option<PathBuf>,
    /// Ignore the recent list when no project is given (tests).
    pub ignore_recent: bool,
}

/// The open project: the network, its undo history and where it is saved.
pub struct Document {
    pub net: Network,
    pub history: History,
    /// Where it is saved (`None`: not yet, e.g. the built-in quickstart or a new project).
    pub path: Option<PathBuf>,
    /// Folder that relative paths in params resolve against.
    pub base_dir: PathBuf,
    /// Name shown in the title.
    pub name: String,
    /// The project file's size and modification time when it was opened or last saved: a
    /// save first checks that nothing else changed it since (a hand edit in a text editor, a
    /// `git pull`), which a save would overwrite.
    pub disk: Option<(u64, std::time::SystemTime)>,
}

/// Size and modification time of a file, if it can be read.
fn disk_stamp(path: &Path) -> Option<(u64, std::time::SystemTime)> {
    let m = std::fs::metadata(path).ok()?;
    Some((m.len(), m.modified().ok()?))
}

impl Document {
    pub fn new(net: Network, path: Option<PathBuf>, name: &str) -> Self {
        let base_dir = path
            .as_deref()
            .and_then(Path::parent)
            .map(|p| {
                if p.as_os_str().is_empty() {
                    PathBuf::from(".")
                } else {
                    p.to_path_buf()
                }
            })
            .or_else(|| std::env::current_dir().ok())
            .unwrap_or_else(|| PathBuf::from("."));
        let disk = path.as_deref().and_then(disk_stamp);
        Document {
            net,
            history: History::new(),
            path,
            base_dir,
            name: name.to_string(),
            disk,
        }
    }
    /// Whether the project file changed on disk since it was opened or saved here.
    pub fn changed_on_disk(&self) -> bool {
        self.path
            .as_deref()
            .is_some_and(|p| disk_stamp(p) != self.disk)
    }
    pub fn is_dirty(&self) -> bool {
        self.history.is_dirty()
    }
    /// Title of the window: project name, `•` when unsaved.
    pub fn title(&self) -> String {
        format!(
            "{}{} — voxflow",
            self.name,
            if self.is_dirty() { " •" } else { "" }
        )
    }
}

/// What to do once unsaved changes are dealt with.
#[derive(Clone, Debug, PartialEq)]
enum Pending {
    New,
    OpenDialog,
    Open(PathBuf),
    Quit,
}

/// A message in the status bar.
#[derive(Clone, Debug)]
pub struct Message {
    pub text: String,
    pub error: bool,
}

/// The editor's keyboard shortcuts, shared by the handler and the menus that show them.
mod keys {
    use egui::{Key, KeyboardShortcut, Modifiers};
    const CMD: Modifiers = Modifiers::COMMAND;
    const CMD_SHIFT: Modifiers = Modifiers {
        shift: true,
        ..Modifiers::COMMAND
    };
    pub const NEW: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::N);
    pub const OPEN: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::O);
    pub const SAVE: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::S);
    pub const SAVE_AS: KeyboardShortcut = KeyboardShortcut::new(CMD_SHIFT, Key::S);
    pub const UNDO: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::Z);
    pub const REDO: KeyboardShortcut = KeyboardShortcut::new(CMD_SHIFT, Key::Z);
    pub const REDO_Y: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::Y);
    pub const COPY: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::C);
    pub const PASTE: KeyboardShortcut = KeyboardShortcut::new(CMD, Key::V);
    pub const DELETE: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::Delete);
    pub const FRAME_ALL: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::F);
}

/// A menu entry with its shortcut beside it (Ctrl+Z, or ⌘Z on a Mac). Its accessible name
/// is the entry's own (`Undo`), not run together with the shortcut's text, which is its
/// keyboard-shortcut property instead.
fn menu_item(
    ui: &mut egui::Ui,
    enabled: bool,
    label: &str,
    key: egui::KeyboardShortcut,
) -> egui::Response {
    let shortcut = ui.ctx().format_shortcut(&key);
    let r = ui.add_enabled(
        enabled,
        egui::Button::new(label).shortcut_text(shortcut.clone()),
    );
    r.widget_info(|| egui::WidgetInfo::labeled(egui::WidgetType::Button, enabled, label));
    ui.ctx()
        .accesskit_node_builder(r.id, |n| n.set_keyboard_shortcut(shortcut));
    r
}

/// The eframe application.
pub struct EditorApp {
    pub doc: Document,
    registry: Arc<Registry>,
    pub graph: GraphView,
    pub worker: Worker,
    gpu: Option<ViewerGpu>,
    pub viewers: Viewers,
    /// Last accepted evaluation outcome.
    pub outcome: Option<Outcome>,
    /// Each node's latest info (see where outcomes are taken in).
    pub last_infos: BTreeMap<NodeId, serde_json::Map<String, serde_json::Value>>,
    /// Document and generation of the newest request sent.
    requested: Option<(u64, u64)>,
    /// Counts the documents this window has held (opened, new): a request carries it, so the
    /// worker forgets the last document's cache (node ids and param revisions restart in
    /// every network, and a node of the new one had hit the old one's entry: the quickstart's
    /// slice shown for another project's), and an outcome of the last document is dropped.
    doc_epoch: u64,
    last_key: Option<EvalKey>,
    inflight: BTreeSet<NodeId>,
    pub selected: Option<NodeId>,
    box_selection: Vec<NodeId>,
    ignored_stale: BTreeSet<NodeId>,
    param_error: Option<(NodeId, String)>,
    pub message: Option<Message>,
    /// Error of the last failed open (shown in a window until dismissed).
    pub load_error: Option<String>,
    dialog: Option<FileDialog>,
    confirm: Option<Pending>,
    /// A save waiting for an answer: the project file changed on disk since it was opened.
    pub overwrite_confirm: Option<PathBuf>,
    /// What the Unsaved-changes prompt's Save was for (New, Open, Quit): done once the save
    /// it waits on is made (the changed-on-disk question answered, or Save As for a project
    /// without a file).
    after_save: Option<Pending>,
    clipboard: Vec<(NodeSnapshot, Vec<Link>)>,
    /// The folder the copied nodes' relative paths were relative to (canonical): a paste
    /// into a project in another folder rebases them (review39: the pasted `io.load` had
    /// named a file that is not there, or another one of that relative name).
    clipboard_base: PathBuf,
    /// The text the last copy put on the system clipboard (the copied nodes as RON): the
    /// window system sends Ctrl+V only as a paste of the clipboard's text, so a copy must
    /// put text there, and a paste of that text pastes the nodes.
    clipboard_text: String,
    /// Text for the system clipboard, sent with the next frame's output.
    to_clipboard: Option<String>,
    palette_search: String,
    recent: Vec<PathBuf>,
    config_dir: Option<PathBuf>,
    tf: tf_editor::TfState,
    run_exports: bool,
    /// The folder File › Run exports writes relative export paths into:
    /// `<export_root>/<project name>/`, as `voxflow run PROJECT` writes into `out/<project
    /// name>/` (`export_root` is `out`, in the folder the editor was started from).
    pub export_root: PathBuf,
    /// Where the last File › Run exports wrote.
    export_out: Option<PathBuf>,
    /// The request of the last File → Run exports and the sinks it ran: its outcome is
    /// reported in the status bar (written, or which failed and why).
    export_run: Option<((u64, u64), Vec<NodeId>)>,
    title_sent: String,
    /// Where each viewer's image was drawn last frame (points).
    pub viewer_rects: BTreeMap<NodeId, egui::Rect>,
    /// Duration of each UI frame in ms (the benchmark reads it).
    pub frame_ms: Vec<f64>,
    allow_close: bool,
}

/// What an evaluation depends on: every node that is not a viewer (params revision), the
/// links and the folder. Viewer params (camera) are not part of it: they re-render only.
#[derive(Clone, PartialEq)]
struct EvalKey {
    nodes: Vec<(NodeId, u64)>,
    links: Vec<Link>,
    targets: Vec<NodeId>,
    base: PathBuf,
}

fn is_viewer(net: &Network, id: NodeId) -> bool {
    net.node(id).is_some_and(|n| n.type_id == "view.viewer")
}

/// The wgpu setup the editor asks eframe for: the adapter's own limits (large volumes need
/// more than wgpu's defaults), like headless runs.
pub fn wgpu_setup() -> egui_wgpu::WgpuSetup {
    with_adapter_limits(egui_wgpu::WgpuSetup::CreateNew(
        egui_wgpu::WgpuSetupCreateNew::without_display_handle(),
    ))
}

/// The same setup asking for the adapter's own limits instead of wgpu's defaults.
pub fn with_adapter_limits(setup: egui_wgpu::WgpuSetup) -> egui_wgpu::WgpuSetup {
    match setup {
        egui_wgpu::WgpuSetup::CreateNew(mut create) => {
            create.device_descriptor = Arc::new(|adapter: &wgpu::Adapter| wgpu::DeviceDescriptor {
                label: Some("voxflow editor"),
                required_features: adapter.features() & crate::render::OPTIONAL_FEATURES,
                required_limits: adapter.limits(),
                ..Default::default()
            });
            egui_wgpu::WgpuSetup::CreateNew(create)
        }
        other => other,
    }
}

impl EditorApp {
    /// Creates the app on eframe's wgpu device (when there is one).
    pub fn new(cc: &eframe::CreationContext<'_>, opts: Options) -> Self {
        let registry = Arc::new(Registry::builtin());
        let gpu = cc.wgpu_render_state.as_ref().map(|rs| ViewerGpu {
            ctx: Arc::new(RenderContext::from_device(
                rs.device.clone(),
                rs.queue.clone(),
                rs.adapter.get_info(),
                rs.device.limits(),
            )),
            render_state: rs.clone(),
        });
        let provider = match &gpu {
            Some(g) => GpuProvider::with_context(g.ctx.clone()),
            None => GpuProvider::default(),
        };
        let ctx = cc.egui_ctx.clone();
        let worker = Worker::start(provider, Arc::new(move || ctx.request_repaint()));
        let recent = config::read_recent(opts.config_dir.as_deref());
        let quick = crate::project::load_str(QUICKSTART, QUICKSTART_NAME, registry.clone())
            .unwrap_or_else(|_| Network::new(registry.clone()));
        let mut app = EditorApp {
            doc: Document::new(quick, None, QUICKSTART_NAME),
            registry,
            graph: GraphView::new(),
            worker,
            gpu,
            viewers: Viewers::default(),
            outcome: None,
            last_infos: BTreeMap::new(),
            requested: None,
            doc_epoch: 0,
            last_key: None,
            inflight: BTreeSet::new(),
            selected: None,
            box_selection: vec![],
            ignored_stale: BTreeSet::new(),
            param_error: None,
            message: None,
            load_error: None,
            dialog: None,
            confirm: None,
            overwrite_confirm: None,
            after_save: None,
            clipboard: vec![],
            clipboard_base: PathBuf::new(),
            clipboard_text: String::new(),
            to_clipboard: None,
            palette_search: String::new(),
            recent,
            config_dir: opts.config_dir.clone(),
            tf: tf_editor::TfState::default(),
            run_exports: false,
            export_root: PathBuf::from("out"),
            export_out: None,
            export_run: None,
            title_sent: String::new(),
            viewer_rects: BTreeMap::new(),
            frame_ms: vec![],
            allow_close: false,
        };
        let start = opts.project.clone().or_else(|| {
            if opts.ignore_recent {
                None
            } else {
                app.recent.first().filter(|p| p.exists()).cloned()
            }
        });
        if let Some(p) = start {
            app.open(&p);
        }
        if app.gpu.is_none() {
            app.message = Some(Message {
                text: "no wgpu device from eframe: viewers are off".into(),
                error: true,
            });
        }
        app
    }

    /// The registry the editor uses.
    pub fn registry(&self) -> &Arc<Registry> {
        &self.registry
    }

    /// What the status bar and the inspector said about an earlier action is over once an
    /// edit succeeds: a refused link's error, a rejected value's, "undone" (each had stayed
    /// up through every later edit). Other news ("reloaded", "not saved: the file changed on
    /// disk") stays until something replaces it.
    fn clear_stale_error(&mut self) {
        const STALE: [&str; 4] = ["undone", "redone", "nothing to undo", "nothing to redo"];
        if self
            .message
            .as_ref()
            .is_some_and(|m| m.error || STALE.contains(&m.text.as_str()))
        {
            self.message = None;
        }
        self.param_error = None;
    }

    fn say(&mut self, text: impl Into<String>, error: bool) {
        self.message = Some(Message {
            text: text.into(),
            error,
        });
    }

    /// Opens a project file; on error the current project stays and the error is shown.
    pub fn open(&mut self, path: &Path) -> bool {
        match crate::project::load_report(path, self.registry.clone()) {
            Ok(loaded) => {
                let net = loaded.network;
                let name = path.file_name().map_or_else(
                    || path.display().to_string(),
                    |n| n.to_string_lossy().into_owned(),
                );
                self.replace_doc(Document::new(net, Some(path.to_path_buf()), &name));
                config::add_recent(self.config_dir.as_deref(), &mut self.recent, path);
                match loaded.warnings.first() {
                    Some(w) => self.say(
                        format!("opened with {} warning(s): {w}", loaded.warnings.len()),
                        true,
                    ),
                    None => self.say(format!("opened {}", path.display()), false),
                }
                true
            }
            Err(e) => {
                let text = e.to_string();
                self.load_error = Some(text.clone());
                self.say(text, true);
                false
            }
        }
    }

    fn replace_doc(&mut self, doc: Document) {
        self.doc = doc;
        self.doc_epoch += 1;
        self.graph.reset();
        self.selected = None;
        self.param_error = None;
        self.outcome = None;
        self.last_infos.clear();
        self.last_key = None;
        self.inflight.clear();
        self.load_error = None;
    }

    /// A new, empty project.
    pub fn new_project(&mut self) {
        self.replace_doc(Document::new(
            Network::new(self.registry.clone()),
            None,
            "untitled",
        ));
        self.say("new project", false);
    }

    /// Saves to `path` (atomic); marks the document saved.
    pub fn save_as(&mut self, path: &Path) -> bool {
        let path = if path.extension().is_none() {
            path.with_extension("ron")
        } else {
            path.to_path_buf()
        };
        // Relative input paths resolve against the project's folder: saved into another
        // folder they are rewritten to name the same files from there.
        let new_dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let rebased = self.rebased_paths(&new_dir);
        let mut net = self.doc.net.snapshot();
        for (id, p) in &rebased {
            let _ = net.set_params(*id, p.clone_box());
        }
        match crate::project::save(&net, &path) {
            Ok(()) => {
                for (id, p) in rebased {
                    let _ = self.doc.net.set_params(id, p);
                }
                let (old, new) = (canonical(&self.doc.base_dir), canonical(&new_dir));
                if old != new {
                    self.rebase_history(&old, &new);
                }
                self.doc.history.mark_saved();
                self.doc.name = path.file_name().map_or_else(
                    || path.display().to_string(),
                    |n| n.to_string_lossy().into_owned(),
                );
                // Relative params keep resolving against the folder the project now lives in.
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    self.doc.base_dir = dir.to_path_buf();
                }
                self.doc.path = Some(path.clone());
                self.doc.disk = disk_stamp(&path);
                config::add_recent(self.config_dir.as_deref(), &mut self.recent, &path);
                match self.shared_name() {
                    Some(name) => self.say(
                        format!(
                            "saved {}; two nodes are named \"{name}\": rename one (`--set` \
                             cannot tell them apart, and two viewers of one name would write \
                             one image)",
                            path.display()
                        ),
                        true,
                    ),
                    None => self.say(format!("saved {}", path.display()), false),
                }
                true
            }
            Err(e) => {
                self.say(format!("could not save {}: {e}", path.display()), true);
                false
            }
        }
    }

    /// File › Run exports: runs the exports into `<export_root>/<project name>/`, where
    /// `voxflow run PROJECT` writes (they had gone into the project's folder, among the
    /// tracked projects, review39), unless one would write over a file the network reads.
    pub fn request_exports(&mut self) {
        let stem = self
            .doc
            .path
            .as_deref()
            .and_then(Path::file_stem)
            .map_or_else(|| "untitled".into(), |s| s.to_string_lossy().into_owned());
        let out = self.export_root.join(stem);
        let out = std::path::absolute(&out).unwrap_or(out);
        let exports = self
            .doc
            .net
            .sinks()
            .into_iter()
            .any(|s| !is_viewer(&self.doc.net, s));
        if !exports {
            self.say("run exports: this project has no exports", false);
            return;
        }
        // Two exports onto one file, as `voxflow run` refuses them (review41).
        if let Some((id, m)) = crate::cli::export_collisions(&self.doc.net, &out)
            .into_iter()
            .next()
        {
            self.say(format!("Run exports refused: node {id} {m}"), true);
            return;
        }
        if let Err(e) = std::fs::create_dir_all(&out) {
            self.say(
                format!("Run exports: cannot make {}: {e}", out.display()),
                true,
            );
            return;
        }
        // One onto a file the network reads would replace it for good.
        let hazards = crate::cli::input_overwrites(&self.doc.net, &self.doc.base_dir, &out, None);
        match hazards.first() {
            Some((id, m)) => self.say(format!("Run exports refused: node {id} {m}"), true),
            None => {
                self.export_out = Some(out);
                self.run_exports = true;
            }
        }
    }

    /// A name that more than one node has, if any.
    fn shared_name(&self) -> Option<String> {
        let mut seen = BTreeSet::new();
        self.doc
            .net
            .nodes()
            .find(|n| !seen.insert(n.name.as_str()))
            .map(|n| n.name.clone())
    }

    /// The params of nodes with a relative input path (an `io.load` file), rewritten to name
    /// the same file from `new_dir` ([`relative_to`]); none when the folder stays the same.
    fn rebased_paths(&self, new_dir: &Path) -> Vec<(NodeId, Box<dyn crate::graph::Params>)> {
        let (old, new) = (canonical(&self.doc.base_dir), canonical(new_dir));
        if old == new {
            return Vec::new();
        }
        self.doc
            .net
            .nodes()
            .filter(|n| n.placeholder().is_none())
            .filter_map(|n| {
                let p = rebase_params(&self.registry, &n.type_id, n.params.as_ref(), &old, &new)?;
                Some((n.id, p))
            })
            .collect()
    }

    /// Rebases the relative input paths that the undo and redo stacks hold from the folder
    /// `old` to `new` (canonical), as Save As rebases the network's: an undo after Save As
    /// into another folder had brought back the old text, now read from the new folder (a
    /// missing file, and a title that said saved; review39).
    fn rebase_history(&mut self, old: &Path, new: &Path) {
        let mut types: BTreeMap<NodeId, String> = self
            .doc
            .net
            .nodes()
            .map(|n| (n.id, n.type_id.clone()))
            .collect();
        // Removed nodes are known by their snapshots.
        self.doc.history.for_each_params(&mut |id, ty, _| {
            if let Some(t) = ty {
                types.entry(id).or_insert_with(|| t.to_string());
            }
        });
        let registry = self.registry.clone();
        self.doc.history.for_each_params(&mut |id, ty, params| {
            let Some(t) = ty.map(str::to_string).or_else(|| types.get(&id).cloned()) else {
                return;
            };
            if params.as_any().is::<crate::graph::PlaceholderParams>() {
                return;
            }
            if let Some(p) = rebase_params(&registry, &t, params.as_ref(), old, new) {
                *params = p;
            }
        });
    }

    /// Where node `id` was drawn on screen last frame (for tests that click a node).
    pub fn node_screen_rect(&self, id: NodeId) -> Option<egui::Rect> {
        self.graph.screen_rect(id)
    }

    /// Save (or Save As when the project has no file yet).
    /// Saves to the project's file, unless the file changed on disk since it was opened or
    /// saved here: then a dialog asks first (overwrite, reload, or cancel).
    pub fn save(&mut self) {
        match self.doc.path.clone() {
            Some(p) if self.doc.changed_on_disk() => self.overwrite_confirm = Some(p),
            Some(p) => {
                self.save_as(&p);
            }
            None => self.open_dialog(Purpose::SaveProject),
        }
    }

    fn open_dialog(&mut self, purpose: Purpose) {
        // A dialog replaces the one open; what waited on that one's save is dropped (a Quit
        // left waiting would go on after some later, unrelated save).
        self.after_save = None;
        let start = self
            .doc
            .path
            .clone()
            .unwrap_or_else(|| self.doc.base_dir.clone());
        self.dialog = Some(match &purpose {
            Purpose::OpenProject => {
                FileDialog::new(purpose, "Open project", &start, &["ron"], false, false)
            }
            Purpose::SaveProject => {
                FileDialog::new(purpose, "Save project as", &start, &["ron"], true, false)
            }
            Purpose::Param(..) => return,
        });
    }

    /// Applies an edit through the undo history; errors go to the status bar.
    pub fn apply(&mut self, edit: Edit, gesture: Option<Gesture>) -> bool {
        match self.doc.history.apply(&mut self.doc.net, edit, gesture) {
            Ok(()) => {
                self.clear_stale_error();
                true
            }
            Err(e) => {
                self.say(e.to_string(), true);
                false
            }
        }
    }

    pub fn undo(&mut self) {
        match self.doc.history.undo(&mut self.doc.net) {
            Ok(true) => {
                self.param_error = None;
                self.say("undone", false)
            }
            Ok(false) => self.say("nothing to undo", false),
            Err(e) => self.say(format!("cannot undo: {e}"), true),
        }
    }

    pub fn redo(&mut self) {
        match self.doc.history.redo(&mut self.doc.net) {
            Ok(true) => {
                self.param_error = None;
                self.say("redone", false)
            }
            Ok(false) => self.say("nothing to redo", false),
            Err(e) => self.say(format!("cannot redo: {e}"), true),
        }
    }

    /// A fresh node name for a module type: `isosurface`, `isosurface 2`, …
    fn unique_name(&self, type_id: &str) -> String {
        let base = type_id.rsplit('.').next().unwrap_or(type_id).to_string();
        if self.doc.net.node_by_name(&base).is_none() {
            return base;
        }
        (2..)
            .map(|i| format!("{base} {i}"))
            .find(|n| self.doc.net.node_by_name(n).is_none())
            .unwrap_or(base)
    }

    /// Adds a node of `type_id`. Without a position it goes right of the selected node and is
    /// wired to it (first output that fits one of its inputs), as one undo step.
    /// The part of the graph in view, in model coordinates (`[x0, y0, x1, y1]`).
    pub fn visible_graph_area(&self) -> Option<[f32; 4]> {
        self.graph.visible_area()
    }

    pub fn add_node(&mut self, type_id: &str, pos: Option<[f32; 2]>) -> Option<NodeId> {
        let module = self.registry.get(type_id)?.clone();
        let id = self.doc.net.next_id();
        let sel = self
            .selected
            .and_then(|s| self.doc.net.node(s))
            .map(|n| (n.id, n.pos));
        let auto = pos.is_none();
        let pos = pos.unwrap_or_else(|| {
            match (sel, self.graph.visible_area()) {
                (Some((_, p)), _) => free_spot(&self.doc.net, [p[0] + 240.0, p[1]]),
                // In view: below the last node it had been put out of sight.
                (None, Some(area)) => free_spot_in(&self.doc.net, area),
                (None, None) => {
                    let n = self.doc.net.nodes().count() as f32;
                    free_spot(&self.doc.net, [40.0, 40.0 + 100.0 * n])
                }
            }
        });
        let mut edits = vec![Edit::AddNode(NodeSnapshot {
            id,
            type_id: type_id.to_string(),
            name: self.unique_name(type_id),
            params: module.default_params(),
            pos,
        })];
        if let (Some((src, _)), true) = (sel, auto) {
            if let Some(link) = self.auto_link(src, id, type_id) {
                edits.push(Edit::Connect(link));
            }
        }
        let edit = if edits.len() == 1 {
            edits.remove(0)
        } else {
            Edit::Batch(edits)
        };
        if self.apply(edit, None) {
            self.selected = Some(id);
            Some(id)
        } else {
            None
        }
    }

    /// The first link from an output of `src` into an input of the new node that types allow.
    fn auto_link(&self, src: NodeId, new: NodeId, type_id: &str) -> Option<Link> {
        let src_node = self.doc.net.node(src)?;
        let outs = &self.registry.get(&src_node.type_id)?.info().outputs;
        let ins = &self.registry.get(type_id)?.info().inputs;
        for i in ins {
            if let Some(o) = outs.iter().find(|o| o.ty == i.ty) {
                return Some(Link {
                    from: (src, o.name.to_string()),
                    to: (new, i.name.to_string()),
                });
            }
        }
        None
    }

    /// Connects a link; an input that takes one link has its old link replaced (one step).
    /// A refused link says why (the network's error) in the status bar and returns it.
    pub fn connect(&mut self, link: Link) -> Result<(), String> {
        let single = self
            .doc
            .net
            .port(link.to.0, &link.to.1, false)
            .map(|p| !p.multi)
            .unwrap_or(false);
        let old: Vec<Link> = if single {
            self.doc
                .net
                .links_into(link.to.0, &link.to.1)
                .filter(|l| **l != link)
                .cloned()
                .collect()
        } else {
            vec![]
        };
        let mut edits: Vec<Edit> = old.into_iter().map(Edit::Disconnect).collect();
        edits.push(Edit::Connect(link));
        let edit = if edits.len() == 1 {
            edits.remove(0)
        } else {
            Edit::Batch(edits)
        };
        match self.doc.history.apply(&mut self.doc.net, edit, None) {
            Ok(()) => {
                self.clear_stale_error();
                Ok(())
            }
            Err(e) => {
                let text = format!("cannot connect: {e}");
                self.say(text.clone(), true);
                Err(text)
            }
        }
    }

    /// Deletes nodes (one undo step).
    pub fn delete(&mut self, ids: &[NodeId]) {
        let mut edits = vec![];
        let mut net = self.doc.net.clone();
        for &id in ids {
            if let Some(e) = Edit::remove_node(&net, id) {
                let _ = e.apply(&mut net);
                edits.push(e);
            }
        }
        if !edits.is_empty() && self.apply(Edit::Batch(edits), None) {
            if self.selected.is_some_and(|s| ids.contains(&s)) {
                self.selected = None;
            }
            self.say(format!("deleted {} node(s)", ids.len()), false);
        }
    }

    /// Copies nodes and the links among them.
    pub fn copy(&mut self, ids: &[NodeId]) {
        let set: BTreeSet<NodeId> = ids.iter().copied().collect();
        self.clipboard_base = canonical(&self.doc.base_dir);
        self.clipboard = ids
            .iter()
            .filter_map(|&id| {
                let snap = NodeSnapshot::of(&self.doc.net, id)?;
                let links = self
                    .doc
                    .net
                    .links()
                    .filter(|l| l.from.0 == id && set.contains(&l.to.0))
                    .cloned()
                    .collect();
                Some((snap, links))
            })
            .collect();
        let mut text = String::from("// voxflow nodes: Ctrl+V in voxflow's graph pastes them\n");
        for (snap, links) in &self.clipboard {
            let version = self
                .registry
                .get(&snap.type_id)
                .map_or(1, |m| m.info().type_version);
            text += &format!(
                "Node(id: {}, name: {:?}, type_id: {:?}, type_version: {version}, pos: ({}, {}),\n    params: {}),\n",
                snap.id,
                snap.name,
                snap.type_id,
                snap.pos[0],
                snap.pos[1],
                snap.params.to_ron()
            );
            for l in links {
                text += &format!(
                    "Link(from: ({}, {:?}), to: ({}, {:?})),\n",
                    l.from.0, l.from.1, l.to.0, l.to.1
                );
            }
        }
        self.clipboard_text = text.clone();
        self.to_clipboard = Some(text);
        self.say(format!("copied {} node(s)", self.clipboard.len()), false);
    }

    /// A paste of `text` from the system clipboard (Ctrl+V): the nodes copied last when it is
    /// the text their copy put there; else nothing is pasted, and the status bar says so.
    fn paste_text(&mut self, text: &str) {
        if !self.clipboard.is_empty() && text.trim() == self.clipboard_text.trim() {
            self.paste();
        } else {
            self.say(
                "the clipboard holds text, not nodes copied here (Edit › Paste pastes the nodes copied last)",
                false,
            );
        }
    }

    /// Pastes the clipboard with new ids, offset, as one step.
    pub fn paste(&mut self) {
        if self.clipboard.is_empty() {
            return;
        }
        let first = self.doc.net.next_id();
        let mut map = BTreeMap::new();
        let mut edits = vec![];
        let mut taken: BTreeSet<String> = self.doc.net.nodes().map(|n| n.name.clone()).collect();
        let here = canonical(&self.doc.base_dir);
        let positions: Vec<[f32; 2]> = self.clipboard.iter().map(|(s, _)| s.pos).collect();
        let d = paste_offset(&self.doc.net, &positions);
        for (next, (snap, _)) in (first..).zip(&self.clipboard) {
            map.insert(snap.id, next);
            let mut name = format!("{} copy", snap.name);
            let mut k = 2;
            while taken.contains(&name) {
                name = format!("{} copy {k}", snap.name);
                k += 1;
            }
            taken.insert(name.clone());
            let params = if here == self.clipboard_base {
                None
            } else {
                rebase_params(
                    &self.registry,
                    &snap.type_id,
                    snap.params.as_ref(),
                    &self.clipboard_base,
                    &here,
                )
            };
            edits.push(Edit::AddNode(NodeSnapshot {
                id: next,
                name,
                pos: [snap.pos[0] + d[0], snap.pos[1] + d[1]],
                params: params.unwrap_or_else(|| snap.params.clone()),
                ..snap.clone()
            }));
        }
        for (_, links) in &self.clipboard {
            for l in links {
                if let (Some(&a), Some(&b)) = (map.get(&l.from.0), map.get(&l.to.0)) {
                    edits.push(Edit::Connect(Link {
                        from: (a, l.from.1.clone()),
                        to: (b, l.to.1.clone()),
                    }));
                }
            }
        }
        let n = map.len();
        if self.apply(Edit::Batch(edits), None) {
            self.say(format!("pasted {n} node(s)"), false);
        }
    }

    /// Sets a node's params (validated) as part of a gesture.
    pub fn set_params(
        &mut self,
        id: NodeId,
        params: Box<dyn crate::graph::Params>,
        gesture: Option<Gesture>,
    ) -> bool {
        let Some(before) = self.doc.net.node(id).map(|n| n.params.clone()) else {
            return false;
        };
        self.apply(
            Edit::SetParams {
                id,
                before,
                after: params,
            },
            gesture,
        )
    }

    fn eval_key(&self, targets: &[NodeId]) -> EvalKey {
        let net = &self.doc.net;
        EvalKey {
            nodes: net
                .nodes()
                .filter(|n| n.type_id != "view.viewer")
                .map(|n| (n.id, n.params_rev()))
                .collect(),
            links: net.links().cloned().collect(),
            targets: targets.to_vec(),
            base: self.doc.base_dir.clone(),
        }
    }

    /// Sends an evaluation request when what evaluation depends on changed (once a frame).
    fn maybe_request(&mut self) {
        let net = &self.doc.net;
        let viewers: Vec<NodeId> = net
            .nodes()
            .filter(|n| is_viewer(net, n.id))
            .map(|n| n.id)
            .collect();
        let mut targets: BTreeSet<NodeId> = BTreeSet::new();
        for &v in &viewers {
            targets.extend(net.links_into(v, "scene").map(|l| l.from.0));
        }
        let needed: BTreeSet<NodeId> = net
            .schedule(&targets.iter().copied().collect::<Vec<_>>())
            .into_iter()
            .collect();
        let mut colormaps: Vec<NodeId> = net
            .nodes()
            .filter(|n| n.type_id == "color.colormap")
            .filter(|n| needed.contains(&n.id) || self.selected == Some(n.id))
            .map(|n| n.id)
            .collect();
        colormaps.sort_unstable();
        targets.extend(colormaps.iter().copied());
        // The key is that of the viewers' evaluation, exports or not: after an export run the
        // next frame sends nothing (it had sent the same snapshot again without the exports,
        // and that outcome had replaced the export run's).
        let key = self.eval_key(&targets.iter().copied().collect::<Vec<_>>());
        let mut exports = None;
        let mut rerun = Vec::new();
        if std::mem::take(&mut self.run_exports) {
            let sinks: Vec<NodeId> = net
                .sinks()
                .into_iter()
                .filter(|&s| !is_viewer(net, s))
                .collect();
            targets.extend(sinks.iter().copied());
            rerun.clone_from(&sinks);
            exports = Some(sinks);
            // An export run is always sent, even when nothing changed.
            self.last_key = None;
        }
        let targets: Vec<NodeId> = targets.into_iter().collect();
        if self.last_key.as_ref() == Some(&key) {
            return;
        }
        let generation = self.doc.history.generation();
        self.inflight = self.doc.net.schedule(&targets).into_iter().collect();
        self.worker.request(Request {
            doc: self.doc_epoch,
            generation,
            net: self.doc.net.clone(),
            targets,
            viewers,
            colormaps,
            base_dir: self.doc.base_dir.clone(),
            out_dir: self.export_out.clone(),
            rerun,
        });
        self.requested = Some((self.doc_epoch, generation));
        self.last_key = Some(key);
        if let Some(sinks) = exports {
            self.export_run = Some(((self.doc_epoch, generation), sinks));
        }
    }

    fn poll_worker(&mut self) {
        if let Some(o) = self.worker.poll() {
            // An outcome of an older snapshot than the newest request is stale: dropped.
            if Some((o.doc, o.generation)) == self.requested {
                self.inflight.clear();
                if self
                    .message
                    .as_ref()
                    .is_some_and(|m| m.text == "reloading changed files")
                {
                    self.say(format!("reloaded changed files ({:.0} ms)", o.ms), false);
                }
                if let Some((req, sinks)) = self.export_run.take() {
                    if req == (o.doc, o.generation) {
                        let dir = self
                            .export_out
                            .clone()
                            .unwrap_or_else(|| self.doc.base_dir.clone());
                        let (text, error) = export_report(&self.doc.net, &o, &sinks, &dir);
                        self.say(text, error);
                    } else {
                        self.export_run = Some((req, sinks));
                    }
                }
                // The latest info of every node that reported one, kept while a later run
                // fails (the slider ranges it gives stay while a value is being fixed).
                for (id, info) in &o.infos {
                    self.last_infos.insert(*id, info.clone());
                }
                self.outcome = Some(o);
            }
        }
    }

    fn badges(&self) -> BTreeMap<NodeId, NodeBadge> {
        let mut m = BTreeMap::new();
        let progress = self
            .worker
            .progress
            .lock()
            .map(|p| p.nodes.clone())
            .unwrap_or_default();
        let busy = self.worker.busy() || !self.inflight.is_empty();
        let sinks = self.doc.net.sinks();
        for n in self.doc.net.nodes() {
            let mut b = NodeBadge {
                export: sinks.contains(&n.id) && n.type_id != "view.viewer",
                ..NodeBadge::default()
            };
            if let Some(o) = &self.outcome {
                b.status = o.statuses.get(&n.id).cloned();
                b.stats = o.stats.get(&n.id).cloned().unwrap_or_default();
                b.notes = o.notes.get(&n.id).map_or(0, Vec::len);
            }
            if busy && self.inflight.contains(&n.id) {
                b.running = Some(progress.get(&n.id).copied());
            }
            if let Some(st) = self.viewer_status(n.id) {
                b.status = Some(st);
                b.running = None;
            }
            m.insert(n.id, b);
        }
        m
    }

    /// Status of a node in the last accepted evaluation (a viewer's as [`Self::viewer_status`]
    /// says: the evaluator's own is `NotNeeded`, the editor draws viewers itself).
    pub fn status(&self, id: NodeId) -> Option<NodeStatus> {
        self.viewer_status(id)
            .or_else(|| self.outcome.as_ref()?.statuses.get(&id).cloned())
    }

    /// A viewer's status (`None` for other nodes): failed when its image failed, blocked when
    /// what feeds its scene failed or is blocked (it shows what is left; it had said ready
    /// over a failed loader), naming that node and why.
    fn viewer_status(&self, id: NodeId) -> Option<NodeStatus> {
        if !is_viewer(&self.doc.net, id) {
            return None;
        }
        if let Some(e) = self.viewers.error(id) {
            return Some(NodeStatus::Failed(e.to_string()));
        }
        let blocked = self.outcome.as_ref().and_then(|o| {
            self.doc.net.links_into(id, "scene").find_map(|l| {
                let name = self.doc.net.node(l.from.0).map_or_else(
                    || format!("node {}", l.from.0),
                    |n| format!("\"{}\"", n.name),
                );
                match o.statuses.get(&l.from.0) {
                    Some(NodeStatus::Failed(e)) => Some(format!("scene input {name} failed: {e}")),
                    Some(NodeStatus::Blocked(e)) => {
                        Some(format!("scene input {name} is blocked: {e}"))
                    }
                    _ => None,
                }
            })
        });
        Some(blocked.map_or(NodeStatus::Ready, NodeStatus::Blocked))
    }

    /// Whether the worker has caught up with the last edit.
    pub fn settled(&self) -> bool {
        self.idle() && self.requested.is_some()
    }

    /// Whether no evaluation is in flight (also before the first request).
    pub fn idle(&self) -> bool {
        !self.worker.busy() && self.inflight.is_empty()
    }

    /// Total runs of all nodes in the worker's evaluator (tests, benchmark).
    pub fn total_runs(&self) -> u64 {
        self.outcome
            .as_ref()
            .map_or(0, |o| o.stats.values().map(|s| s.runs).sum())
    }

    /// The GPU context viewers render with (eframe's device).
    pub fn render_context(&self) -> Option<&Arc<RenderContext>> {
        self.gpu.as_ref().map(|g| &g.ctx)
    }

    fn request_pending(&mut self, p: Pending) {
        if self.doc.is_dirty() {
            self.confirm = Some(p);
        } else {
            self.do_pending(p);
        }
    }

    fn do_pending(&mut self, p: Pending) {
        match p {
            Pending::New => self.new_project(),
            Pending::OpenDialog => self.open_dialog(Purpose::OpenProject),
            Pending::Open(path) => {
                self.open(&path);
            }
            Pending::Quit => {
                self.allow_close = true;
            }
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        use keys::*;
        let fire = |s: egui::KeyboardShortcut| ctx.input_mut(|i| i.consume_shortcut(&s));
        if fire(SAVE_AS) {
            self.open_dialog(Purpose::SaveProject);
        }
        if fire(SAVE) {
            self.save();
        }
        if fire(NEW) {
            self.request_pending(Pending::New);
        }
        if fire(OPEN) {
            self.request_pending(Pending::OpenDialog);
        }
        if fire(REDO) || fire(REDO_Y) {
            self.redo();
        }
        if fire(UNDO) {
            self.undo();
        }
        // Plain keys and copy/paste only when no text field has the keyboard.
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let copy = ctx.input(|i| i.events.iter().any(|e| matches!(e, egui::Event::Copy)));
        let pasted = ctx.input(|i| {
            i.events.iter().find_map(|e| match e {
                egui::Event::Paste(t) => Some(t.clone()),
                _ => None,
            })
        });
        if copy || fire(COPY) {
            let ids = self.selection();
            self.copy(&ids);
        }
        if let Some(text) = pasted {
            self.paste_text(&text);
        } else if fire(PASTE) {
            self.paste();
        }

        if fire(DELETE) {
            let ids = self.selection();
            self.delete(&ids);
        }
        if fire(FRAME_ALL) {
            self.graph.request_frame_all();
        }
    }

    /// The nodes Delete and Copy act on: a box selection (shift-drag) if there is one, else
    /// the selected node.
    fn selection(&self) -> Vec<NodeId> {
        if self.box_selection.is_empty() {
            self.selected.into_iter().collect()
        } else {
            self.box_selection.clone()
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        use keys::*;
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if menu_item(ui, true, "New", NEW).clicked() {
                    self.request_pending(Pending::New);
                    ui.close();
                }
                if menu_item(ui, true, "Open…", OPEN).clicked() {
                    self.request_pending(Pending::OpenDialog);
                    ui.close();
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.is_empty() {
                        ui.weak("none yet");
                    }
                    for p in self.recent.clone() {
                        if ui.button(p.display().to_string()).clicked() {
                            self.request_pending(Pending::Open(p));
                            ui.close();
                        }
                    }
                });
                if ui.button("Quickstart (built in)").clicked() {
                    ui.close();
                    if let Ok(net) =
                        crate::project::load_str(QUICKSTART, QUICKSTART_NAME, self.registry.clone())
                    {
                        if !self.doc.is_dirty() {
                            self.replace_doc(Document::new(net, None, QUICKSTART_NAME));
                        } else {
                            self.say("save or undo your changes first", true);
                        }
                    }
                }
                if menu_item(ui, true, "Save", SAVE).clicked() {
                    self.save();
                    ui.close();
                }
                if menu_item(ui, true, "Save As…", SAVE_AS).clicked() {
                    self.open_dialog(Purpose::SaveProject);
                    ui.close();
                }
                ui.separator();
                if ui.button("Run exports").clicked() {
                    self.request_exports();
                    ui.close();
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    self.request_pending(Pending::Quit);
                    ui.close();
                }
            });
            ui.menu_button("Edit", |ui| {
                if menu_item(ui, self.doc.history.can_undo(), "Undo", UNDO).clicked() {
                    self.undo();
                    ui.close();
                }
                if menu_item(ui, self.doc.history.can_redo(), "Redo", REDO).clicked() {
                    self.redo();
                    ui.close();
                }
                // Copy and Delete act on the selection, Paste on what was copied: each is
                // greyed out while it has nothing to act on.
                let selected = !self.selection().is_empty();
                if menu_item(ui, selected, "Copy", COPY).clicked() {
                    let ids = self.selection();
                    self.copy(&ids);
                    ui.close();
                }
                if menu_item(ui, !self.clipboard.is_empty(), "Paste", PASTE).clicked() {
                    self.paste();
                    ui.close();
                }
                if menu_item(ui, selected, "Delete", DELETE).clicked() {
                    let ids = self.selection();
                    self.delete(&ids);
                    ui.close();
                }
                if menu_item(ui, true, "Frame all", FRAME_ALL).clicked() {
                    self.graph.request_frame_all();
                    ui.close();
                }
            });
            ui.separator();
            ui.label(self.doc.title());
        });
    }

    /// Offers to reload nodes whose input files changed on disk.
    fn changed_files_bar(&mut self, ui: &mut egui::Ui, stale: &[NodeId]) {
        ui.horizontal_wrapped(|ui| {
            let names: Vec<String> = stale
                .iter()
                .filter_map(|id| self.doc.net.node(*id))
                .map(|n| format!("\"{}\"", n.name))
                .collect();
            ui.colored_label(
                egui::Color32::from_rgb(230, 180, 80),
                format!("Files changed on disk: {}", names.join(", ")),
            );
            if ui.button("Reload").clicked() {
                self.reload_files();
            }
            if ui.button("Ignore").clicked() {
                self.ignored_stale.extend(stale.iter().copied());
            }
        });
    }

    /// Re-evaluates so nodes whose files changed read them again (their cache key includes
    /// the file's identity, so the evaluator re-runs exactly those and their downstream).
    pub fn reload_files(&mut self) {
        self.last_key = None;
        self.ignored_stale.clear();
        self.worker.stale.clear();
        self.say("reloading changed files", false);
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if self.worker.busy() {
                ui.spinner();
                ui.label("evaluating…");
                if ui.button("Cancel").clicked() {
                    self.worker.cancel();
                }
            } else if let Some(o) = &self.outcome {
                ui.weak(format!("evaluated in {:.1} ms", o.ms));
                let cancelled = o
                    .statuses
                    .values()
                    .any(|s| *s == NodeStatus::Failed("cancelled".into()));
                if cancelled && ui.button("Run again").clicked() {
                    self.last_key = None;
                }
            }
            ui.separator();
            if let Some(m) = &self.message {
                let c = if m.error {
                    egui::Color32::from_rgb(255, 110, 100)
                } else {
                    ui.visuals().text_color()
                };
                ui.colored_label(c, &m.text);
            }
        });
    }

    fn inspector(&mut self, ui: &mut egui::Ui) {
        let Some(id) = self.selected.filter(|id| self.doc.net.node(*id).is_some()) else {
            ui.weak("Select a node to edit its params.");
            return;
        };
        let Some(node) = self.doc.net.node(id).cloned() else {
            return;
        };
        ui.heading(&node.name);
        ui.horizontal(|ui| {
            ui.label("Name");
            let mut name = node.name.clone();
            if ui.text_edit_singleline(&mut name).changed() && !name.is_empty() {
                self.apply(
                    Edit::Rename {
                        id,
                        before: node.name.clone(),
                        after: name,
                    },
                    Some(Gesture::Rename(id)),
                );
            }
        });
        // Names are the handles of `--set` and of viewers' images: two nodes of one name run
        // here, but `voxflow run` stops where two viewers would write one image (review39).
        if let Some(other) = self
            .doc
            .net
            .nodes()
            .find(|n| n.id != id && n.name == node.name)
        {
            ui.colored_label(
                egui::Color32::from_rgb(230, 180, 80),
                format!(
                    "node {} is named \"{}\" too: `--set` cannot tell them apart, and two viewers \
                     of one name would write one image (`voxflow run` stops)",
                    other.id, node.name
                ),
            );
        }
        ui.small(format!("node {id} · {}", node.type_id));
        if let Some(m) = self.registry.get(&node.type_id) {
            ui.add(egui::Label::new(egui::RichText::new(m.info().doc).weak().small()).wrap());
        }
        if let Some(s) = self.status(id) {
            let (t, c) = match s {
                NodeStatus::Ready => ("ready".to_string(), egui::Color32::from_rgb(120, 210, 120)),
                NodeStatus::Failed(e) => (
                    format!("failed: {e}"),
                    egui::Color32::from_rgb(255, 110, 100),
                ),
                NodeStatus::Blocked(e) => (
                    format!("blocked: {e}"),
                    egui::Color32::from_rgb(230, 180, 80),
                ),
                NodeStatus::NotNeeded
                    if self.doc.net.sinks().contains(&id) && !is_viewer(&self.doc.net, id) =>
                {
                    (
                        "not needed by any viewer: File › Run exports runs it".into(),
                        egui::Color32::GRAY,
                    )
                }
                NodeStatus::NotNeeded => ("not needed by any viewer".into(), egui::Color32::GRAY),
            };
            ui.add(egui::Label::new(egui::RichText::new(t).color(c)).wrap());
        }
        self.report_ui(ui, id);
        let module = self.registry.get(&node.type_id).cloned();
        let (Some(module), None) = (module.clone(), node.placeholder()) else {
            let text = match (module, node.placeholder()) {
                (Some(m), Some(p)) => format!(
                    "Params of a newer voxflow (type_version {}; this one reads {}): this node \
                     is kept as it is, does not run, and is saved back unchanged.",
                    p.type_version,
                    m.info().type_version
                ),
                _ => "Unknown module type: this node is kept as it is and saved back unchanged."
                    .to_string(),
            };
            ui.colored_label(egui::Color32::from_rgb(230, 180, 80), text);
            self.placeholder_ui(ui, id, &node);
            return;
        };
        ui.separator();
        ui.strong("Inputs");
        self.inputs_ui(ui, id);
        ui.separator();
        ui.strong("Params");
        let err = self
            .param_error
            .as_ref()
            .filter(|(n, _)| *n == id)
            .map(|(_, e)| e.clone());
        // The length unit of the data this node works on: what the loaders upstream say
        // (`unit` in their info), when they agree and know it.
        let world_unit = {
            let units: BTreeSet<&str> = self
                .doc
                .net
                .upstream(id)
                .into_iter()
                .chain(std::iter::once(id))
                .filter_map(|n| self.last_infos.get(&n)?.get("unit")?.as_str())
                .collect();
            match units.into_iter().collect::<Vec<_>>()[..] {
                [u] if u != "unknown" => Some(u.to_string()),
                _ => None,
            }
        };
        // Widget ids per node: a text field's draft (inspector::text_ui) never reaches another
        // node's field of the same param.
        let out = ui
            .push_id(("params of node", id), |ui| {
                inspector::params_ui(
                    ui,
                    module.as_ref(),
                    node.params.as_ref(),
                    err.as_deref(),
                    self.last_infos.get(&id),
                    world_unit.as_deref(),
                )
            })
            .inner;
        if let Some((p, path)) = out.changed {
            // Applied, it also ends an earlier refusal's message (clear_stale_error).
            self.set_params(id, p, Some(Gesture::Param(id, path)));
        }
        if let Some(e) = out.invalid {
            self.say(format!("not applied: {e}"), true);
            self.param_error = Some((id, e));
        }
        if let Some(req) = out.browse {
            let cur = inspector::value_at(node.params.as_ref(), &req.path)
                .and_then(|v| v.as_str().map(PathBuf::from))
                .map(|p| {
                    if p.is_absolute() {
                        p
                    } else {
                        self.doc.base_dir.join(p)
                    }
                })
                .unwrap_or_else(|| self.doc.base_dir.clone());
            self.after_save = None;
            self.dialog = Some(FileDialog::new(
                Purpose::Param(id, req.path.clone()),
                "Choose a file",
                &cur,
                &req.extensions,
                req.save,
                req.folder,
            ));
        }
        if node.type_id == "color.colormap" {
            if let Some(p) = node.params_as::<ColormapParams>() {
                ui.separator();
                ui.strong("Transfer function");
                let hist = self
                    .outcome
                    .as_ref()
                    .and_then(|o| o.colormaps.get(&id))
                    .and_then(|(_, h)| h.clone());
                if let Some(newp) = tf_editor::tf_ui(ui, p, hist.as_deref(), &mut self.tf) {
                    self.set_params(
                        id,
                        Box::new(newp),
                        Some(Gesture::Param(id, "points".into())),
                    );
                }
            }
        }
        self.info_ui(ui, id);
        ui.separator();
        if ui.button("Delete node").clicked() {
            self.delete(&[id]);
        }
    }

    /// A placeholder's params as they stand in the file, the known type an unknown one most
    /// likely misspells with a button that makes the node that type (its params and links
    /// kept, one undo step), and Delete: a typo had left only delete, add and retype, with the
    /// hint in the status bar alone (review39).
    fn placeholder_ui(&mut self, ui: &mut egui::Ui, id: NodeId, node: &crate::graph::Node) {
        let Some(p) = node.placeholder().cloned() else {
            return;
        };
        ui.separator();
        ui.strong("Params (as saved)");
        ui.add(egui::Label::new(egui::RichText::new(&p.text).monospace().small()).wrap());
        if self.registry.get(&node.type_id).is_none() {
            let known: Vec<&str> = self.registry.type_ids().collect();
            if let Some(k) = crate::project::near_type(&node.type_id, &known).map(str::to_string) {
                ui.label(format!("Did you mean \"{k}\"?"));
                if ui.button(format!("Make it {k}")).clicked() {
                    self.retype(id, &k);
                }
            }
        }
        ui.separator();
        if ui.button("Delete node").clicked() {
            self.delete(&[id]);
        }
    }

    /// Makes placeholder `id` a node of the known type `type_id`, its params read from the
    /// saved text (migrated from its type_version) and its links kept, as one undo step; the
    /// status bar says why when they do not fit.
    pub fn retype(&mut self, id: NodeId, type_id: &str) -> bool {
        let (Some(node), Some(module)) = (
            self.doc.net.node(id).cloned(),
            self.registry.get(type_id).cloned(),
        ) else {
            return false;
        };
        let Some(p) = node.placeholder().cloned() else {
            return false;
        };
        let current = module.info().type_version;
        let text = if p.type_version == current {
            Ok(p.text.clone())
        } else {
            module.migrate(p.type_version, &p.text)
        };
        let params = text.and_then(|t| {
            let params = module.parse_params(&t).map_err(|e| e.to_string())?;
            params.validate().map_err(|e| e.to_string())?;
            Ok(params)
        });
        let params = match params {
            Ok(params) => params,
            Err(e) => {
                self.say(
                    format!("cannot make node {id} a {type_id}: its params: {e}"),
                    true,
                );
                return false;
            }
        };
        let Some(remove) = Edit::remove_node(&self.doc.net, id) else {
            return false;
        };
        let links: Vec<Link> = self
            .doc
            .net
            .links()
            .filter(|l| l.from.0 == id || l.to.0 == id)
            .cloned()
            .collect();
        let mut edits = vec![
            remove,
            Edit::AddNode(NodeSnapshot {
                id,
                type_id: type_id.to_string(),
                name: node.name.clone(),
                params,
                pos: node.pos,
            }),
        ];
        edits.extend(links.into_iter().map(Edit::Connect));
        if self.apply(Edit::Batch(edits), None) {
            self.say(
                format!("node {id} \"{}\" is now a {type_id}", node.name),
                false,
            );
            true
        } else {
            false
        }
    }

    /// The node's last run: time and runs, and its notes, as in `report.json`.
    fn report_ui(&self, ui: &mut egui::Ui, id: NodeId) {
        let Some(o) = &self.outcome else {
            return;
        };
        if let Some(st) = o.stats.get(&id).filter(|st| st.runs > 0) {
            ui.small(format!(
                "last run {:.1} ms · {} run{}",
                st.last_ms,
                st.runs,
                if st.runs == 1 { "" } else { "s" }
            ));
        }
        for n in o.notes.get(&id).into_iter().flatten() {
            ui.add(egui::Label::new(egui::RichText::new(format!("note: {n}")).weak()).wrap());
        }
    }

    /// What the node measured (its info, as in `report.json`): below the params, which are
    /// what a user came to the inspector for (a loader's dozen info lines had pushed them
    /// down out of sight).
    fn info_ui(&self, ui: &mut egui::Ui, id: NodeId) {
        let Some(o) = &self.outcome else {
            return;
        };
        if let Some(info) = o.infos.get(&id) {
            egui::CollapsingHeader::new("Info")
                .id_salt(("info", id))
                .default_open(true)
                .show(ui, |ui| {
                    for (k, v) in info {
                        ui.label(format!("{k}: {}", info_value(v)));
                    }
                });
        }
    }

    /// Connections of each input, with a picker of outputs to connect from.
    fn inputs_ui(&mut self, ui: &mut egui::Ui, id: NodeId) {
        let Some(info) = self
            .doc
            .net
            .node(id)
            .and_then(|n| self.registry.get(&n.type_id))
            .map(|m| m.info().clone())
        else {
            return;
        };
        if info.inputs.is_empty() {
            ui.weak("none");
        }
        let mut action: Option<Result<Link, Link>> = None;
        for port in &info.inputs {
            ui.horizontal_wrapped(|ui| {
                ui.label(format!("{} ({})", port.name, port.ty.name()));
                for l in self.doc.net.links_into(id, port.name) {
                    let src = self.doc.net.node(l.from.0).map_or("?", |n| n.name.as_str());
                    if ui
                        .small_button(format!("{src}.{} ✖", l.from.1))
                        .on_hover_text("disconnect")
                        .clicked()
                    {
                        action = Some(Err(l.clone()));
                    }
                }
                // A combo box is not wrapped by the row (it lays itself out as a block): put
                // it on the next line when it would overflow (a slice's colormap row had
                // widened the side panel from 290 to 390 px).
                let text = format!("connect {}", port.name);
                let need = ui.fonts_mut(|f| {
                    f.layout_no_wrap(text.clone(), egui::FontId::default(), egui::Color32::WHITE)
                        .size()
                        .x
                }) + 3.0 * ui.spacing().button_padding.x
                    + ui.spacing().icon_width;
                // (A wrapping row's available width is the whole row's.)
                if ui.max_rect().right() - ui.cursor().min.x < need {
                    ui.end_row();
                }
                // The picker lists what can be linked: not the links this input has, and the
                // nodes downstream of this one greyed out (a link from them makes a cycle).
                let downstream = self.doc.net.downstream(id);
                let existing: Vec<Link> = self.doc.net.links_into(id, port.name).cloned().collect();
                egui::ComboBox::from_id_salt(("connect", id, port.name))
                    .selected_text(text)
                    .show_ui(ui, |ui| {
                        // With nothing that fits, say so rather than list only grey entries
                        // (review39: the scene picker of a viewer with every slice linked).
                        let fits = self.doc.net.nodes().filter(|n| n.id != id).any(|n| {
                            self.registry.get(&n.type_id).is_some_and(|m| {
                                !downstream.contains(&n.id)
                                    && m.info().outputs.iter().any(|o| {
                                        o.ty == port.ty
                                            && !existing
                                                .iter()
                                                .any(|l| l.from.0 == n.id && l.from.1 == o.name)
                                    })
                            })
                        });
                        if !fits {
                            ui.weak(format!(
                                "no other {} output to link here: add a module that makes one \
                                 (Modules); other outputs are listed with their types",
                                port.ty.name()
                            ));
                        }
                        for n in self.doc.net.nodes().filter(|n| n.id != id) {
                            let Some(m) = self.registry.get(&n.type_id) else {
                                continue;
                            };
                            let cycle = downstream.contains(&n.id);
                            for o in &m.info().outputs {
                                if existing.iter().any(|l| l.from.0 == n.id && l.from.1 == o.name)
                                {
                                    continue;
                                }
                                let label = if o.ty == port.ty {
                                    format!("{}.{}", n.name, o.name)
                                } else {
                                    format!("{}.{} ({})", n.name, o.name, o.ty.name())
                                };
                                let text = if o.ty == port.ty {
                                    egui::RichText::new(label)
                                } else {
                                    egui::RichText::new(label).weak()
                                };
                                let r = ui.add_enabled(
                                    !cycle,
                                    egui::Button::selectable(false, text),
                                );
                                let r = if cycle {
                                    r.on_disabled_hover_text(format!(
                                        "\"{}\" is fed by this node: linking it here would make a cycle",
                                        n.name
                                    ))
                                } else {
                                    r
                                };
                                if r.clicked() {
                                    action = Some(Ok(Link {
                                        from: (n.id, o.name.to_string()),
                                        to: (id, port.name.to_string()),
                                    }));
                                }
                            }
                        }
                    });
            });
        }
        match action {
            Some(Ok(link)) => {
                let _ = self.connect(link);
            }
            Some(Err(link)) => {
                self.apply(Edit::Disconnect(link), None);
            }
            None => {}
        }
    }

    /// Why viewer `id` shows nothing, or only part of its scene, written on the viewer itself:
    /// a failed or blocked input, or nothing connected (a pasted viewer had been only blank).
    pub fn viewer_note(&self, id: NodeId) -> Option<String> {
        match self.viewer_status(id) {
            Some(NodeStatus::Failed(e)) => Some(e),
            Some(NodeStatus::Blocked(e)) => Some(format!("blocked: {e}")),
            _ if self.doc.net.links_into(id, "scene").next().is_none() => Some(
                "nothing to show: connect a scene output (a slice, surface or volume render) \
                 to this viewer's scene input"
                    .to_string(),
            ),
            _ => None,
        }
    }

    fn viewer_panel(&mut self, ui: &mut egui::Ui) {
        // The panel keeps the width it has: a resizable panel takes its content's width, so
        // an image drawn narrow for a frame (a size typed digit by digit passes through 8 ×
        // 300) had shrunk it for good (review39: an 800×300 image then drawn at 260×96).
        ui.set_min_width(ui.available_width());
        let viewers: Vec<(NodeId, String, ViewerParams)> = self
            .doc
            .net
            .nodes()
            .filter(|n| n.type_id == "view.viewer")
            .filter_map(|n| Some((n.id, n.name.clone(), n.params_as::<ViewerParams>()?.clone())))
            .collect();
        let ids: BTreeSet<NodeId> = viewers.iter().map(|v| v.0).collect();
        self.viewers
            .retain(self.gpu.as_ref(), |id| ids.contains(&id));
        self.viewer_rects.retain(|id, _| ids.contains(id));
        if viewers.is_empty() {
            ui.weak("No viewer in this network: add one from the palette (view · Viewer).");
            return;
        }
        let n = viewers.len() as f32;
        let each = (ui.available_height() / n - 8.0).max(120.0);
        let mut edit = None;
        for (id, name, params) in viewers {
            let items = self
                .outcome
                .as_ref()
                .and_then(|o| o.scenes.get(&id).cloned())
                .unwrap_or_default();
            let tex = match &self.gpu {
                Some(g) => self.viewers.update(g, id, &params, &items),
                None => None,
            };
            let err = self.viewer_note(id);
            ui.allocate_ui(egui::vec2(ui.available_width(), each), |ui| {
                let (e, rect) =
                    viewers::viewer_ui(ui, id, &name, &params, &items, tex, err.as_deref());
                if e.is_some() {
                    edit = e;
                }
                self.viewer_rects.insert(id, rect);
            });
        }
        if let Some(e) = edit {
            if let Some(p) = self
                .doc
                .net
                .node(e.viewer)
                .and_then(|n| n.params_as::<ViewerParams>())
            {
                let newp = ViewerParams {
                    camera: e.camera,
                    ..p.clone()
                };
                let g = e.dragging.then_some(Gesture::Camera(e.viewer));
                self.set_params(e.viewer, Box::new(newp), g);
            }
        }
    }

    fn dialogs(&mut self, ctx: &egui::Context) {
        if let Some(mut d) = self.dialog.take() {
            match d.show(ctx) {
                Answer::Pending => self.dialog = Some(d),
                Answer::Cancelled => self.after_save = None,
                Answer::Chosen(p) => match d.purpose.clone() {
                    Purpose::OpenProject => {
                        self.open(&p);
                    }
                    Purpose::SaveProject => {
                        // A save that fails (a folder that does not exist or cannot be
                        // written) keeps the dialog open with the reason, to choose again.
                        if !self.save_as(&p) {
                            let why = self
                                .message
                                .as_ref()
                                .map_or_else(String::new, |m| m.text.clone());
                            d.set_error(why);
                            self.dialog = Some(d);
                        } else if let Some(then) = self.after_save.take() {
                            // The New, Open or Quit this save was asked for.
                            self.do_pending(then);
                        }
                    }
                    Purpose::Param(id, path) => self.set_path_param(id, &path, &p),
                },
            }
        }
        if let Some(p) = self.confirm.clone() {
            let choice = choice_modal(
                ctx,
                "voxflow-unsaved",
                "Unsaved changes",
                &format!("{} has unsaved changes.", self.doc.name),
                &["Save", "Discard", "Cancel"],
            );
            match choice {
                Some(0) => {
                    self.confirm = None;
                    match self.doc.path.clone() {
                        Some(path) if self.doc.changed_on_disk() => {
                            self.overwrite_confirm = Some(path);
                            self.after_save = Some(p);
                        }
                        Some(path) => {
                            if self.save_as(&path) {
                                self.do_pending(p);
                            }
                        }
                        None => {
                            // An untitled project: Save As first, then what asked.
                            self.open_dialog(Purpose::SaveProject);
                            self.after_save = Some(p);
                        }
                    }
                }
                Some(1) => {
                    self.confirm = None;
                    self.do_pending(p);
                }
                Some(_) => self.confirm = None,
                None => {}
            }
        }
        if let Some(path) = self.overwrite_confirm.clone() {
            let choice = choice_modal(
                ctx,
                "voxflow-changed-on-disk",
                "The file changed on disk",
                &format!(
                    "{} was changed by another program since it was opened here. Saving \
                     would overwrite those changes.",
                    path.display()
                ),
                &["Overwrite", "Reload from disk", "Cancel"],
            );
            match choice {
                Some(0) => {
                    self.overwrite_confirm = None;
                    // A Quit (or New, Open) that asked for this save goes on once it is saved.
                    let then = self.after_save.take();
                    if self.save_as(&path) {
                        if let Some(p) = then {
                            self.do_pending(p);
                        }
                    }
                }
                Some(1) => {
                    // The file's version is shown; what asked for the save does not go on.
                    self.overwrite_confirm = None;
                    self.after_save = None;
                    self.open(&path);
                }
                Some(_) => {
                    self.overwrite_confirm = None;
                    self.after_save = None;
                    self.say("not saved: the file changed on disk", false);
                }
                None => {}
            }
        }
        if let Some(e) = self.load_error.clone() {
            let mut close = false;
            egui::Window::new("Could not open the project")
                .collapsible(false)
                .show(ctx, |ui| {
                    ui.add(egui::Label::new(egui::RichText::new(&e).monospace()).wrap());
                    if ui.button("OK").clicked() {
                        close = true;
                    }
                });
            if close {
                self.load_error = None;
            }
        }
    }

    /// Stores a chosen file in a path param, relative to the project folder ([`relative_to`]).
    fn set_path_param(&mut self, id: NodeId, path: &str, file: &Path) {
        let base =
            std::fs::canonicalize(&self.doc.base_dir).unwrap_or_else(|_| self.doc.base_dir.clone());
        let shown = relative_to(&base, file);
        let Some(node) = self.doc.net.node(id).filter(|n| n.placeholder().is_none()) else {
            return;
        };
        let Some(module) = self.registry.get(&node.type_id).cloned() else {
            return;
        };
        let value = serde_json::Value::String(shown.display().to_string());
        match inspector::with_value(module.as_ref(), node.params.as_ref(), path, value) {
            Ok(p) => {
                self.set_params(id, p, None);
            }
            Err(e) => {
                self.say(format!("not applied: {e}"), true);
                self.param_error = Some((id, e));
            }
        }
    }

    /// One frame of the whole UI (eframe calls it through [`eframe::App::ui`]).
    pub fn frame(&mut self, ui: &mut egui::Ui) {
        let t0 = std::time::Instant::now();
        let ctx = ui.ctx().clone();
        self.poll_worker();
        self.shortcuts(&ctx);
        // A rejected value's error belongs to the node it was typed into, while it is shown
        // (in the inspector and the status bar).
        if self
            .param_error
            .as_ref()
            .is_some_and(|(n, _)| self.selected != Some(*n))
        {
            self.param_error = None;
            if self
                .message
                .as_ref()
                .is_some_and(|m| m.error && m.text.starts_with("not applied"))
            {
                self.message = None;
            }
        }
        if let Some(text) = self.to_clipboard.take() {
            ctx.copy_text(text);
        }
        // Close: ask first when there are unsaved changes.
        if ctx.input(|i| i.viewport().close_requested()) && !self.allow_close && self.doc.is_dirty()
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.confirm = Some(Pending::Quit);
        }
        if self.allow_close {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        let stale: Vec<NodeId> = self
            .worker
            .stale
            .iter()
            .copied()
            .filter(|id| !self.ignored_stale.contains(id))
            .collect();
        if !stale.is_empty() {
            egui::Panel::top("changed-files").show(ui, |ui| self.changed_files_bar(ui, &stale));
        }
        // The side panels take at most a share of the window, so the graph between them is
        // never squeezed out (a small window, or a wide inspector row, had hidden it, and
        // the panels kept their squeezed widths when the window grew back).
        let width = ui.available_width();
        egui::Panel::left("side")
            .default_size(290.0)
            .size_range(160.0_f32.min(width * 0.3)..=(width * 0.35).max(160.0))
            .resizable(true)
            .show(ui, |ui| {
                // The palette's list takes up to 45 % of the panel's height (the whole list on
                // a tall window; a fixed 260 px had cut its last row off at 1600×1000), the
                // inspector the rest.
                let list = (ui.available_height() * 0.45 - 40.0).max(100.0);
                egui::CollapsingHeader::new("Modules")
                    .default_open(true)
                    .show(ui, |ui| {
                        if let Some(t) =
                            palette::panel(ui, &self.registry, &mut self.palette_search, list)
                        {
                            self.add_node(&t, None);
                        }
                    });
                ui.separator();
                // The inspector takes the panel's width and never sets it: a row wider than
                // the panel had widened it on every selection (280 → 448 px), pushing the
                // graph aside.
                egui::ScrollArea::vertical()
                    .id_salt("inspector-scroll")
                    .auto_shrink([false, true])
                    .show(ui, |ui| {
                        ui.set_max_width(ui.available_width());
                        inspector::set_right_edge(ui);
                        self.inspector(ui)
                    });
            });
        egui::Panel::right("viewers")
            .default_size(470.0)
            .size_range(200.0_f32.min(width * 0.3)..=(width * 0.4).max(200.0))
            .resizable(true)
            .show(ui, |ui| self.viewer_panel(ui));
        egui::CentralPanel::default().show(ui, |ui| {
            let badges = self.badges();
            let actions = self.graph.show(ui, &self.doc.net, &badges, self.selected);
            self.box_selection = self.graph.selected(ui);
            for a in actions {
                match a {
                    ViewAction::Edit(e, g) => {
                        self.apply(e, g);
                    }
                    ViewAction::Connect(l) => {
                        let _ = self.connect(l);
                    }
                    ViewAction::Add(t, pos) => {
                        self.selected = None;
                        self.add_node(&t, Some(pos));
                    }
                    ViewAction::Delete(ids) => self.delete(&ids),
                    ViewAction::Copy(ids) => self.copy(&ids),
                    ViewAction::Select(id) => {
                        if self.selected != Some(id) {
                            self.selected = Some(id);
                            self.param_error = None;
                        }
                    }
                }
            }
        });
        self.dialogs(&ctx);
        // One undo step per drag: the gesture ends when no button is held and no text field
        // has the keyboard.
        if !ctx.input(|i| i.pointer.any_down()) && !ctx.egui_wants_keyboard_input() {
            self.doc.history.end_gesture();
        }
        self.maybe_request();
        let title = self.doc.title();
        if title != self.title_sent {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title_sent = title;
        }
        if self.worker.busy() || !self.inflight.is_empty() {
            ctx.request_repaint_after(std::time::Duration::from_millis(50));
        }
        self.frame_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
    }
}

/// Whether a display to open a window on is configured.
pub fn has_display() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()))
}

/// Runs the editor in a window; returns the process exit code.
pub fn run(project: Option<PathBuf>) -> i32 {
    if !has_display() {
        eprintln!(
            "voxflow: no display to open the editor on (neither DISPLAY nor WAYLAND_DISPLAY is set).\n\
             Run a project headless instead: voxflow run PROJECT.ron"
        );
        return 1;
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("voxflow"),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: egui_wgpu::WgpuConfiguration {
            wgpu_setup: wgpu_setup(),
            ..Default::default()
        },
        ..Default::default()
    };
    let opts = Options {
        project,
        config_dir: config::config_dir(),
        ignore_recent: false,
    };
    match eframe::run_native(
        "voxflow",
        options,
        Box::new(move |cc| Ok(Box::new(EditorApp::new(cc, opts)))),
    ) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!(
                "voxflow: could not open the editor window: {}\n\
                 Run a project headless instead: voxflow run PROJECT.ron",
                without_source_location(&e.to_string())
            );
            1
        }
    }
}

/// An error message without the source location winit puts in its OS errors (`os error at
/// /root/.cargo/registry/src/…/linux/mod.rs:788: Failed to open …`): a user is told what
/// failed, not where in a dependency.
fn without_source_location(msg: &str) -> String {
    let mut out = msg.to_string();
    while let Some(at) = out.find(" at /") {
        let rest = &out[at + 4..];
        // The location ends at `.rs:LINE:` (or `.rs:LINE:COL:`).
        let Some(rs) = rest.find(".rs:") else { break };
        let after = &rest[rs + 4..];
        let digits = after.len()
            - after
                .trim_start_matches(|c: char| c.is_ascii_digit() || c == ':')
                .len();
        if digits == 0 || rest[..rs].contains(' ') {
            break;
        }
        let end = at + 4 + rs + 4 + digits;
        out.replace_range(at..end, ":");
    }
    out
}

/// A node-info value as the inspector shows it: integers as they are, other numbers to about
/// five significant digits, strings without quotes, the rest as compact JSON.
fn info_value(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) if n.is_u64() || n.is_i64() => n.to_string(),
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(x) if x == 0.0 || (1e-3..1e6).contains(&x.abs()) => {
                let s = format!("{x:.5}");
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            }
            Some(x) => format!("{x:.4e}"),
            None => n.to_string(),
        },
        serde_json::Value::String(s) => s.clone(),
        // A range or a list: each number as above ([7.1227e-7, 1] rather than
        // [7.122710030671442e-7,0.9999999403953552]).
        serde_json::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(info_value).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod info_value_tests {
    #[test]
    fn numbers_in_lists_are_shown_as_single_numbers_are() {
        let v = serde_json::json!([7.122710030671442e-7, 0.9999999403953552, 3, "a"]);
        assert_eq!(super::info_value(&v), "[7.1227e-7, 1, 3, a]");
        assert_eq!(
            super::info_value(&serde_json::json!([[0.5, 2.0]])),
            "[[0.5, 2]]"
        );
    }
}

/// A modal question: `heading`, `text` and a row of `buttons`; the index of the one clicked
/// this frame.
fn choice_modal(
    ctx: &egui::Context,
    id: &str,
    heading: &str,
    text: &str,
    buttons: &[&str],
) -> Option<usize> {
    let mut choice = None;
    egui::Modal::new(egui::Id::new(id)).show(ctx, |ui| {
        ui.heading(heading);
        ui.label(text);
        ui.horizontal(|ui| {
            for (i, b) in buttons.iter().enumerate() {
                if ui.button(*b).clicked() {
                    choice = Some(i);
                }
            }
        });
    });
    choice
}

/// The status bar's line after File → Run exports: how many sinks ran, or the first that
/// failed and why (the exports had run without a word in the status bar).
/// The status line of File › Run exports: what was written, and where relative paths went
/// (`dir`; the line had said only "3 written", review39).
fn export_report(net: &Network, o: &Outcome, sinks: &[NodeId], dir: &Path) -> (String, bool) {
    if sinks.is_empty() {
        return ("run exports: this project has no exports".into(), false);
    }
    let failed: Vec<String> = sinks
        .iter()
        .filter_map(|id| match o.statuses.get(id) {
            Some(NodeStatus::Ready) => None,
            Some(NodeStatus::Failed(e) | NodeStatus::Blocked(e)) => Some((id, e.clone())),
            _ => Some((id, "did not run".to_string())),
        })
        .map(|(id, e)| {
            let name = net
                .node(*id)
                .map_or(String::new(), |n| format!(" \"{}\"", n.name));
            format!("node {id}{name}: {e}")
        })
        .collect();
    if failed.is_empty() {
        (
            format!(
                "run exports: {} written (relative paths into {})",
                sinks.len(),
                dir.display()
            ),
            false,
        )
    } else {
        (
            format!(
                "run exports: {} of {} failed; {}",
                failed.len(),
                sinks.len(),
                failed.join("; ")
            ),
            true,
        )
    }
}

/// The offset, 40 px right and 40 px down or further down in steps of a node's height, at
/// which nodes at `positions` overlap no node of `net`: a pasted node had landed on top of
/// an existing one (review28, review39). The pasted nodes keep their layout.
fn paste_offset(net: &Network, positions: &[[f32; 2]]) -> [f32; 2] {
    const W: f32 = 200.0;
    const H: f32 = 90.0;
    let clear = |d: [f32; 2]| {
        positions.iter().all(|p| {
            net.nodes()
                .all(|n| (n.pos[0] - p[0] - d[0]).abs() >= W || (n.pos[1] - p[1] - d[1]).abs() >= H)
        })
    };
    (0..200)
        .map(|k| [40.0, 40.0 + H * k as f32])
        .find(|&d| clear(d))
        .unwrap_or([40.0, 40.0])
}

/// The first place at or below `start` (in steps of a node's height) that no node of `net`
/// occupies: a node added from the palette had landed on top of an existing one.
fn free_spot(net: &Network, start: [f32; 2]) -> [f32; 2] {
    const W: f32 = 200.0;
    const H: f32 = 90.0;
    let taken = |p: [f32; 2]| {
        net.nodes()
            .any(|n| (n.pos[0] - p[0]).abs() < W && (n.pos[1] - p[1]).abs() < H)
    };
    (0..200)
        .map(|k| [start[0], start[1] + H * k as f32])
        .find(|&p| !taken(p))
        .unwrap_or(start)
}

/// A free spot for a new node inside `area` (model coordinates, `[x0, y0, x1, y1]`): the
/// first that no node overlaps, column by column from the left; below the area's first
/// column when every spot in it is taken.
fn free_spot_in(net: &Network, area: [f32; 4]) -> [f32; 2] {
    const W: f32 = 200.0;
    const H: f32 = 90.0;
    const MARGIN: f32 = 20.0;
    let [x0, y0, x1, y1] = area;
    let taken = |p: [f32; 2]| {
        net.nodes()
            .any(|n| (n.pos[0] - p[0]).abs() < W && (n.pos[1] - p[1]).abs() < H)
    };
    let columns = (((x1 - x0 - 2.0 * MARGIN) / (W + 40.0)).floor() as usize).clamp(1, 50);
    let rows = (((y1 - y0 - 2.0 * MARGIN) / H).floor() as usize).clamp(1, 50);
    (0..columns)
        .flat_map(|c| (0..rows).map(move |r| (c, r)))
        .map(|(c, r)| {
            [
                x0 + MARGIN + (W + 40.0) * c as f32,
                y0 + MARGIN + H * r as f32,
            ]
        })
        .map(|p| [p[0].round(), p[1].round()])
        .find(|&p| !taken(p))
        .unwrap_or_else(|| free_spot(net, [(x0 + MARGIN).round(), (y0 + MARGIN).round()]))
}

/// `file` relative to the folder `base`, with `..` steps where it lies beside it (the
/// projects in `projects/` read `../shared/data/…` so), or as it is when the two share no
/// folder below the root (an absolute path had been stored for every file outside the
/// project's folder, and the project broke when both moved together).
/// `d` as the OS resolves it (itself when it cannot be).
fn canonical(d: &Path) -> PathBuf {
    std::fs::canonicalize(d).unwrap_or_else(|_| d.to_path_buf())
}

/// `params` of a node of type `type_id` with each relative input path (a `Path` param that is
/// read, not saved) rewritten from the folder `old` to name the same file from `new` (both
/// canonical); `None` when none changes.
fn rebase_params(
    registry: &Registry,
    type_id: &str,
    params: &dyn crate::graph::Params,
    old: &Path,
    new: &Path,
) -> Option<Box<dyn crate::graph::Params>> {
    let module = registry.get(type_id)?;
    let mut out = params.clone_box();
    let mut changed = false;
    for m in module.param_meta() {
        if !matches!(m.kind, crate::graph::ParamKind::Path { save: false, .. }) {
            continue;
        }
        let Some(serde_json::Value::String(p)) = inspector::value_at(out.as_ref(), m.path) else {
            continue;
        };
        if p.trim().is_empty() || Path::new(&p).is_absolute() {
            continue;
        }
        let file = old.join(&p);
        let file = std::fs::canonicalize(&file).unwrap_or(file);
        let moved = relative_to(new, &file).display().to_string();
        if moved == p {
            continue;
        }
        if let Ok(q) = inspector::with_value(
            module.as_ref(),
            out.as_ref(),
            m.path,
            serde_json::Value::String(moved),
        ) {
            out = q;
            changed = true;
        }
    }
    changed.then_some(out)
}

fn relative_to(base: &Path, file: &Path) -> PathBuf {
    use std::path::Component;
    let b: Vec<Component> = base.components().collect();
    let f: Vec<Component> = file.components().collect();
    let common = b.iter().zip(&f).take_while(|(x, y)| x == y).count();
    let shares_a_folder = f[..common]
        .iter()
        .any(|c| matches!(c, Component::Normal(_)));
    if !file.is_absolute() || !base.is_absolute() || !shares_a_folder {
        return file.to_path_buf();
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &f[common..] {
        out.push(c.as_os_str());
    }
    out
}

#[cfg(test)]
mod placement_tests {
    use super::*;

    #[test]
    fn window_errors_lose_the_dependency_s_source_location() {
        let winit = "winit EventLoopError: os error at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/winit-0.30.13/src/platform_impl/linux/mod.rs:788: Failed to open connection to X server";
        assert_eq!(
            without_source_location(winit),
            "winit EventLoopError: os error: Failed to open connection to X server"
        );
        // Text that only looks a little like a location is kept.
        for keep in ["no adapter at all", "looked at /tmp/x.ron: not found"] {
            assert_eq!(without_source_location(keep), keep);
        }
    }

    #[test]
    fn chosen_files_are_stored_relative_to_the_project() {
        let p = |s: &str| Path::new(s).to_path_buf();
        assert_eq!(
            relative_to(&p("/w/r/projects"), &p("/w/r/projects/a.nii")),
            p("a.nii")
        );
        assert_eq!(
            relative_to(&p("/w/r/projects"), &p("/w/shared/data/m.nii.gz")),
            p("../../shared/data/m.nii.gz")
        );
        assert_eq!(relative_to(&p("/w/r"), &p("/tmp/x.nii")), p("/tmp/x.nii"));
    }

    #[test]
    fn a_new_node_goes_below_the_nodes_in_its_way() {
        let reg = Arc::new(Registry::builtin());
        let mut net = Network::new(reg.clone());
        let m = reg.get("source.analytic").unwrap();
        for (id, pos) in [(1, [280.0, 40.0]), (2, [300.0, 120.0])] {
            net.insert_node(
                id,
                "source.analytic",
                &format!("n{id}"),
                m.default_params(),
                pos,
            )
            .unwrap();
        }
        // Both nodes are in the way at x 280; the first free place is two rows down.
        assert_eq!(free_spot(&net, [280.0, 40.0]), [280.0, 220.0]);
        // Pasted beside themselves, two nodes move down together until neither overlaps.
        let d = paste_offset(&net, &[[240.0, 0.0], [240.0, 90.0]]);
        assert!(d[0] == 40.0 && d[1] >= 40.0, "{d:?}");
        for p in [[240.0, 0.0], [240.0, 90.0]] {
            assert!(net.nodes().all(|n| (n.pos[0] - p[0] - d[0]).abs() >= 200.0
                || (n.pos[1] - p[1] - d[1]).abs() >= 90.0));
        }
        assert_eq!(free_spot(&net, [600.0, 40.0]), [600.0, 40.0]);
    }
}
