//! The node-graph view: the one file that knows egui-snarl. The [`Network`] is the model;
//! the snarl widget is rebuilt from it each frame (nodes added/removed, positions and wires
//! copied), and what the user does in the widget comes back as [`ViewAction`]s that the app
//! turns into undoable edits. Replacing the widget means replacing this file.

use std::collections::{BTreeMap, BTreeSet};

use egui::emath::TSTransform;
use egui::{Color32, Pos2, Rect, Ui};
use egui_snarl::ui::{PinInfo, SnarlStyle, SnarlViewer, SnarlWidget};
use egui_snarl::{InPin, InPinId, OutPin, OutPinId, Snarl};

use super::commands::{Edit, Gesture};
use crate::graph::{Link, Network, NodeId, NodeStats, NodeStatus, PortType};

/// What the user did in the graph view.
#[derive(Debug)]
pub enum ViewAction {
    /// An edit to apply (and record) — a move carries the move gesture.
    Edit(Edit, Option<Gesture>),
    /// A wire was dropped on an input: connect (replacing a single input's old link).
    Connect(Link),
    /// Add a node of this type at a graph position.
    Add(String, [f32; 2]),
    /// Delete these nodes.
    Delete(Vec<NodeId>),
    /// Copy these nodes.
    Copy(Vec<NodeId>),
    /// The user pressed on this node: it becomes the selected one (the inspector's).
    Select(NodeId),
}

/// Model positions are in layout units; the view spreads them so nodes of this widget (taller
/// than a name box) do not overlap in hand-written projects.
const SPREAD: [f32; 2] = [1.25, 1.6];

fn to_view(p: [f32; 2]) -> Pos2 {
    Pos2::new(p[0] * SPREAD[0], p[1] * SPREAD[1])
}

fn to_model(p: Pos2) -> [f32; 2] {
    // Whole units keep saved files tidy.
    [(p.x / SPREAD[0]).round(), (p.y / SPREAD[1]).round()]
}

/// Run state of a node, as the view shows it.
#[derive(Clone, Debug, Default)]
pub struct NodeBadge {
    pub status: Option<NodeStatus>,
    /// Queued or running in the in-flight evaluation, with its progress when reported.
    pub running: Option<Option<f32>>,
    pub stats: NodeStats,
    /// Notes of its last run (an isovalue outside the data, holes at NaN voxels …), which the
    /// inspector lists: counted on the badge so that a node that ran but made nothing useful
    /// does not look like one that ran cleanly.
    pub notes: usize,
    /// A sink that is not a viewer (an export, a measure's CSV): it runs on File › Run
    /// exports, so "feeds no viewer" is what it is for.
    pub export: bool,
}

/// Colour of a port type (pins and wires).
pub fn port_color(t: PortType) -> Color32 {
    match t {
        PortType::Field => Color32::from_rgb(90, 170, 255),
        PortType::Colormap => Color32::from_rgb(240, 180, 60),
        PortType::Mesh => Color32::from_rgb(120, 220, 120),
        PortType::Scene => Color32::from_rgb(220, 110, 220),
        PortType::Image => Color32::from_rgb(230, 230, 230),
    }
}

/// A node's ports: the module's when it is known, else the port names its links use (a
/// placeholder of an unknown module type keeps its links).
fn ports(net: &Network, id: NodeId, output: bool) -> Vec<(String, Option<PortType>)> {
    let Some(node) = net.node(id) else {
        return vec![];
    };
    if let Some(m) = net.registry().get(&node.type_id) {
        let info = m.info();
        let list = if output { &info.outputs } else { &info.inputs };
        return list
            .iter()
            .map(|p| (p.name.to_string(), Some(p.ty)))
            .collect();
    }
    let (ins, outs) = net.placeholder_ports(id).unwrap_or_default();
    let names = if output { outs } else { ins };
    names.into_iter().map(|n| (n, None)).collect()
}

/// The graph view's state across frames.
pub struct GraphView {
    snarl: Snarl<NodeId>,
    ids: BTreeMap<NodeId, egui_snarl::NodeId>,
    rects: BTreeMap<NodeId, Rect>,
    frame_all: bool,
    /// The framing is the one on opening: at a readable scale, the network's top left shown
    /// where it does not fit (F frames it whole, however small).
    readable: bool,
    /// The snarl positions written last frame (to tell a drag from a model change).
    last_pos: BTreeMap<NodeId, [f32; 2]>,
    dragging: bool,
    widget: SnarlWidget,
    /// Where the view's rect started last frame: the widget's transform is in screen space,
    /// so when a panel beside it resizes, the graph is shifted along.
    last_origin: Option<Pos2>,
    /// The part of the graph the view showed last frame, in model coordinates
    /// (`[x0, y0, x1, y1]`): where a node added with nothing selected goes.
    visible: Option<[f32; 4]>,
    /// Last frame's transform from graph space to the screen.
    to_global: TSTransform,
}

impl Default for GraphView {
    fn default() -> Self {
        GraphView::new()
    }
}

impl GraphView {
    pub fn new() -> Self {
        let style = SnarlStyle {
            collapsible: Some(false),
            // Pins on the frame's edge. (Inside, egui-snarl 0.12 reserves each output pin's
            // room by a rect right of a right-to-left row's cursor, which pushes every next
            // row a pin further right: output labels ran under their pins and were clipped,
            // "surface" read "surfa".)
            pin_placement: Some(egui_snarl::ui::PinPlacement::Edge),
            // F frames the whole network in a small window too (at the default 0.2 a long
            // chain overflowed a 170 px graph on both sides).
            min_scale: Some(0.1),
            ..SnarlStyle::new()
        };
        GraphView {
            snarl: Snarl::new(),
            ids: BTreeMap::new(),
            rects: BTreeMap::new(),
            frame_all: true,
            readable: true,
            last_pos: BTreeMap::new(),
            dragging: false,
            widget: SnarlWidget::new().id_salt("voxflow-graph").style(style),
            last_origin: None,
            visible: None,
            to_global: TSTransform::IDENTITY,
        }
    }

    /// Where node `id` was on screen last frame. (The nodes' widgets report their rects in
    /// graph space, the view's pan and zoom not applied: a click at them misses.)
    pub fn screen_rect(&self, id: NodeId) -> Option<Rect> {
        self.rects.get(&id).map(|r| self.to_global * *r)
    }

    /// The part of the graph shown last frame, in model coordinates (`[x0, y0, x1, y1]`);
    /// `None` before the first frame.
    pub fn visible_area(&self) -> Option<[f32; 4]> {
        self.visible
    }

    /// Frames every node on the next frame (F, or after opening a project).
    pub fn request_frame_all(&mut self) {
        self.frame_all = true;
        self.readable = false;
    }

    /// Forgets everything (a different network was opened).
    pub fn reset(&mut self) {
        *self = GraphView::new();
    }

    fn sync(&mut self, net: &Network) {
        // Nodes.
        let gone: Vec<NodeId> = self
            .ids
            .keys()
            .copied()
            .filter(|id| net.node(*id).is_none())
            .collect();
        for id in gone {
            if let Some(s) = self.ids.remove(&id) {
                self.snarl.remove_node(s);
            }
            self.rects.remove(&id);
            self.last_pos.remove(&id);
        }
        for n in net.nodes() {
            let pos = to_view(n.pos);
            match self.ids.get(&n.id) {
                Some(&s) => {
                    if let Some(info) = self.snarl.get_node_info_mut(s) {
                        info.pos = pos;
                    }
                }
                None => {
                    let s = self.snarl.insert_node(pos, n.id);
                    self.ids.insert(n.id, s);
                }
            }
            self.last_pos.insert(n.id, n.pos);
        }
        // Wires: exactly the network's links.
        let mut want = BTreeSet::new();
        for l in net.links() {
            let (Some(&a), Some(&b)) = (self.ids.get(&l.from.0), self.ids.get(&l.to.0)) else {
                continue;
            };
            let out = ports(net, l.from.0, true)
                .iter()
                .position(|(p, _)| *p == l.from.1);
            let inp = ports(net, l.to.0, false)
                .iter()
                .position(|(p, _)| *p == l.to.1);
            if let (Some(o), Some(i)) = (out, inp) {
                want.insert((
                    OutPinId { node: a, output: o },
                    InPinId { node: b, input: i },
                ));
            }
        }
        let have: BTreeSet<(OutPinId, InPinId)> = self.snarl.wires().collect();
        for (o, i) in have.difference(&want) {
            self.snarl.disconnect(*o, *i);
        }
        for (o, i) in want.difference(&have) {
            self.snarl.connect(*o, *i);
        }
    }

    /// Nodes selected in the view.
    pub fn selected(&self, ui: &Ui) -> Vec<NodeId> {
        self.widget
            .get_selected_nodes(ui)
            .into_iter()
            .filter_map(|s| self.snarl.get_node(s).copied())
            .collect()
    }

    /// Shows the graph; returns what the user did.
    pub fn show(
        &mut self,
        ui: &mut Ui,
        net: &Network,
        badges: &BTreeMap<NodeId, NodeBadge>,
        selected: Option<NodeId>,
    ) -> Vec<ViewAction> {
        self.sync(net);
        // Node labels must not take drags (text selection) from node moves.
        ui.style_mut().interaction.selectable_labels = false;
        let rect = ui.available_rect_before_wrap();
        let shift = self.last_origin.map_or(egui::Vec2::ZERO, |o| rect.min - o);
        self.last_origin = Some(rect.min);
        let mut viewer = Viewer {
            shift,
            net,
            badges,
            selected,
            to_global: TSTransform::IDENTITY,
            pressed: None,
            actions: Vec::new(),
            rects: &mut self.rects,
            frame_all: std::mem::take(&mut self.frame_all).then_some((rect, self.readable)),
        };
        self.widget.show(&mut self.snarl, &mut viewer, ui);
        self.to_global = viewer.to_global;
        let shown = viewer.to_global.inverse() * rect;
        let (a, b) = (to_model(shown.min), to_model(shown.max));
        self.visible = Some([a[0], a[1], b[0], b[1]]);
        let mut actions = viewer.actions;
        if let Some(id) = viewer.pressed {
            actions.push(ViewAction::Select(id));
        }
        // Positions the widget changed are a drag: one move edit per frame, one undo step
        // per drag (the app ends the gesture on release).
        let mut moves = Vec::new();
        for (&id, &s) in &self.ids {
            let Some(info) = self.snarl.get_node_info(s) else {
                continue;
            };
            let now = to_model(info.pos);
            if let Some(&before) = self.last_pos.get(&id) {
                if before != now {
                    moves.push(Edit::Move {
                        id,
                        before,
                        after: now,
                    });
                }
            }
        }
        if !moves.is_empty() {
            self.dragging = true;
            let edit = if moves.len() == 1 {
                moves.pop().unwrap_or(Edit::Batch(vec![]))
            } else {
                Edit::Batch(moves)
            };
            actions.push(ViewAction::Edit(edit, Some(Gesture::Move)));
        }
        if self.rects.is_empty() && net.nodes().next().is_some() {
            // First frame: node sizes unknown until drawn; frame again next frame.
            self.frame_all = true;
        }
        actions
    }

    /// Whether a node drag was seen since the last call (the app ends the gesture).
    pub fn take_dragging(&mut self) -> bool {
        std::mem::take(&mut self.dragging)
    }
}

struct Viewer<'a> {
    net: &'a Network,
    badges: &'a BTreeMap<NodeId, NodeBadge>,
    selected: Option<NodeId>,
    /// How far the view's rect moved on screen since last frame.
    shift: egui::Vec2,
    /// The view transform of this frame (graph → screen).
    to_global: TSTransform,
    /// The node the primary or secondary button went down on this frame.
    pressed: Option<NodeId>,
    actions: Vec<ViewAction>,
    rects: &'a mut BTreeMap<NodeId, Rect>,
    frame_all: Option<(Rect, bool)>,
}

impl Viewer<'_> {
    fn port(
        &self,
        snarl: &Snarl<NodeId>,
        node: egui_snarl::NodeId,
        i: usize,
        output: bool,
    ) -> Option<(NodeId, String, Option<PortType>)> {
        let id = *snarl.get_node(node)?;
        let (name, ty) = ports(self.net, id, output).get(i).cloned()?;
        Some((id, name, ty))
    }
}

fn status_line(b: Option<&NodeBadge>) -> (String, Color32) {
    let Some(b) = b else {
        return ("not run".into(), Color32::GRAY);
    };
    if let Some(p) = b.running {
        return match p {
            Some(f) => (format!("running {:.0} %", f * 100.0), Color32::LIGHT_BLUE),
            None => ("queued".into(), Color32::LIGHT_BLUE),
        };
    }
    match &b.status {
        Some(NodeStatus::Ready) if b.notes > 0 => (
            format!(
                "ready · {:.1} ms · {} {}",
                b.stats.last_ms,
                b.notes,
                if b.notes == 1 { "note" } else { "notes" }
            ),
            Color32::from_rgb(225, 215, 110),
        ),
        Some(NodeStatus::Ready) => (
            format!("ready · {:.1} ms", b.stats.last_ms),
            Color32::from_rgb(120, 210, 120),
        ),
        Some(NodeStatus::Failed(e)) => (format!("failed: {e}"), Color32::from_rgb(255, 110, 100)),
        Some(NodeStatus::Blocked(e)) => (
            format!("blocked: {}", blocked_by(e)),
            Color32::from_rgb(230, 180, 80),
        ),
        Some(NodeStatus::NotNeeded) | None if b.export => {
            ("idle (runs on File › Run exports)".into(), Color32::GRAY)
        }
        Some(NodeStatus::NotNeeded) | None => ("idle (feeds no viewer)".into(), Color32::GRAY),
    }
}

/// A blocked node's badge names the input and the node upstream that blocks it, not that
/// node's whole message again (which its own badge and the inspector show): six nodes below a
/// missing file had each repeated the error in full and grown past the graph's edge.
fn blocked_by(e: &str) -> &str {
    [" failed: ", " is blocked ("]
        .iter()
        .filter_map(|cut| e.find(cut).map(|i| i + cut.len() - 2))
        .min()
        .map_or(e, |end| e[..end].trim_end_matches([':', ' ', '(']))
}

impl SnarlViewer<NodeId> for Viewer<'_> {
    fn title(&mut self, node: &NodeId) -> String {
        self.net
            .node(*node)
            .map_or_else(|| format!("#{node}"), |n| n.name.clone())
    }

    fn show_header(
        &mut self,
        node: egui_snarl::NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) {
        let id = snarl[node];
        let Some(n) = self.net.node(id) else {
            return;
        };
        let known = self.net.registry().get(&n.type_id).is_some();
        match (known, n.placeholder()) {
            (true, None) => {
                ui.strong(&n.name).on_hover_text(&n.type_id);
            }
            (true, Some(p)) => {
                ui.strong(format!("{} ⚠", n.name)).on_hover_text(format!(
                    "{}: params of a newer voxflow (type_version {}), kept as is",
                    n.type_id, p.type_version
                ));
            }
            (false, _) => {
                ui.strong(format!("{} ⚠", n.name))
                    .on_hover_text(format!("{}: unknown module type, kept as is", n.type_id));
            }
        }
    }

    fn inputs(&mut self, node: &NodeId) -> usize {
        ports(self.net, *node, false).len()
    }

    fn outputs(&mut self, node: &NodeId) -> usize {
        ports(self.net, *node, true).len()
    }

    fn show_input(
        &mut self,
        pin: &InPin,
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) -> impl egui_snarl::ui::SnarlPin + 'static {
        match self.port(snarl, pin.id.node, pin.id.input, false) {
            Some((_, name, ty)) => {
                ui.label(&name);
                let c = ty.map_or(Color32::GRAY, port_color);
                PinInfo::circle().with_fill(c).with_wire_color(c)
            }
            None => PinInfo::circle(),
        }
    }

    fn show_output(
        &mut self,
        pin: &OutPin,
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) -> impl egui_snarl::ui::SnarlPin + 'static {
        match self.port(snarl, pin.id.node, pin.id.output, true) {
            Some((_, name, ty)) => {
                ui.label(&name);
                let c = ty.map_or(Color32::GRAY, port_color);
                PinInfo::circle().with_fill(c).with_wire_color(c)
            }
            None => PinInfo::circle(),
        }
    }

    fn has_footer(&mut self, _node: &NodeId) -> bool {
        true
    }

    fn show_footer(
        &mut self,
        node: egui_snarl::NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) {
        let id = snarl[node];
        let badge = self.badges.get(&id);
        let (text, color) = status_line(badge);
        ui.set_max_width(220.0);
        if let Some(Some(f)) = badge.and_then(|b| b.running) {
            ui.add(egui::ProgressBar::new(f).desired_width(160.0));
        }
        ui.add(egui::Label::new(egui::RichText::new(text).color(color).small()).wrap());
    }

    fn final_node_rect(
        &mut self,
        node: egui_snarl::NodeId,
        rect: Rect,
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) {
        if let Some(&id) = snarl.get_node(node) {
            self.rects.insert(id, rect);
            let global = self.to_global * rect;
            let hit = ui.input(|i| {
                // A right-click selects too: its menu acts on the node the inspector shows.
                (i.pointer.primary_pressed() || i.pointer.secondary_pressed())
                    && i.pointer.interact_pos().is_some_and(|p| global.contains(p))
            });
            if hit {
                // Later nodes are drawn on top: the last hit wins.
                self.pressed = Some(id);
            }
        }
    }

    fn has_on_hover_popup(&mut self, _node: &NodeId) -> bool {
        true
    }

    fn show_on_hover_popup(
        &mut self,
        node: egui_snarl::NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) {
        let id = snarl[node];
        let s = self
            .badges
            .get(&id)
            .map(|b| b.stats.clone())
            .unwrap_or_default();
        let ty = self.net.node(id).map_or("", |n| n.type_id.as_str());
        ui.strong(ty);
        ui.label(format!(
            "node {id}\nruns: {}\ncache hits: {}\nlast run: {:.1} ms\ntotal: {:.1} ms",
            s.runs, s.cache_hits, s.last_ms, s.ms
        ));
        if let Some(doc) = self
            .net
            .node(id)
            .and_then(|n| self.net.registry().get(&n.type_id))
            .map(|m| m.info().doc)
        {
            ui.small(doc);
        }
    }

    fn connect(&mut self, from: &OutPin, to: &InPin, snarl: &mut Snarl<NodeId>) {
        let (Some((a, ap, _)), Some((b, bp, _))) = (
            self.port(snarl, from.id.node, from.id.output, true),
            self.port(snarl, to.id.node, to.id.input, false),
        ) else {
            return;
        };
        self.actions.push(ViewAction::Connect(Link {
            from: (a, ap),
            to: (b, bp),
        }));
    }

    fn disconnect(&mut self, from: &OutPin, to: &InPin, snarl: &mut Snarl<NodeId>) {
        let (Some((a, ap, _)), Some((b, bp, _))) = (
            self.port(snarl, from.id.node, from.id.output, true),
            self.port(snarl, to.id.node, to.id.input, false),
        ) else {
            return;
        };
        self.actions.push(ViewAction::Edit(
            Edit::Disconnect(Link {
                from: (a, ap),
                to: (b, bp),
            }),
            None,
        ));
    }

    fn drop_inputs(&mut self, pin: &InPin, snarl: &mut Snarl<NodeId>) {
        let Some((b, bp, _)) = self.port(snarl, pin.id.node, pin.id.input, false) else {
            return;
        };
        let edits: Vec<Edit> = self
            .net
            .links_into(b, &bp)
            .cloned()
            .map(Edit::Disconnect)
            .collect();
        if !edits.is_empty() {
            self.actions
                .push(ViewAction::Edit(Edit::Batch(edits), None));
        }
    }

    fn drop_outputs(&mut self, pin: &OutPin, snarl: &mut Snarl<NodeId>) {
        let Some((a, ap, _)) = self.port(snarl, pin.id.node, pin.id.output, true) else {
            return;
        };
        let edits: Vec<Edit> = self
            .net
            .links()
            .filter(|l| l.from.0 == a && l.from.1 == ap)
            .cloned()
            .map(Edit::Disconnect)
            .collect();
        if !edits.is_empty() {
            self.actions
                .push(ViewAction::Edit(Edit::Batch(edits), None));
        }
    }

    fn has_graph_menu(&mut self, _pos: Pos2, _snarl: &mut Snarl<NodeId>) -> bool {
        true
    }

    fn show_graph_menu(&mut self, pos: Pos2, ui: &mut Ui, _snarl: &mut Snarl<NodeId>) {
        ui.label("Add node");
        if let Some(t) = super::palette::menu(ui, self.net.registry()) {
            self.actions.push(ViewAction::Add(t, to_model(pos)));
            ui.close();
        }
    }

    fn has_node_menu(&mut self, _node: &NodeId) -> bool {
        true
    }

    fn show_node_menu(
        &mut self,
        node: egui_snarl::NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        ui: &mut Ui,
        snarl: &mut Snarl<NodeId>,
    ) {
        let id = snarl[node];
        if ui.button("Copy").clicked() {
            self.actions.push(ViewAction::Copy(vec![id]));
            ui.close();
        }
        if ui.button("Delete node").clicked() {
            self.actions.push(ViewAction::Delete(vec![id]));
            ui.close();
        }
    }

    fn node_frame(
        &mut self,
        default: egui::Frame,
        node: egui_snarl::NodeId,
        _inputs: &[InPin],
        _outputs: &[OutPin],
        snarl: &Snarl<NodeId>,
    ) -> egui::Frame {
        if snarl.get_node(node).copied() == self.selected && self.selected.is_some() {
            default.stroke(egui::Stroke::new(2.0, Color32::from_rgb(255, 200, 80)))
        } else {
            default
        }
    }

    fn current_transform(&mut self, to_global: &mut TSTransform, _snarl: &mut Snarl<NodeId>) {
        to_global.translation += self.shift;
        self.to_global = *to_global;
        let Some((view, readable)) = self.frame_all.take() else {
            return;
        };
        let mut bb = Rect::NOTHING;
        for n in self.net.nodes() {
            let r = self
                .rects
                .get(&n.id)
                .map(|r| {
                    // Rects are in graph space; anchor them at the model position.
                    Rect::from_min_size(to_view(n.pos), r.size())
                })
                .unwrap_or_else(|| Rect::from_min_size(to_view(n.pos), egui::vec2(160.0, 90.0)));
            bb = bb.union(r);
        }
        if !bb.is_finite() || bb.width() <= 0.0 {
            return;
        }
        let bb = bb.expand(30.0);
        let fit = (view.width() / bb.width()).min(view.height() / bb.height());
        // On opening, no smaller than READABLE_SCALE (review28, review39: mri_segment's
        // network framed whole at 0.4 in a 1280×800 window, its text unreadable): where it
        // does not fit, its top left, where the data come in, is shown.
        let s = if readable {
            fit.clamp(READABLE_SCALE, 1.5)
        } else {
            fit.clamp(0.1, 1.5)
        };
        // Centred on an axis where it fits, from its start where it does not.
        let place = |v0: f32, v1: f32, b0: f32, b1: f32| {
            if (b1 - b0) * s <= v1 - v0 {
                0.5 * (v0 + v1) - 0.5 * (b0 + b1) * s
            } else {
                v0 - b0 * s
            }
        };
        let at = egui::vec2(
            place(view.min.x, view.max.x, bb.min.x, bb.max.x),
            place(view.min.y, view.max.y, bb.min.y, bb.max.y),
        );
        *to_global = TSTransform::new(at, s);
        self.to_global = *to_global;
    }
}

/// The smallest scale a project opens at (node text about 8 px high).
const READABLE_SCALE: f32 = 0.6;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ready_badge_counts_its_notes() {
        let b = |notes| NodeBadge {
            status: Some(NodeStatus::Ready),
            notes,
            ..NodeBadge::default()
        };
        assert_eq!(status_line(Some(&b(0))).0, "ready · 0.0 ms");
        assert_eq!(status_line(Some(&b(1))).0, "ready · 0.0 ms · 1 note");
        assert_eq!(status_line(Some(&b(2))).0, "ready · 0.0 ms · 2 notes");
    }

    #[test]
    fn a_blocked_badge_names_the_upstream_node_only() {
        assert_eq!(
            blocked_by("input `field`: node 1 \"mni152\" failed: no such file (`path` is …)"),
            "input `field`: node 1 \"mni152\" failed"
        );
        assert_eq!(
            blocked_by(
                "input `scene`: node 3 \"vol\" is blocked (input `field`: node 1 \"m\" failed: x)"
            ),
            "input `scene`: node 3 \"vol\" is blocked"
        );
        let own = "input `field` waits for node 2 \"a\", which is not ready";
        assert_eq!(blocked_by(own), own);
    }
}
