//! The network: nodes (module instances with params) and links between typed ports.
//! Links are checked for port existence, type compatibility, fan-in and cycles when made.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use super::module::{Module, Params};
use super::placeholder::PlaceholderParams;
use super::registry::Registry;
use super::value::PortSpec;

/// A node's stable id; ids are never reused within a network.
pub type NodeId = u64;

/// One instance of a module.
#[derive(Clone, Debug)]
pub struct Node {
    pub id: NodeId,
    pub name: String,
    pub type_id: String,
    pub params: Box<dyn Params>,
    /// Position in the node editor.
    pub pos: [f32; 2],
    /// Bumped whenever params change (drives re-evaluation).
    pub(crate) params_rev: u64,
}

impl Node {
    pub fn params_rev(&self) -> u64 {
        self.params_rev
    }
    /// Typed view of the params (`None` when `P` is not this node's params type).
    pub fn params_as<P: 'static>(&self) -> Option<&P> {
        self.params.as_any().downcast_ref::<P>()
    }
    /// The saved type version and params text when this node is a placeholder for a module
    /// type this build does not know (see [`PlaceholderParams`]).
    pub fn placeholder(&self) -> Option<&PlaceholderParams> {
        self.params_as::<PlaceholderParams>()
    }
}

/// A link from an output port to an input port.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Link {
    pub from: (NodeId, String),
    pub to: (NodeId, String),
}

/// Errors editing a network.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("unknown module type `{0}`; known types: {1}")]
    UnknownType(String, String),
    #[error("no node with id {0}")]
    NoNode(NodeId),
    #[error("node {node} ({type_id}) has no {dir} port `{port}`; its {dir} ports: {known}")]
    NoPort {
        node: NodeId,
        type_id: String,
        dir: &'static str,
        port: String,
        known: String,
    },
    #[error("cannot link {from_ty} output `{from}` to {to_ty} input `{to}`: port types differ")]
    TypeMismatch {
        from: String,
        from_ty: &'static str,
        to: String,
        to_ty: &'static str,
    },
    #[error("input `{port}` of node {node} \"{name}\" is already connected (it takes one link)")]
    InputTaken {
        node: NodeId,
        name: String,
        port: String,
    },
    #[error("linking node {from} \"{from_name}\" to node {to} \"{to_name}\" would make a cycle")]
    Cycle {
        from: NodeId,
        from_name: String,
        to: NodeId,
        to_name: String,
    },
    #[error("duplicate node id {0}")]
    DuplicateId(NodeId),
    #[error("this link exists already")]
    DuplicateLink,
    #[error("{0}")]
    BadParams(String),
}

/// A network of nodes and links over a registry.
#[derive(Clone)]
pub struct Network {
    registry: Arc<Registry>,
    nodes: BTreeMap<NodeId, Node>,
    links: BTreeSet<Link>,
    next_id: NodeId,
    rev_counter: u64,
}

impl Network {
    pub fn new(registry: Arc<Registry>) -> Self {
        Network {
            registry,
            nodes: BTreeMap::new(),
            links: BTreeSet::new(),
            next_id: 1,
            rev_counter: 0,
        }
    }
    pub fn registry(&self) -> &Arc<Registry> {
        &self.registry
    }
    /// The id the next added node will get (the editor records it in its undo step).
    pub fn next_id(&self) -> NodeId {
        self.next_id
    }
    fn module(&self, type_id: &str) -> Result<&Arc<dyn Module>, GraphError> {
        self.registry.get(type_id).ok_or_else(|| {
            GraphError::UnknownType(
                type_id.to_string(),
                self.registry.type_ids().collect::<Vec<_>>().join(", "),
            )
        })
    }
    fn bump(&mut self) -> u64 {
        self.rev_counter += 1;
        self.rev_counter
    }

    /// Adds a node with default params; returns its new id.
    pub fn add_node(&mut self, type_id: &str, name: &str) -> Result<NodeId, GraphError> {
        let params = self.module(type_id)?.default_params();
        let id = self.next_id;
        self.insert_node(id, type_id, name, params, [0.0, 0.0])?;
        Ok(id)
    }

    /// Inserts a node with a given id (project loading). Params are validated.
    pub fn insert_node(
        &mut self,
        id: NodeId,
        type_id: &str,
        name: &str,
        params: Box<dyn Params>,
        pos: [f32; 2],
    ) -> Result<(), GraphError> {
        self.module(type_id)?;
        if self.nodes.contains_key(&id) {
            return Err(GraphError::DuplicateId(id));
        }
        params
            .validate()
            .map_err(|e| GraphError::BadParams(e.to_string()))?;
        let rev = self.bump();
        self.nodes.insert(
            id,
            Node {
                id,
                name: name.to_string(),
                type_id: type_id.to_string(),
                params,
                pos,
                params_rev: rev,
            },
        );
        self.next_id = self.next_id.max(id + 1);
        Ok(())
    }

    /// Inserts a placeholder for a node whose module type is unknown (project loading): it
    /// keeps `type_version` and the params text verbatim, never runs, and accepts links by
    /// port name (see [`Network::connect`]).
    pub fn insert_placeholder(
        &mut self,
        id: NodeId,
        type_id: &str,
        type_version: u32,
        name: &str,
        params_text: &str,
        pos: [f32; 2],
    ) -> Result<(), GraphError> {
        // A placeholder stands for an unknown type, or for a known one whose params are of a
        // newer type_version than this build reads (the loader keeps those too; undo of a
        // deletion and paste bring them back here).
        if let Some(m) = self.registry.get(type_id) {
            let current = m.info().type_version;
            if type_version <= current {
                return Err(GraphError::BadParams(format!(
                    "module type {type_id} is known at type_version {current}; a placeholder \
                     stands for an unknown type or a newer version"
                )));
            }
        }
        if self.nodes.contains_key(&id) {
            return Err(GraphError::DuplicateId(id));
        }
        let rev = self.bump();
        // Line ends as the rest of a saved file has them (a CRLF file's placeholder had kept
        // its \r\n inside an otherwise \n file).
        let params = PlaceholderParams {
            type_version,
            text: params_text.replace("\r\n", "\n"),
        };
        self.nodes.insert(
            id,
            Node {
                id,
                name: name.to_string(),
                type_id: type_id.to_string(),
                params: Box::new(params),
                pos,
                params_rev: rev,
            },
        );
        self.next_id = self.next_id.max(id + 1);
        Ok(())
    }

    /// Whether node `id` is a placeholder (errors when there is no such node).
    pub fn is_placeholder(&self, id: NodeId) -> Result<bool, GraphError> {
        Ok(self
            .nodes
            .get(&id)
            .ok_or(GraphError::NoNode(id))?
            .placeholder()
            .is_some())
    }

    /// The port names a placeholder's links use, `(inputs, outputs)`, sorted: the pins an
    /// editor can draw for it (its real ports are unknown). `None` for a node that is not a
    /// placeholder or does not exist.
    pub fn placeholder_ports(&self, id: NodeId) -> Option<(Vec<String>, Vec<String>)> {
        self.nodes.get(&id)?.placeholder()?;
        let names = |into: bool| -> Vec<String> {
            let set: BTreeSet<&str> = self
                .links
                .iter()
                .filter_map(|l| {
                    let (end, _) = if into {
                        (&l.to, &l.from)
                    } else {
                        (&l.from, &l.to)
                    };
                    (end.0 == id).then_some(end.1.as_str())
                })
                .collect();
            set.into_iter().map(String::from).collect()
        };
        Some((names(true), names(false)))
    }

    /// Removes a node and its links.
    pub fn remove_node(&mut self, id: NodeId) -> Result<(), GraphError> {
        self.nodes.remove(&id).ok_or(GraphError::NoNode(id))?;
        self.links.retain(|l| l.from.0 != id && l.to.0 != id);
        Ok(())
    }

    pub fn node(&self, id: NodeId) -> Option<&Node> {
        self.nodes.get(&id)
    }
    pub fn nodes(&self) -> impl Iterator<Item = &Node> {
        self.nodes.values()
    }
    pub fn links(&self) -> impl Iterator<Item = &Link> {
        self.links.iter()
    }
    /// The first node with this name.
    /// The name of node `id` (empty when there is none), for messages.
    fn name_of(&self, id: NodeId) -> String {
        self.nodes
            .get(&id)
            .map_or_else(String::new, |n| n.name.clone())
    }
    pub fn node_by_name(&self, name: &str) -> Option<&Node> {
        self.nodes.values().find(|n| n.name == name)
    }
    pub fn set_pos(&mut self, id: NodeId, pos: [f32; 2]) -> Result<(), GraphError> {
        self.nodes.get_mut(&id).ok_or(GraphError::NoNode(id))?.pos = pos;
        Ok(())
    }
    pub fn rename(&mut self, id: NodeId, name: &str) -> Result<(), GraphError> {
        self.nodes.get_mut(&id).ok_or(GraphError::NoNode(id))?.name = name.to_string();
        Ok(())
    }

    /// Replaces a node's params (validated); the node and its downstream re-run on the next
    /// evaluation. Setting equal params is a no-op and invalidates nothing.
    pub fn set_params(&mut self, id: NodeId, params: Box<dyn Params>) -> Result<(), GraphError> {
        let node = self.nodes.get(&id).ok_or(GraphError::NoNode(id))?;
        let module = self.module(&node.type_id)?;
        if params.as_any().type_id() != module.default_params().as_any().type_id() {
            return Err(GraphError::BadParams(format!(
                "params of the wrong type for {}",
                node.type_id
            )));
        }
        // Unchanged params keep their revision (no re-run). Equal as values is not enough:
        // `0.0 == -0.0`, but an isovalue of −0.0 puts tied voxels on the other side (see
        // `modules/surface/mc.rs`), so the saved text must be the same too.
        if node.placeholder().is_some() {
            return Err(GraphError::BadParams(format!(
                "node {id} is kept as a placeholder (its type unknown or its params of a newer \
                 voxflow): its params are saved back unchanged and cannot be edited here"
            )));
        }
        if node.params.eq_dyn(params.as_ref()) && node.params.to_ron() == params.to_ron() {
            return Ok(());
        }
        params
            .validate()
            .map_err(|e| GraphError::BadParams(e.to_string()))?;
        let rev = self.bump();
        let node = self.nodes.get_mut(&id).ok_or(GraphError::NoNode(id))?;
        node.params = params;
        node.params_rev = rev;
        Ok(())
    }

    /// Edits typed params in place through a closure (convenience over `set_params`).
    pub fn edit_params<P: Params + Clone>(
        &mut self,
        id: NodeId,
        f: impl FnOnce(&mut P),
    ) -> Result<(), GraphError> {
        let node = self.nodes.get(&id).ok_or(GraphError::NoNode(id))?;
        let mut p = node
            .params_as::<P>()
            .ok_or_else(|| GraphError::BadParams(format!("node {id} has other params")))?
            .clone();
        f(&mut p);
        self.set_params(id, Box::new(p))
    }

    /// The port spec of a node's input or output.
    pub fn port(&self, id: NodeId, port: &str, output: bool) -> Result<PortSpec, GraphError> {
        let node = self.nodes.get(&id).ok_or(GraphError::NoNode(id))?;
        let info = self.module(&node.type_id)?.info();
        let ports = if output { &info.outputs } else { &info.inputs };
        ports
            .iter()
            .find(|p| p.name == port)
            .cloned()
            .ok_or_else(|| GraphError::NoPort {
                node: id,
                type_id: node.type_id.clone(),
                dir: if output { "output" } else { "input" },
                port: port.to_string(),
                known: if ports.is_empty() {
                    "none".to_string()
                } else {
                    ports.iter().map(|p| p.name).collect::<Vec<_>>().join(", ")
                },
            })
    }

    /// Links `from`'s output port to `to`'s input port after checking ports, types, fan-in
    /// and cycles.
    ///
    /// A placeholder's ports are unknown: a link to or from one is accepted by port name; the
    /// known end's port must exist (and its fan-in holds), types are not checked, and a
    /// placeholder's input takes any number of links. Cycles are refused as always.
    pub fn connect(
        &mut self,
        from: NodeId,
        from_port: &str,
        to: NodeId,
        to_port: &str,
    ) -> Result<(), GraphError> {
        let out = if self.is_placeholder(from)? {
            None
        } else {
            Some(self.port(from, from_port, true)?)
        };
        let inp = if self.is_placeholder(to)? {
            None
        } else {
            Some(self.port(to, to_port, false)?)
        };
        if let (Some(out), Some(inp)) = (&out, &inp) {
            if out.ty != inp.ty {
                return Err(GraphError::TypeMismatch {
                    from: from_port.to_string(),
                    from_ty: out.ty.name(),
                    to: to_port.to_string(),
                    to_ty: inp.ty.name(),
                });
            }
        }
        let link = Link {
            from: (from, from_port.to_string()),
            to: (to, to_port.to_string()),
        };
        if self.links.contains(&link) {
            return Err(GraphError::DuplicateLink);
        }
        let single = inp.as_ref().is_some_and(|i| !i.multi);
        if single && self.links.iter().any(|l| l.to == link.to) {
            return Err(GraphError::InputTaken {
                node: to,
                name: self.name_of(to),
                port: to_port.to_string(),
            });
        }
        if from == to || self.upstream(from).contains(&to) {
            return Err(GraphError::Cycle {
                from,
                from_name: self.name_of(from),
                to,
                to_name: self.name_of(to),
            });
        }
        self.links.insert(link);
        self.bump();
        Ok(())
    }

    /// Removes a link; returns whether it existed.
    pub fn disconnect(&mut self, link: &Link) -> bool {
        self.links.remove(link)
    }

    /// Links into a node's input port, in deterministic (sorted) order.
    pub fn links_into<'a>(&'a self, id: NodeId, port: &'a str) -> impl Iterator<Item = &'a Link> {
        self.links
            .iter()
            .filter(move |l| l.to.0 == id && l.to.1 == port)
    }

    /// Every node upstream of `id` (excluding `id`).
    pub fn upstream(&self, id: NodeId) -> BTreeSet<NodeId> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            for l in self.links.iter().filter(|l| l.to.0 == n) {
                if seen.insert(l.from.0) {
                    stack.push(l.from.0);
                }
            }
        }
        seen
    }

    /// Every node downstream of `id` (excluding `id`).
    pub fn downstream(&self, id: NodeId) -> BTreeSet<NodeId> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            for l in self.links.iter().filter(|l| l.from.0 == n) {
                if seen.insert(l.to.0) {
                    stack.push(l.to.0);
                }
            }
        }
        seen
    }

    /// Ids of the sink nodes (viewers, exports).
    pub fn sinks(&self) -> Vec<NodeId> {
        self.nodes
            .values()
            .filter(|n| self.registry.get(&n.type_id).is_some_and(|m| m.info().sink))
            .map(|n| n.id)
            .collect()
    }

    /// The nodes needed by `sinks`, in a topological order (inputs first, ties by id).
    pub fn schedule(&self, sinks: &[NodeId]) -> Vec<NodeId> {
        let mut needed = BTreeSet::new();
        for &s in sinks {
            if self.nodes.contains_key(&s) {
                needed.insert(s);
                needed.extend(self.upstream(s));
            }
        }
        // Kahn's algorithm restricted to the needed set; the graph is acyclic by construction.
        let mut indeg: BTreeMap<NodeId, usize> = needed.iter().map(|&n| (n, 0)).collect();
        for l in &self.links {
            if needed.contains(&l.from.0) && needed.contains(&l.to.0) {
                *indeg.entry(l.to.0).or_default() += 1;
            }
        }
        let mut ready: BTreeSet<NodeId> = indeg
            .iter()
            .filter(|(_, &d)| d == 0)
            .map(|(&n, _)| n)
            .collect();
        let mut order = Vec::with_capacity(needed.len());
        while let Some(n) = ready.pop_first() {
            order.push(n);
            for l in self.links.iter().filter(|l| l.from.0 == n) {
                if let Some(d) = indeg.get_mut(&l.to.0) {
                    *d -= 1;
                    if *d == 0 {
                        ready.insert(l.to.0);
                    }
                }
            }
        }
        order
    }

    // ----- Editing helpers for the editor (copy/paste, duplicate, undo of removal) -----

    /// A copy to hand to an evaluation worker or keep on an undo stack. `Network` is `Clone`
    /// and this is that clone: params are small structs, the registry is shared by `Arc`,
    /// and no data (fields, meshes) lives in a network — outputs live in the evaluator.
    pub fn snapshot(&self) -> Network {
        self.clone()
    }

    /// The nodes `ids` (same ids, names, params, positions) and the links between them, as a
    /// network of their own over the same registry: what a copy puts on the clipboard
    /// (`project::to_string` of it is the clipboard text). Links to nodes outside the
    /// selection are left out.
    pub fn subnetwork(&self, ids: &[NodeId]) -> Result<Network, GraphError> {
        let mut sub = Network::new(self.registry.clone());
        for &id in ids {
            let node = self.nodes.get(&id).ok_or(GraphError::NoNode(id))?;
            sub.nodes.insert(id, node.clone());
        }
        sub.links = self
            .links
            .iter()
            .filter(|l| sub.nodes.contains_key(&l.from.0) && sub.nodes.contains_key(&l.to.0))
            .cloned()
            .collect();
        sub.next_id = sub.nodes.keys().next_back().map_or(1, |&id| id + 1);
        sub.rev_counter = self.rev_counter;
        Ok(sub)
    }

    /// Inserts every node of `other` under a fresh id (positions moved by `offset`) and its
    /// links between them: paste. Returns the map from `other`'s ids to the new ids. All or
    /// nothing: on an error (a type unknown here, a port that does not exist) this network is
    /// unchanged.
    pub fn merge(
        &mut self,
        other: &Network,
        offset: [f32; 2],
    ) -> Result<BTreeMap<NodeId, NodeId>, GraphError> {
        let mut next = self.clone();
        let mut map = BTreeMap::new();
        for node in other.nodes.values() {
            let id = next.next_id;
            let pos = [node.pos[0] + offset[0], node.pos[1] + offset[1]];
            match node.placeholder() {
                Some(p) => next.insert_placeholder(
                    id,
                    &node.type_id,
                    p.type_version,
                    &node.name,
                    &p.text,
                    pos,
                )?,
                None => {
                    let module = next.module(&node.type_id)?;
                    let same_type = module.default_params().as_any().type_id()
                        == node.params.as_any().type_id();
                    if !same_type {
                        return Err(GraphError::BadParams(format!(
                            "params of node {} are not those of {} in this registry",
                            node.id, node.type_id
                        )));
                    }
                    next.insert_node(id, &node.type_id, &node.name, node.params.clone(), pos)?
                }
            }
            map.insert(node.id, id);
        }
        for l in &other.links {
            let (Some(&from), Some(&to)) = (map.get(&l.from.0), map.get(&l.to.0)) else {
                continue;
            };
            next.connect(from, &l.from.1, to, &l.to.1)?;
        }
        *self = next;
        Ok(map)
    }

    /// Copies the nodes `ids` with fresh ids, moved by `offset`, with the links between them
    /// (not those to the rest of the network): duplicate, or copy + paste in one network.
    /// Returns the map from the original ids to the copies' ids.
    pub fn duplicate(
        &mut self,
        ids: &[NodeId],
        offset: [f32; 2],
    ) -> Result<BTreeMap<NodeId, NodeId>, GraphError> {
        let sub = self.subnetwork(ids)?;
        self.merge(&sub, offset)
    }

    /// Removes the nodes `ids` and every link touching them, returning what is needed to
    /// put them back ([`Network::restore`], an undo). All or nothing: an unknown id removes
    /// nothing.
    pub fn remove_nodes(&mut self, ids: &[NodeId]) -> Result<Removed, GraphError> {
        if let Some(&id) = ids.iter().find(|id| !self.nodes.contains_key(id)) {
            return Err(GraphError::NoNode(id));
        }
        let gone: BTreeSet<NodeId> = ids.iter().copied().collect();
        let nodes = gone.iter().filter_map(|id| self.nodes.remove(id)).collect();
        let (links, kept): (BTreeSet<Link>, BTreeSet<Link>) = std::mem::take(&mut self.links)
            .into_iter()
            .partition(|l| gone.contains(&l.from.0) || gone.contains(&l.to.0));
        self.links = kept;
        self.bump();
        Ok(Removed {
            nodes,
            links: links.into_iter().collect(),
        })
    }

    /// Puts back what [`Network::remove_nodes`] removed, under the same ids (ids are never
    /// reused, so they are still free) and with the same links. The restored nodes get a
    /// new params revision, so they re-run on the next evaluation. All or nothing.
    pub fn restore(&mut self, removed: Removed) -> Result<(), GraphError> {
        let mut next = self.clone();
        for node in removed.nodes {
            if next.nodes.contains_key(&node.id) {
                return Err(GraphError::DuplicateId(node.id));
            }
            if node.placeholder().is_none() {
                next.module(&node.type_id)?;
            }
            let rev = next.bump();
            next.next_id = next.next_id.max(node.id + 1);
            next.nodes.insert(
                node.id,
                Node {
                    params_rev: rev,
                    ..node
                },
            );
        }
        for l in removed.links {
            next.connect(l.from.0, &l.from.1, l.to.0, &l.to.1)?;
        }
        *self = next;
        Ok(())
    }
}

/// Nodes and links taken out by [`Network::remove_nodes`], for [`Network::restore`].
#[derive(Clone, Debug)]
pub struct Removed {
    pub nodes: Vec<Node>,
    /// Every link that touched a removed node (also those from or to nodes that stayed).
    pub links: Vec<Link>,
}
