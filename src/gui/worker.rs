//! The evaluation worker: one thread owning an [`Evaluator`] (so its cache lives across
//! edits), fed clones of the network tagged with the edit generation they were taken at.
//!
//! The UI never waits: it sends a [`Request`] (at most one per frame; requests that pile up
//! while the worker is busy are dropped but the newest), sets the evaluator's cancel flag so
//! a long kernel of an older snapshot stops early, and polls for a [`Outcome`]. Outcomes of
//! an older generation than the newest request are discarded by the UI.
//!
//! Viewers are not evaluated here: the worker evaluates what feeds them (their scene
//! inputs) and hands the renderables back; the UI renders them itself on eframe's device.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex};

use crate::data::{Renderable, ScalarField, TransferFunction};
use crate::graph::{Evaluator, GpuProvider, Network, NodeId, NodeStats, NodeStatus, Value};

/// What the UI asks for.
pub struct Request {
    /// The document the network belongs to (the editor's count of documents opened): a new
    /// one clears the evaluator's cache first.
    pub doc: u64,
    pub generation: u64,
    pub net: Network,
    /// Nodes whose outputs the UI needs (the viewers' scene sources, colour maps).
    pub targets: Vec<NodeId>,
    /// Viewer nodes: their scene inputs are collected into [`Outcome::scenes`].
    pub viewers: Vec<NodeId>,
    /// Colour-map nodes: their field input's histogram and their output go into the outcome.
    pub colormaps: Vec<NodeId>,
    pub base_dir: std::path::PathBuf,
    /// Where exports with relative paths are written (`None`: the project's folder), and the
    /// exports to run again even where nothing changed (File › Run exports).
    pub out_dir: Option<std::path::PathBuf>,
    pub rerun: Vec<NodeId>,
}

/// A histogram of a field's finite values over the colour map's range (for the
/// transfer-function editor, whose x axis is that range: a control point at x sits over the
/// values it colours).
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// The binned range: the colour map's, or the field's when there is no colour map.
    pub min: f64,
    pub max: f64,
    pub counts: Vec<u64>,
    /// The field's finite value range.
    pub data_min: f64,
    pub data_max: f64,
    /// Sampled finite values below `min` and above `max` (drawn at the map's ends' colours).
    pub below: u64,
    pub above: u64,
}

/// Bins used for the editor's histograms.
pub const HISTOGRAM_BINS: usize = 128;

impl Histogram {
    /// Histogram of `field` over `range` (the colour map's; `None`: the field's value range),
    /// sampling at most ~2 M voxels.
    pub fn of(field: &ScalarField, range: Option<(f64, f64)>) -> Histogram {
        let (data_min, data_max) = field.value_range();
        let (min, max) = range
            .filter(|(lo, hi)| lo.is_finite() && hi.is_finite() && hi >= lo)
            .unwrap_or((data_min, data_max));
        let (mut below, mut above) = (0, 0);
        let mut counts = vec![0u64; HISTOGRAM_BINS];
        let n = field.len();
        let stride = (n / 2_000_000).max(1);
        let scale = if max > min {
            HISTOGRAM_BINS as f64 / (max - min)
        } else {
            0.0
        };
        let mut i = 0;
        while i < n {
            let v = field.voxels().get_f64(i);
            if v < min {
                below += 1;
            } else if v > max {
                above += 1;
            } else if v.is_finite() {
                let b = (((v - min) * scale) as usize).min(HISTOGRAM_BINS - 1);
                counts[b] += 1;
            }
            i += stride;
        }
        Histogram {
            min,
            max,
            counts,
            data_min,
            data_max,
            below,
            above,
        }
    }
}

/// A colour map's output and the histogram of its input field.
pub type ColormapView = (Option<Arc<TransferFunction>>, Option<Arc<Histogram>>);

/// What the worker sends back after an evaluation.
pub struct Outcome {
    pub doc: u64,
    pub generation: u64,
    pub statuses: BTreeMap<NodeId, NodeStatus>,
    pub stats: BTreeMap<NodeId, NodeStats>,
    /// Per viewer: the renderables on its scene input, in link order.
    pub scenes: BTreeMap<NodeId, Vec<Arc<Renderable>>>,
    /// Per colour map: its output and the histogram of its input field.
    pub colormaps: BTreeMap<NodeId, ColormapView>,
    /// What each node reported in its last successful run (measured quantities), and its notes
    /// for the user: the same as in `voxflow run`'s `report.json`.
    pub infos: BTreeMap<NodeId, serde_json::Map<String, serde_json::Value>>,
    pub notes: BTreeMap<NodeId, Vec<String>>,
    pub ms: f64,
}

/// What the worker sends the UI.
enum Reply {
    Outcome(Outcome),
    /// Nodes whose files changed on disk since they ran (polled about once a second).
    Stale(Vec<NodeId>),
}

/// Progress shared with the UI while an evaluation runs.
#[derive(Default)]
pub struct Progress {
    /// Fraction done per node that reported progress in the current run.
    pub nodes: BTreeMap<NodeId, f32>,
    /// Generation being evaluated (`None` when idle).
    pub running: Option<u64>,
}

/// The UI's handle on the worker thread.
pub struct Worker {
    tx: Option<Sender<Request>>,
    rx: Receiver<Reply>,
    cancel: Arc<AtomicBool>,
    /// The latest list of nodes whose input files changed on disk (empty: none).
    pub stale: Vec<NodeId>,
    pub progress: Arc<Mutex<Progress>>,
    /// Number of requests sent (tests assert on it).
    pub requests: u64,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Worker {
    /// Starts the worker with the given GPU provider (eframe's device in the app).
    /// `wake` is called when progress or an outcome is available (the UI requests a repaint).
    pub fn start(gpu: GpuProvider, wake: Arc<dyn Fn() + Send + Sync>) -> Worker {
        let (tx, req_rx) = mpsc::channel::<Request>();
        let (out_tx, rx) = mpsc::channel::<Reply>();
        let mut ev = Evaluator::new(gpu);
        let cancel = ev.cancel.clone();
        let progress = Arc::new(Mutex::new(Progress::default()));
        let p2 = progress.clone();
        let w2 = wake.clone();
        ev.on_progress = Some(Box::new(move |id, f| {
            lock(&p2).nodes.insert(id, f);
            w2();
        }));
        let p3 = progress.clone();
        let thread = std::thread::Builder::new()
            .name("voxflow-eval".into())
            .spawn(move || worker_loop(ev, req_rx, out_tx, p3, wake))
            .ok();
        Worker {
            tx: Some(tx),
            rx,
            cancel,
            stale: vec![],
            progress,
            requests: 0,
            thread,
        }
    }

    /// Sends a request; an evaluation of an older snapshot still running is cancelled.
    pub fn request(&mut self, req: Request) {
        // Cancel first, then send: the worker clears the flag when it picks the new request.
        if lock(&self.progress).running.is_some() {
            self.cancel.store(true, Ordering::Relaxed);
        }
        self.requests += 1;
        if let Some(tx) = &self.tx {
            let _ = tx.send(req);
        }
    }

    /// Cancels the running evaluation (the user's Cancel button).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The newest outcome available, if any (older ones are skipped); updates [`Self::stale`].
    pub fn poll(&mut self) -> Option<Outcome> {
        let mut last = None;
        loop {
            match self.rx.try_recv() {
                Ok(Reply::Outcome(o)) => {
                    // An evaluation re-ran what was stale.
                    self.stale.clear();
                    last = Some(o);
                }
                Ok(Reply::Stale(s)) => self.stale = s,
                Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => return last,
            }
        }
    }

    /// Whether an evaluation is running.
    pub fn busy(&self) -> bool {
        lock(&self.progress).running.is_some()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Whether a node's outputs are this evaluation's: the cache keeps a failed or blocked
/// node's last good outputs, which a viewer must not show as if current (the old brain had
/// stayed on screen after its file was gone).
fn ready(ev: &Evaluator, id: NodeId) -> bool {
    ev.status(id) == NodeStatus::Ready
}

fn worker_loop(
    mut ev: Evaluator,
    rx: Receiver<Request>,
    tx: Sender<Reply>,
    progress: Arc<Mutex<Progress>>,
    wake: Arc<dyn Fn() + Send + Sync>,
) {
    // Histograms by field identity and range: a restyle does not rebin an unchanged field.
    let mut hist_cache: Vec<(Arc<ScalarField>, Arc<Histogram>)> = Vec::new();
    let mut last_net: Option<Network> = None;
    let mut reported: Vec<NodeId> = vec![];
    let mut doc: Option<u64> = None;
    loop {
        let mut req = match rx.recv_timeout(std::time::Duration::from_secs(1)) {
            Ok(r) => r,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                // Idle: look for input files that changed on disk (metadata only).
                if let Some(net) = &last_net {
                    let stale = ev.stale_external(net);
                    if stale != reported {
                        reported = stale.clone();
                        if tx.send(Reply::Stale(stale)).is_err() {
                            return;
                        }
                        wake();
                    }
                }
                continue;
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        };
        // Only the newest snapshot matters.
        while let Ok(newer) = rx.try_recv() {
            req = newer;
        }
        {
            let mut p = lock(&progress);
            p.running = Some(req.generation);
            p.nodes.clear();
        }
        ev.cancel.store(false, Ordering::Relaxed);
        if doc != Some(req.doc) {
            // Another document: its node ids and param revisions say nothing of this cache.
            ev.clear();
            hist_cache.clear();
            doc = Some(req.doc);
        }
        ev.base_dir = req.base_dir.clone();
        ev.out_dir = req.out_dir.clone();
        ev.forget(&req.rerun);
        let t0 = std::time::Instant::now();
        ev.evaluate(&req.net, &req.targets);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let mut scenes = BTreeMap::new();
        for &v in &req.viewers {
            let items = req
                .net
                .links_into(v, "scene")
                .filter(|l| ready(&ev, l.from.0))
                .filter_map(|l| match ev.output(l.from.0, &l.from.1) {
                    Some(Value::Scene(s)) => Some(s.clone()),
                    _ => None,
                })
                .collect();
            scenes.insert(v, items);
        }
        let mut colormaps = BTreeMap::new();
        let mut used = Vec::new();
        for &c in &req.colormaps {
            let tf = match ev.output(c, "colormap").filter(|_| ready(&ev, c)) {
                Some(Value::Colormap(t)) => Some(t.clone()),
                _ => None,
            };
            let hist = req
                .net
                .links_into(c, "field")
                .next()
                .and_then(|l| match ev.output(l.from.0, &l.from.1) {
                    Some(Value::Field(f)) => Some(f.clone()),
                    _ => None,
                })
                .map(|f| {
                    let range = tf.as_ref().map(|t| t.range());
                    let h = hist_cache
                        .iter()
                        .find(|(g, h)| {
                            Arc::ptr_eq(g, &f)
                                && range.is_none_or(|(lo, hi)| (h.min, h.max) == (lo, hi))
                        })
                        .map(|(_, h)| h.clone())
                        .unwrap_or_else(|| Arc::new(Histogram::of(&f, range)));
                    used.push((f, h.clone()));
                    h
                });
            colormaps.insert(c, (tf, hist));
        }
        hist_cache = used;
        let mut infos = BTreeMap::new();
        let mut notes = BTreeMap::new();
        for n in req.net.nodes() {
            if let Some(i) = ev.info(n.id) {
                infos.insert(n.id, i.clone());
            }
            let ns = ev.notes(n.id);
            if !ns.is_empty() {
                notes.insert(n.id, ns.to_vec());
            }
        }
        let out = Outcome {
            doc: req.doc,
            generation: req.generation,
            statuses: ev.statuses().clone(),
            stats: ev.stats().clone(),
            scenes,
            colormaps,
            infos,
            notes,
            ms,
        };
        lock(&progress).running = None;
        last_net = Some(req.net);
        reported.clear();
        if tx.send(Reply::Outcome(out)).is_err() {
            return;
        }
        wake();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Voxels;

    /// The histogram is binned over the colour map's range, the editor's x axis: values
    /// 0 – 255 under a map of 0 – 1000 fill its first quarter; values outside are counted.
    #[test]
    fn histogram_bins_over_the_colour_maps_range() {
        let v: Vec<f32> = (0..256).map(|i| i as f32).collect();
        let f = ScalarField::new([16, 16, 1], [1.0; 3], [0.0; 3], Voxels::F32(v)).expect("field");
        let own = Histogram::of(&f, None);
        assert_eq!((own.min, own.max, own.below, own.above), (0.0, 255.0, 0, 0));
        assert!(own.counts.iter().all(|&c| c == 2));
        let wide = Histogram::of(&f, Some((0.0, 1000.0)));
        assert_eq!((wide.data_min, wide.data_max), (0.0, 255.0));
        let filled = wide.counts.iter().rposition(|&c| c > 0).expect("counts");
        assert_eq!(filled, 255 * HISTOGRAM_BINS / 1000);
        assert_eq!(wide.counts.iter().sum::<u64>(), 256);
        let narrow = Histogram::of(&f, Some((100.0, 199.0)));
        assert_eq!((narrow.below, narrow.above), (100, 56));
        assert_eq!(narrow.counts.iter().sum::<u64>(), 100);
    }
}
