//! A small in-app file browser (a modal window): works without a desktop portal, so also
//! under Xvfb and in tests. Lists folders first, then files filtered by extension; a typed
//! name or path is accepted as is (Save As, or a path the user knows).

use std::path::{Path, PathBuf};

use egui::Ui;

/// What the dialog is for; the app acts on the answer.
#[derive(Clone, Debug, PartialEq)]
pub enum Purpose {
    OpenProject,
    SaveProject,
    /// A path param of a node (node id, JSON path).
    Param(crate::graph::NodeId, String),
}

/// An open file dialog.
pub struct FileDialog {
    pub purpose: Purpose,
    pub title: String,
    dir: PathBuf,
    /// The name / path field.
    pub name: String,
    extensions: Vec<String>,
    save: bool,
    folder: bool,
    entries: Vec<(String, bool)>,
    error: Option<String>,
}

/// The dialog's answer this frame.
pub enum Answer {
    Pending,
    Cancelled,
    Chosen(PathBuf),
}

impl FileDialog {
    pub fn new(
        purpose: Purpose,
        title: &str,
        start: &Path,
        extensions: &[&str],
        save: bool,
        folder: bool,
    ) -> Self {
        let (dir, name) = if start.is_dir() {
            (start.to_path_buf(), String::new())
        } else {
            (
                start
                    .parent()
                    .filter(|p| p.is_dir())
                    .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
                start
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            )
        };
        let mut d = FileDialog {
            purpose,
            title: title.to_string(),
            dir: std::fs::canonicalize(&dir).unwrap_or(dir),
            name,
            extensions: extensions.iter().map(|e| e.to_lowercase()).collect(),
            save,
            folder,
            entries: vec![],
            error: None,
        };
        d.refresh();
        d
    }

    fn refresh(&mut self) {
        self.entries.clear();
        self.error = None;
        match std::fs::read_dir(&self.dir) {
            Ok(rd) => {
                for e in rd.flatten() {
                    let name = e.file_name().to_string_lossy().into_owned();
                    if name.starts_with('.') {
                        continue;
                    }
                    let is_dir = e.path().is_dir();
                    if is_dir || self.accepts(&name) {
                        self.entries.push((name, is_dir));
                    }
                }
                self.entries
                    .sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
            }
            Err(e) => self.error = Some(format!("{}: {e}", self.dir.display())),
        }
    }

    fn accepts(&self, name: &str) -> bool {
        let lower = name.to_lowercase();
        self.extensions.is_empty()
            || self
                .extensions
                .iter()
                .any(|e| lower.ends_with(&format!(".{}", e.trim_start_matches('.'))))
    }

    /// The path the name field designates (relative names resolve against the folder).
    pub fn chosen_path(&self) -> PathBuf {
        let p = PathBuf::from(self.name.trim());
        if p.is_absolute() {
            p
        } else {
            self.dir.join(p)
        }
    }

    /// The folder shown.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Shows `e` in the dialog (a save that failed: the dialog stays open to choose again).
    pub fn set_error(&mut self, e: String) {
        self.error = Some(e);
    }

    /// Creates the folder the name field names, inside the folder shown, and enters it.
    fn new_folder(&mut self) {
        let name = self.name.trim();
        if name.is_empty() {
            self.error = Some("type the new folder's name in Name first".into());
            return;
        }
        let p = self.chosen_path();
        match std::fs::create_dir(&p) {
            Ok(()) => {
                self.dir = p;
                self.name.clear();
                self.refresh();
            }
            Err(e) => self.error = Some(format!("could not create {}: {e}", p.display())),
        }
    }

    /// Shows the dialog as a window.
    pub fn show(&mut self, ctx: &egui::Context) -> Answer {
        let mut answer = Answer::Pending;
        let mut open = true;
        egui::Window::new(self.title.clone())
            .id(egui::Id::new("voxflow-file-dialog"))
            .collapsible(false)
            .open(&mut open)
            .default_size([480.0, 420.0])
            .show(ctx, |ui| answer = self.body(ui));
        if !open {
            return Answer::Cancelled;
        }
        answer
    }

    fn body(&mut self, ui: &mut Ui) -> Answer {
        let mut answer = Answer::Pending;
        ui.horizontal(|ui| {
            if ui.button("⬆ Up").clicked() {
                if let Some(p) = self.dir.parent() {
                    self.dir = p.to_path_buf();
                    self.refresh();
                }
            }
            ui.label(self.dir.display().to_string());
        });
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::from_rgb(255, 110, 100), e);
        }
        let mut go: Option<PathBuf> = None;
        egui::ScrollArea::vertical()
            .max_height(280.0)
            .auto_shrink([false, false])
            .show(ui, |ui| {
                for (name, is_dir) in &self.entries {
                    let label = if *is_dir {
                        format!("📁 {name}")
                    } else {
                        name.clone()
                    };
                    let r = ui.selectable_label(self.name == *name, label);
                    if r.clicked() {
                        if *is_dir && !self.folder {
                            go = Some(self.dir.join(name));
                        } else {
                            self.name = name.clone();
                        }
                    }
                    if r.double_clicked() && !*is_dir {
                        self.name = name.clone();
                        answer = Answer::Chosen(self.chosen_path());
                    }
                }
            });
        if let Some(d) = go {
            self.dir = d;
            // Saving, the name typed is the file's, wherever it goes (review39: entering a
            // folder had cleared it).
            if !self.save {
                self.name.clear();
            }
            self.refresh();
        }
        let mut entered = false;
        ui.horizontal(|ui| {
            let l = ui.label("Name");
            let r = ui
                .add(egui::TextEdit::singleline(&mut self.name).desired_width(300.0))
                .labelled_by(l.id);
            // Enter in the name field is the Save / Open button (it had done nothing).
            entered = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        });
        ui.horizontal(|ui| {
            let ok = if self.save { "Save" } else { "Open" };
            if (ui.button(ok).clicked() || entered) && !self.name.trim().is_empty() {
                let p = self.chosen_path();
                if p.is_dir() && !self.folder {
                    self.dir = p;
                    self.name.clear();
                    self.refresh();
                } else if !self.save && !p.exists() {
                    self.error = Some(format!("{} does not exist", p.display()));
                } else if self.save && !self.folder && p.extension().is_none() {
                    // A name typed without an extension gets the first one offered
                    // (`brain` saves as `brain.ron`, which Open then lists).
                    answer = Answer::Chosen(match self.extensions.first() {
                        Some(e) => p.with_extension(e.trim_start_matches('.')),
                        None => p,
                    });
                } else {
                    answer = Answer::Chosen(p);
                }
            }
            if ui.button("Cancel").clicked() {
                answer = Answer::Cancelled;
            }
            if self.save
                && ui
                    .button("New folder")
                    .on_hover_text("creates a folder named as typed in Name, and opens it")
                    .clicked()
            {
                self.new_folder();
            }
        });
        answer
    }
}
