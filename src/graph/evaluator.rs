//! Demand-driven evaluation with revision-keyed caching (VTK's MTime idea).
//!
//! Only nodes upstream of the requested sinks run. Each output carries the revision it was
//! computed from; a node re-runs only when its params revision or an input revision changed.
//! A failed node keeps its error and is not retried until its key changes; nodes downstream
//! of it are *blocked* and say why; the rest of the network still runs. Counters per node
//! (runs, cache hits, milliseconds) prove what ran.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::module::{GpuProvider, NodeError, RunContext};
use super::network::{Network, NodeId};
use super::value::{Inputs, Value};

/// Per-node counters over the evaluator's lifetime.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NodeStats {
    pub runs: u64,
    pub cache_hits: u64,
    /// Total milliseconds spent running.
    pub ms: f64,
    /// Milliseconds of the last run.
    pub last_ms: f64,
}

/// A node's state after the last evaluation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum NodeStatus {
    /// Outputs are up to date.
    Ready,
    /// The node's own run failed (not retried until its params or inputs change).
    Failed(String),
    /// An input is missing or failed upstream.
    Blocked(String),
    /// No requested sink needs this node; it did not run.
    NotNeeded,
}

#[derive(Clone, PartialEq, Eq, Debug)]
struct CacheKey {
    params_rev: u64,
    inputs: Vec<(String, Vec<u64>)>,
    /// [`super::Module::external_key`]: the identity of the files the node reads.
    external: Option<u64>,
}

struct CacheEntry {
    key: CacheKey,
    /// Output values with the revision assigned when they were computed.
    result: Result<Vec<(&'static str, Value, u64)>, String>,
    /// What the run reported besides its outputs ([`super::Outputs::with_info`]).
    info: serde_json::Map<String, serde_json::Value>,
}

/// Evaluates networks, caching outputs between calls.
pub struct Evaluator {
    cache: HashMap<NodeId, CacheEntry>,
    stats: BTreeMap<NodeId, NodeStats>,
    status: BTreeMap<NodeId, NodeStatus>,
    notes: BTreeMap<NodeId, Vec<String>>,
    next_rev: u64,
    pub gpu: GpuProvider,
    /// Set to stop long kernels early; shared so another thread (the editor's UI) can set it
    /// while this evaluator runs on a worker.
    pub cancel: Arc<AtomicBool>,
    pub base_dir: std::path::PathBuf,
    /// Where exports with relative paths go (`None`: the project folder).
    pub out_dir: Option<std::path::PathBuf>,
    /// Called with (node, fraction done) while long kernels run (a GUI shows it on the node).
    pub on_progress: Option<Box<dyn Fn(NodeId, f32) + Send + Sync>>,
}

impl Default for Evaluator {
    fn default() -> Self {
        Evaluator::new(GpuProvider::default())
    }
}

impl Evaluator {
    pub fn new(gpu: GpuProvider) -> Self {
        Evaluator {
            cache: HashMap::new(),
            stats: BTreeMap::new(),
            status: BTreeMap::new(),
            notes: BTreeMap::new(),
            next_rev: 1,
            gpu,
            cancel: Arc::new(AtomicBool::new(false)),
            base_dir: std::path::PathBuf::from("."),
            out_dir: None,
            on_progress: None,
        }
    }

    pub fn stats(&self) -> &BTreeMap<NodeId, NodeStats> {
        &self.stats
    }
    pub fn node_stats(&self, id: NodeId) -> NodeStats {
        self.stats.get(&id).cloned().unwrap_or_default()
    }
    pub fn status(&self, id: NodeId) -> NodeStatus {
        self.status
            .get(&id)
            .cloned()
            .unwrap_or(NodeStatus::NotNeeded)
    }
    /// The notes of a node's last run ([`super::Outputs::with_note`]); empty if none.
    pub fn notes(&self, id: NodeId) -> &[String] {
        if !matches!(self.status.get(&id), Some(NodeStatus::Ready)) {
            return &[];
        }
        self.notes.get(&id).map_or(&[], |v| v.as_slice())
    }
    pub fn statuses(&self) -> &BTreeMap<NodeId, NodeStatus> {
        &self.status
    }
    /// Forgets everything: cache, statuses, notes and counters (the editor, on opening
    /// another project: a cache entry is keyed by node id and param revision, which restart
    /// in every network).
    pub fn clear(&mut self) {
        self.cache.clear();
        self.status.clear();
        self.notes.clear();
        self.stats.clear();
    }

    /// Forgets the cached results of `ids`, so that the next evaluation runs them again (an
    /// export asked for again writes its file again, wherever the run now writes).
    pub fn forget(&mut self, ids: &[NodeId]) {
        for id in ids {
            self.cache.remove(id);
        }
    }

    /// Resets the counters (not the cache).
    pub fn reset_stats(&mut self) {
        self.stats.clear();
    }

    /// Nodes whose external inputs (files on disk, see [`super::Module::external_key`])
    /// changed since they last ran: the next evaluation re-runs them and their downstream.
    /// Cheap (file metadata only), so an editor can poll it (e.g. when its window regains
    /// focus, or once a second) and schedule an evaluation when it is not empty. Nodes that
    /// never ran are not listed. Paths resolve against [`Evaluator::base_dir`].
    pub fn stale_external(&self, net: &Network) -> Vec<NodeId> {
        net.nodes()
            .filter(|n| {
                let Some(entry) = self.cache.get(&n.id) else {
                    return false;
                };
                let Some(module) = net.registry().get(&n.type_id) else {
                    return false;
                };
                entry.key.params_rev == n.params_rev()
                    && entry.key.external != module.external_key(n.params.as_ref(), &self.base_dir)
            })
            .map(|n| n.id)
            .collect()
    }

    /// An output value of a node from the last evaluation.
    pub fn output(&self, id: NodeId, port: &str) -> Option<&Value> {
        let entry = self.cache.get(&id)?;
        let outs = entry.result.as_ref().ok()?;
        outs.iter().find(|(p, _, _)| *p == port).map(|(_, v, _)| v)
    }

    /// What a node reported in the run that made its current outputs; `None` when it reported
    /// nothing or the last evaluation left it failed, blocked or not needed (an older run's
    /// info would describe outputs that no viewer shows any more).
    pub fn info(&self, id: NodeId) -> Option<&serde_json::Map<String, serde_json::Value>> {
        if !matches!(self.status.get(&id), Some(NodeStatus::Ready)) {
            return None;
        }
        let entry = self.cache.get(&id)?;
        (entry.result.is_ok() && !entry.info.is_empty()).then_some(&entry.info)
    }

    /// Evaluates what `sinks` need. Returns the sinks' statuses; per-node statuses and
    /// counters are available afterwards.
    pub fn evaluate(&mut self, net: &Network, sinks: &[NodeId]) -> Vec<(NodeId, NodeStatus)> {
        let order = net.schedule(sinks);
        // Forget nodes that left the network.
        self.cache.retain(|id, _| net.node(*id).is_some());
        self.status.retain(|id, _| net.node(*id).is_some());
        for n in net.nodes() {
            self.status.entry(n.id).or_insert(NodeStatus::NotNeeded);
        }
        let scheduled: std::collections::BTreeSet<NodeId> = order.iter().copied().collect();
        for n in net.nodes() {
            if !scheduled.contains(&n.id) {
                self.status.insert(n.id, NodeStatus::NotNeeded);
            }
        }
        for id in order {
            let status = self.evaluate_node(net, id);
            self.status.insert(id, status);
        }
        sinks.iter().map(|&s| (s, self.status(s))).collect()
    }

    fn evaluate_node(&mut self, net: &Network, id: NodeId) -> NodeStatus {
        let Some(node) = net.node(id) else {
            return NodeStatus::Blocked(format!("no node {id}"));
        };
        // A placeholder never runs: a type this build does not know, or a known one whose
        // params are of a newer type version (checked first: its module would misread them).
        let module = net.registry().get(&node.type_id).cloned();
        if let Some(p) = node.placeholder() {
            return NodeStatus::Failed(super::placeholder::placeholder_reason(
                &node.type_id,
                p.type_version,
                module.as_ref().map(|m| m.info().type_version),
            ));
        }
        let Some(module) = module else {
            // A node whose type left the registry.
            return NodeStatus::Failed(super::placeholder::unknown_type_message(&node.type_id));
        };
        let info = module.info();
        // Gather inputs and their revisions; stop at the first missing or failed input, except
        // on a multi input (a viewer's scene), which goes on with the links that are ready
        // and says which it drew without (as the editor's viewer does).
        let mut inputs = Inputs::default();
        let mut key_inputs = Vec::new();
        let mut left_out: Vec<String> = Vec::new();
        for spec in &info.inputs {
            let mut vals = Vec::new();
            let mut revs = Vec::new();
            let mut first_reason = None;
            // What was left out, in the cache key: a source left out, back, or failing
            // otherwise is a different scene and a different note.
            let mut left_key: Vec<u64> = Vec::new();
            for link in net.links_into(id, spec.name) {
                let (src, port) = (&link.from.0, &link.from.1);
                let src_name = net.node(*src).map_or("?", |n| n.name.as_str());
                let why = match self.status.get(src) {
                    Some(NodeStatus::Failed(e)) => Some(format!(
                        "input `{}`: node {src} \"{src_name}\" failed: {e}",
                        spec.name
                    )),
                    Some(NodeStatus::Blocked(e)) => Some(format!(
                        "input `{}`: node {src} \"{src_name}\" is blocked ({e})",
                        spec.name
                    )),
                    _ => None,
                };
                if let Some(why) = why {
                    if !spec.multi {
                        return NodeStatus::Blocked(why);
                    }
                    left_out.push(format!("drawn without node {src} \"{src_name}\" ({why})"));
                    use std::hash::{Hash, Hasher};
                    let mut hs = std::collections::hash_map::DefaultHasher::new();
                    why.hash(&mut hs);
                    left_key.extend([*src, hs.finish()]);
                    first_reason.get_or_insert(why);
                    continue;
                }
                let outs = match (self.status.get(src), self.cache.get(src)) {
                    (Some(NodeStatus::Ready), Some(CacheEntry { result: Ok(o), .. })) => o,
                    _ => {
                        return NodeStatus::Blocked(format!(
                            "input `{}` waits for node {src} \"{src_name}\", which is not ready",
                            spec.name
                        ))
                    }
                };
                match outs.iter().find(|(p, _, _)| p == port) {
                    Some((_, v, rev)) => {
                        vals.push(v.clone());
                        revs.push(*rev);
                    }
                    None => {
                        return NodeStatus::Blocked(format!(
                            "input `{}`: node {src} \"{src_name}\" produced no `{port}`",
                            spec.name
                        ))
                    }
                }
            }
            if vals.is_empty() && !spec.optional {
                return NodeStatus::Blocked(
                    first_reason
                        .unwrap_or_else(|| format!("input `{}` is not connected", spec.name)),
                );
            }
            key_inputs.push((spec.name.to_string(), revs));
            if !left_key.is_empty() {
                key_inputs.push((format!("{} left out", spec.name), left_key));
            }
            inputs.ports.push((spec.name, vals));
        }
        let key = CacheKey {
            params_rev: node.params_rev(),
            inputs: key_inputs,
            external: module.external_key(node.params.as_ref(), &self.base_dir),
        };
        let stats = self.stats.entry(id).or_default();
        if let Some(entry) = self.cache.get(&id) {
            if entry.key == key {
                stats.cache_hits += 1;
                return match &entry.result {
                    Ok(_) => NodeStatus::Ready,
                    Err(e) => NodeStatus::Failed(e.clone()),
                };
            }
        }
        let on_progress = &self.on_progress;
        let progress = move |f: f32| {
            if let Some(cb) = on_progress {
                cb(id, f);
            }
        };
        let ctx = RunContext {
            gpu: &self.gpu,
            base_dir: self.base_dir.clone(),
            out_dir: self
                .out_dir
                .clone()
                .unwrap_or_else(|| self.base_dir.clone()),
            cancel: &self.cancel,
            progress: &progress,
        };
        let t0 = Instant::now();
        let result = module.run(node.params.as_ref(), &inputs, &ctx);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        stats.runs += 1;
        stats.ms += ms;
        stats.last_ms = ms;
        let mut node_info = serde_json::Map::new();
        self.notes.remove(&id);
        let result = match result {
            Ok(outs) => {
                node_info = outs.info;
                let notes: Vec<String> = left_out.into_iter().chain(outs.notes).collect();
                if !notes.is_empty() {
                    self.notes.insert(id, notes);
                }
                let mut v = Vec::new();
                for (port, value) in outs.ports {
                    let declared = info.outputs.iter().find(|p| p.name == port);
                    if declared.map(|p| p.ty) != Some(value.port_type()) {
                        return self.fail(
                            id,
                            key,
                            format!("internal: node produced undeclared output `{port}`"),
                        );
                    }
                    v.push((port, value, self.next_rev));
                    self.next_rev += 1;
                }
                Ok(v)
            }
            Err(NodeError::Cancelled) => {
                // Not cached: a cancelled run is retried next time.
                self.cache.remove(&id);
                return NodeStatus::Failed("cancelled".into());
            }
            Err(NodeError::Failed(e)) => Err(e),
        };
        let status = match &result {
            Ok(_) => NodeStatus::Ready,
            Err(e) => NodeStatus::Failed(e.clone()),
        };
        self.cache.insert(
            id,
            CacheEntry {
                key,
                result,
                info: node_info,
            },
        );
        status
    }

    fn fail(&mut self, id: NodeId, key: CacheKey, msg: String) -> NodeStatus {
        self.cache.insert(
            id,
            CacheEntry {
                key,
                result: Err(msg.clone()),
                info: serde_json::Map::new(),
            },
        );
        NodeStatus::Failed(msg)
    }
}
