//! Every edit the editor makes to a [`Network`] is an [`Edit`]: applied to the network, pushed
//! on the [`History`], undone by applying its inverse. Pure (no egui), so the undo logic is
//! tested without a window.
//!
//! A drag (moving a node, dragging a slider, orbiting a camera) is one undo step: edits pushed
//! with the same [`Gesture`] key while the gesture is open merge into one (the first edit's
//! "before", the last edit's "after"); [`History::end_gesture`] closes it (on pointer release).

use crate::graph::{GraphError, Link, Network, NodeId, Params, PlaceholderParams};

/// A node as it was when removed (enough to put it back with the same id).
#[derive(Clone, Debug)]
pub struct NodeSnapshot {
    pub id: NodeId,
    pub type_id: String,
    pub name: String,
    pub params: Box<dyn Params>,
    pub pos: [f32; 2],
}

impl NodeSnapshot {
    /// The current state of node `id`.
    pub fn of(net: &Network, id: NodeId) -> Option<Self> {
        let n = net.node(id)?;
        Some(NodeSnapshot {
            id,
            type_id: n.type_id.clone(),
            name: n.name.clone(),
            params: n.params.clone(),
            pos: n.pos,
        })
    }
}

/// One reversible change of the network.
#[derive(Clone, Debug)]
pub enum Edit {
    /// Adds a node (with the id it will have; see [`Network::next_id`]).
    AddNode(NodeSnapshot),
    /// Removes a node; `links` are the links it had (restored on undo).
    RemoveNode {
        node: NodeSnapshot,
        links: Vec<Link>,
    },
    Connect(Link),
    Disconnect(Link),
    SetParams {
        id: NodeId,
        before: Box<dyn Params>,
        after: Box<dyn Params>,
    },
    Move {
        id: NodeId,
        before: [f32; 2],
        after: [f32; 2],
    },
    Rename {
        id: NodeId,
        before: String,
        after: String,
    },
    /// Several edits as one undo step (delete a selection, paste, replace a link).
    Batch(Vec<Edit>),
}

/// What [`History::for_each_params`] calls: node id, the node's type where the edit has it,
/// the params to rewrite in place.
pub type ParamsVisitor<'a> = dyn FnMut(NodeId, Option<&str>, &mut Box<dyn Params>) + 'a;

impl Edit {
    /// Calls `f` on every params value the edit holds, with its node's id and, where the
    /// edit has it (a node snapshot), the node's type.
    fn each_params(&mut self, f: &mut ParamsVisitor) {
        match self {
            Edit::AddNode(s) | Edit::RemoveNode { node: s, .. } => {
                f(s.id, Some(&s.type_id), &mut s.params)
            }
            Edit::SetParams { id, before, after } => {
                f(*id, None, before);
                f(*id, None, after);
            }
            Edit::Batch(edits) => {
                for e in edits {
                    e.each_params(f);
                }
            }
            Edit::Connect(_) | Edit::Disconnect(_) | Edit::Move { .. } | Edit::Rename { .. } => {}
        }
    }

    /// A removal of node `id` with its links, or `None` when there is no such node.
    pub fn remove_node(net: &Network, id: NodeId) -> Option<Edit> {
        let node = NodeSnapshot::of(net, id)?;
        let links = net
            .links()
            .filter(|l| l.from.0 == id || l.to.0 == id)
            .cloned()
            .collect();
        Some(Edit::RemoveNode { node, links })
    }

    /// Applies the edit. On error the network is unchanged (a failing batch is rolled back).
    pub fn apply(&self, net: &mut Network) -> Result<(), GraphError> {
        match self {
            Edit::AddNode(n) => match n.params.as_any().downcast_ref::<PlaceholderParams>() {
                // A node of an unknown type (undoing its removal, pasting it) comes back as
                // the placeholder it was, text and version unchanged.
                Some(p) => net.insert_placeholder(
                    n.id,
                    &n.type_id,
                    p.type_version,
                    &n.name,
                    &p.text,
                    n.pos,
                ),
                None => net.insert_node(n.id, &n.type_id, &n.name, n.params.clone(), n.pos),
            },
            Edit::RemoveNode { node, .. } => net.remove_node(node.id),
            Edit::Connect(l) => net.connect(l.from.0, &l.from.1, l.to.0, &l.to.1),
            Edit::Disconnect(l) => {
                if net.disconnect(l) {
                    Ok(())
                } else {
                    Err(GraphError::BadParams(format!(
                        "no link {}.{} -> {}.{}",
                        l.from.0, l.from.1, l.to.0, l.to.1
                    )))
                }
            }
            Edit::SetParams { id, after, .. } => net.set_params(*id, after.clone()),
            Edit::Move { id, after, .. } => net.set_pos(*id, *after),
            Edit::Rename { id, after, .. } => net.rename(*id, after),
            Edit::Batch(edits) => {
                for (i, e) in edits.iter().enumerate() {
                    if let Err(err) = e.apply(net) {
                        for done in edits[..i].iter().rev() {
                            // Undoing what just succeeded cannot fail; ignore if it does.
                            let _ = done.inverse().apply(net);
                        }
                        return Err(err);
                    }
                }
                Ok(())
            }
        }
    }

    /// The edit that undoes this one. Undoing a node removal restores its links too.
    pub fn inverse(&self) -> Edit {
        match self {
            Edit::AddNode(n) => Edit::RemoveNode {
                node: n.clone(),
                links: vec![],
            },
            Edit::RemoveNode { node, links } => {
                let mut v = vec![Edit::AddNode(node.clone())];
                v.extend(links.iter().cloned().map(Edit::Connect));
                Edit::Batch(v)
            }
            Edit::Connect(l) => Edit::Disconnect(l.clone()),
            Edit::Disconnect(l) => Edit::Connect(l.clone()),
            Edit::SetParams { id, before, after } => Edit::SetParams {
                id: *id,
                before: after.clone(),
                after: before.clone(),
            },
            Edit::Move { id, before, after } => Edit::Move {
                id: *id,
                before: *after,
                after: *before,
            },
            Edit::Rename { id, before, after } => Edit::Rename {
                id: *id,
                before: after.clone(),
                after: before.clone(),
            },
            Edit::Batch(v) => Edit::Batch(v.iter().rev().map(Edit::inverse).collect()),
        }
    }

    /// Merges a later edit of the same gesture into this one (same node, same kind).
    fn merge(&mut self, later: Edit) -> Result<(), Edit> {
        match (self, later) {
            (
                Edit::SetParams { id, after, .. },
                Edit::SetParams {
                    id: i2, after: a2, ..
                },
            ) if *id == i2 => {
                *after = a2;
                Ok(())
            }
            (
                Edit::Move { id, after, .. },
                Edit::Move {
                    id: i2, after: a2, ..
                },
            ) if *id == i2 => {
                *after = a2;
                Ok(())
            }
            (
                Edit::Rename { id, after, .. },
                Edit::Rename {
                    id: i2, after: a2, ..
                },
            ) if *id == i2 => {
                *after = a2;
                Ok(())
            }
            (Edit::Batch(a), Edit::Batch(b)) if a.len() == b.len() => {
                // A multi-node move: merge element-wise.
                let mut merged = a.clone();
                for (m, e) in merged.iter_mut().zip(b.iter()) {
                    if m.merge(e.clone()).is_err() {
                        return Err(Edit::Batch(b));
                    }
                }
                *a = merged;
                Ok(())
            }
            (_, later) => Err(later),
        }
    }

    /// Whether this edit changes only node positions or names (nothing evaluation reads).
    pub fn is_layout_only(&self) -> bool {
        match self {
            Edit::Move { .. } | Edit::Rename { .. } => true,
            Edit::Batch(v) => v.iter().all(Edit::is_layout_only),
            _ => false,
        }
    }
}

/// What a continuous interaction edits: one undo step per gesture.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Gesture {
    /// Dragging node(s).
    Move,
    /// Dragging a widget of this node's param (path).
    Param(NodeId, String),
    /// Orbiting / panning / zooming a viewer's camera.
    Camera(NodeId),
    /// Typing a node name.
    Rename(NodeId),
}

struct Entry {
    edit: Edit,
    gesture: Option<Gesture>,
    serial: u64,
}

/// Undo/redo stacks with gesture coalescing and a saved-state marker.
#[derive(Default)]
pub struct History {
    done: Vec<Entry>,
    undone: Vec<Entry>,
    /// The gesture the top entry belongs to, while it is still open.
    open: Option<Gesture>,
    next_serial: u64,
    /// Serial of the top entry when last saved (`None`: the empty stack).
    saved: Option<u64>,
    /// Bumped by every change of the network through this history.
    generation: u64,
}

impl History {
    pub fn new() -> Self {
        History::default()
    }

    /// Calls `f` on every params value the undo and redo stacks hold (node id, the node's
    /// type where the edit has it, the params), to rewrite them in place: Save As into
    /// another folder rebases the relative paths they hold as it does the network's.
    pub fn for_each_params(&mut self, f: &mut ParamsVisitor) {
        for e in self.done.iter_mut().chain(self.undone.iter_mut()) {
            e.edit.each_params(f);
        }
    }

    /// Applies `edit` and records it. With a gesture equal to the open one, it merges into
    /// the top entry instead of adding a step.
    pub fn apply(
        &mut self,
        net: &mut Network,
        edit: Edit,
        gesture: Option<Gesture>,
    ) -> Result<(), GraphError> {
        edit.apply(net)?;
        self.generation += 1;
        self.undone.clear();
        if let (Some(g), Some(open)) = (&gesture, &self.open) {
            if g == open {
                if let Some(top) = self.done.last_mut() {
                    match top.edit.merge(edit) {
                        Ok(()) => {
                            // The merged step is a new state: it is no longer the saved one.
                            top.serial = self.next_serial;
                            self.next_serial += 1;
                            return Ok(());
                        }
                        Err(edit) => return self.push(edit, gesture),
                    }
                }
            }
        }
        self.push(edit, gesture)
    }

    fn push(&mut self, edit: Edit, gesture: Option<Gesture>) -> Result<(), GraphError> {
        self.open = gesture.clone();
        self.done.push(Entry {
            edit,
            gesture,
            serial: self.next_serial,
        });
        self.next_serial += 1;
        Ok(())
    }

    /// Closes the open gesture: the next edit starts a new undo step.
    pub fn end_gesture(&mut self) {
        self.open = None;
    }

    /// Whether a gesture is open (a drag in progress).
    pub fn gesture_open(&self) -> bool {
        self.open.is_some()
    }

    pub fn can_undo(&self) -> bool {
        !self.done.is_empty()
    }
    pub fn can_redo(&self) -> bool {
        !self.undone.is_empty()
    }
    pub fn undo_len(&self) -> usize {
        self.done.len()
    }
    pub fn redo_len(&self) -> usize {
        self.undone.len()
    }

    /// Undoes the last step; returns whether there was one.
    pub fn undo(&mut self, net: &mut Network) -> Result<bool, GraphError> {
        self.open = None;
        let Some(e) = self.done.pop() else {
            return Ok(false);
        };
        if let Err(err) = e.edit.inverse().apply(net) {
            self.done.push(e);
            return Err(err);
        }
        self.generation += 1;
        self.undone.push(e);
        Ok(true)
    }

    /// Redoes the last undone step; returns whether there was one.
    pub fn redo(&mut self, net: &mut Network) -> Result<bool, GraphError> {
        self.open = None;
        let Some(e) = self.undone.pop() else {
            return Ok(false);
        };
        if let Err(err) = e.edit.apply(net) {
            self.undone.push(e);
            return Err(err);
        }
        self.generation += 1;
        self.done.push(e);
        Ok(true)
    }

    /// Marks the current state as saved.
    pub fn mark_saved(&mut self) {
        self.saved = self.done.last().map(|e| e.serial);
    }
    /// Whether the network differs from the last saved (or opened) state.
    pub fn is_dirty(&self) -> bool {
        self.done.last().map(|e| e.serial) != self.saved
    }
    /// Changes with every applied, undone or redone edit.
    pub fn generation(&self) -> u64 {
        self.generation
    }
    /// The gesture of the top entry (for tests).
    pub fn top_gesture(&self) -> Option<&Gesture> {
        self.done.last().and_then(|e| e.gesture.as_ref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Registry;
    use std::sync::Arc;

    fn net() -> Network {
        Network::new(Arc::new(Registry::builtin()))
    }

    fn add(net: &Network, type_id: &str, name: &str) -> Edit {
        let m = net.registry().get(type_id).expect("module");
        Edit::AddNode(NodeSnapshot {
            id: net.next_id(),
            type_id: type_id.into(),
            name: name.into(),
            params: m.default_params(),
            pos: [0.0, 0.0],
        })
    }

    fn link(a: NodeId, ap: &str, b: NodeId, bp: &str) -> Link {
        Link {
            from: (a, ap.into()),
            to: (b, bp.into()),
        }
    }

    fn text(net: &Network) -> String {
        crate::project::to_string(net)
    }

    #[test]
    fn undo_redo_round_trips_every_edit_kind() {
        let mut n = net();
        let mut h = History::new();
        let empty = text(&n);
        let e = add(&n, "source.analytic", "field");
        h.apply(&mut n, e, None).unwrap();
        let e = add(&n, "color.colormap", "colors");
        h.apply(&mut n, e, None).unwrap();
        h.apply(&mut n, Edit::Connect(link(1, "field", 2, "field")), None)
            .unwrap();
        let before = n.node(2).unwrap().params.clone();
        let mut j = before.to_json();
        j["preset"] = serde_json::json!("magma");
        let after = n
            .registry()
            .get("color.colormap")
            .unwrap()
            .params_from_json(j)
            .unwrap();
        h.apply(
            &mut n,
            Edit::SetParams {
                id: 2,
                before,
                after,
            },
            None,
        )
        .unwrap();
        h.apply(
            &mut n,
            Edit::Move {
                id: 1,
                before: [0.0, 0.0],
                after: [10.0, 20.0],
            },
            None,
        )
        .unwrap();
        h.apply(
            &mut n,
            Edit::Rename {
                id: 1,
                before: "field".into(),
                after: "f".into(),
            },
            None,
        )
        .unwrap();
        let full = text(&n);
        let rm = Edit::remove_node(&n, 1).unwrap();
        h.apply(&mut n, rm, None).unwrap();
        assert_eq!(n.links().count(), 0);
        assert!(h.undo(&mut n).unwrap());
        assert_eq!(text(&n), full, "undoing a removal restores node and links");
        while h.undo(&mut n).unwrap() {}
        assert_eq!(text(&n), empty);
        while h.redo(&mut n).unwrap() {}
        assert_eq!(n.nodes().count(), 1, "redo replays the removal too");
        assert!(h.undo(&mut n).unwrap());
        assert_eq!(text(&n), full);
    }

    #[test]
    fn a_drag_is_one_step() {
        let mut n = net();
        let mut h = History::new();
        let e = add(&n, "source.analytic", "field");
        h.apply(&mut n, e, None).unwrap();
        for i in 1..=60 {
            let e = Edit::Move {
                id: 1,
                before: [(i - 1) as f32, 0.0],
                after: [i as f32, 0.0],
            };
            h.apply(&mut n, e, Some(Gesture::Move)).unwrap();
        }
        h.end_gesture();
        assert_eq!(h.undo_len(), 2, "60 moves of one drag are one step");
        assert_eq!(n.node(1).unwrap().pos, [60.0, 0.0]);
        h.undo(&mut n).unwrap();
        assert_eq!(n.node(1).unwrap().pos, [0.0, 0.0]);
        // A second drag after release is a step of its own.
        h.redo(&mut n).unwrap();
        let e = Edit::Move {
            id: 1,
            before: [60.0, 0.0],
            after: [70.0, 0.0],
        };
        h.apply(&mut n, e, Some(Gesture::Move)).unwrap();
        assert_eq!(h.undo_len(), 3);
    }

    #[test]
    fn failed_edits_change_nothing() {
        let mut n = net();
        let mut h = History::new();
        let e = add(&n, "source.analytic", "field");
        h.apply(&mut n, e, None).unwrap();
        let e = add(&n, "view.viewer", "view");
        h.apply(&mut n, e, None).unwrap();
        let before = text(&n);
        let err = h
            .apply(&mut n, Edit::Connect(link(1, "field", 2, "scene")), None)
            .unwrap_err();
        assert!(matches!(err, GraphError::TypeMismatch { .. }), "{err}");
        assert_eq!(text(&n), before);
        assert_eq!(h.undo_len(), 2);
        // A batch whose second edit fails rolls back its first.
        let batch = Edit::Batch(vec![
            Edit::Rename {
                id: 1,
                before: "field".into(),
                after: "x".into(),
            },
            Edit::Connect(link(1, "field", 2, "scene")),
        ]);
        assert!(h.apply(&mut n, batch, None).is_err());
        assert_eq!(text(&n), before);
    }

    #[test]
    fn dirty_marker_follows_saves_undo_and_redo() {
        let mut n = net();
        let mut h = History::new();
        assert!(!h.is_dirty());
        let e = add(&n, "source.analytic", "field");
        h.apply(&mut n, e, None).unwrap();
        assert!(h.is_dirty());
        h.mark_saved();
        assert!(!h.is_dirty());
        h.undo(&mut n).unwrap();
        assert!(h.is_dirty());
        h.redo(&mut n).unwrap();
        assert!(!h.is_dirty());
        let e = Edit::Move {
            id: 1,
            before: [0.0; 2],
            after: [1.0; 2],
        };
        h.apply(&mut n, e, Some(Gesture::Move)).unwrap();
        h.mark_saved();
        let e = Edit::Move {
            id: 1,
            before: [1.0; 2],
            after: [2.0; 2],
        };
        h.apply(&mut n, e, Some(Gesture::Move)).unwrap();
        assert!(h.is_dirty(), "a merged step after a save is unsaved");
        assert!(Edit::Move {
            id: 1,
            before: [0.0; 2],
            after: [1.0; 2]
        }
        .is_layout_only());
    }
}
