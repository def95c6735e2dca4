//! Ports, the values that flow on links, and the input/output bundles of a run.

use std::sync::Arc;

use super::module::NodeError;
use crate::data::{Image, Mesh, Renderable, ScalarField, TransferFunction};

/// The type of a port; a link joins ports of the same type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PortType {
    Field,
    Colormap,
    Mesh,
    Scene,
    Image,
}

impl PortType {
    pub fn name(self) -> &'static str {
        match self {
            PortType::Field => "Field",
            PortType::Colormap => "Colormap",
            PortType::Mesh => "Mesh",
            PortType::Scene => "Scene",
            PortType::Image => "Image",
        }
    }
}

/// A typed input or output of a module.
#[derive(Clone, Debug)]
pub struct PortSpec {
    pub name: &'static str,
    pub ty: PortType,
    /// Inputs only: may stay unconnected.
    pub optional: bool,
    /// Inputs only: accepts any number of links (a viewer's `scene`).
    pub multi: bool,
    pub doc: &'static str,
}

impl PortSpec {
    pub fn input(name: &'static str, ty: PortType, doc: &'static str) -> Self {
        PortSpec {
            name,
            ty,
            optional: false,
            multi: false,
            doc,
        }
    }
    pub fn optional(mut self) -> Self {
        self.optional = true;
        self
    }
    /// Takes any number of links; still required (one at least) unless also `optional`: a
    /// viewer with nothing connected would draw only its background (a project whose links
    /// were lost had run "ok" to blank images).
    pub fn multi(mut self) -> Self {
        self.multi = true;
        self
    }
    pub fn output(name: &'static str, ty: PortType, doc: &'static str) -> Self {
        PortSpec::input(name, ty, doc)
    }
}

/// A value on a link. Cheap to clone (an `Arc`).
#[derive(Clone, Debug)]
pub enum Value {
    Field(Arc<ScalarField>),
    Colormap(Arc<TransferFunction>),
    Mesh(Arc<Mesh>),
    Scene(Arc<Renderable>),
    Image(Arc<Image>),
}

impl Value {
    pub fn port_type(&self) -> PortType {
        match self {
            Value::Field(_) => PortType::Field,
            Value::Colormap(_) => PortType::Colormap,
            Value::Mesh(_) => PortType::Mesh,
            Value::Scene(_) => PortType::Scene,
            Value::Image(_) => PortType::Image,
        }
    }
}

/// The values arriving at a node's inputs, per port (several for a `multi` port, in link
/// order).
#[derive(Clone, Debug, Default)]
pub struct Inputs {
    pub(crate) ports: Vec<(&'static str, Vec<Value>)>,
}

impl Inputs {
    /// Builds inputs by hand (tests, benchmarks).
    pub fn from_values(ports: Vec<(&'static str, Vec<Value>)>) -> Self {
        Inputs { ports }
    }
    pub fn all(&self, port: &str) -> &[Value] {
        self.ports
            .iter()
            .find(|(p, _)| *p == port)
            .map_or(&[][..], |(_, v)| v.as_slice())
    }
    pub fn get(&self, port: &str) -> Option<&Value> {
        self.all(port).first()
    }
    fn missing(port: &str) -> NodeError {
        NodeError::Failed(format!("input `{port}` is not connected"))
    }
    pub fn field(&self, port: &str) -> Result<&Arc<ScalarField>, NodeError> {
        self.opt_field(port).ok_or_else(|| Self::missing(port))
    }
    pub fn opt_field(&self, port: &str) -> Option<&Arc<ScalarField>> {
        match self.get(port) {
            Some(Value::Field(f)) => Some(f),
            _ => None,
        }
    }
    pub fn colormap(&self, port: &str) -> Result<&Arc<TransferFunction>, NodeError> {
        self.opt_colormap(port).ok_or_else(|| Self::missing(port))
    }
    pub fn opt_colormap(&self, port: &str) -> Option<&Arc<TransferFunction>> {
        match self.get(port) {
            Some(Value::Colormap(c)) => Some(c),
            _ => None,
        }
    }
    pub fn mesh(&self, port: &str) -> Result<&Arc<Mesh>, NodeError> {
        match self.get(port) {
            Some(Value::Mesh(m)) => Ok(m),
            _ => Err(Self::missing(port)),
        }
    }
    /// Every scene item on a (multi) port.
    pub fn scenes(&self, port: &str) -> Vec<Arc<Renderable>> {
        self.all(port)
            .iter()
            .filter_map(|v| match v {
                Value::Scene(s) => Some(s.clone()),
                _ => None,
            })
            .collect()
    }
}

/// What a node produced, per output port, and what it measured (its `info`, e.g. a count or
/// an error bound: written to `report.json` under the node).
#[derive(Clone, Debug, Default)]
pub struct Outputs {
    pub(crate) ports: Vec<(&'static str, Value)>,
    pub(crate) info: serde_json::Map<String, serde_json::Value>,
    /// Things the user should know about this run (e.g. a reader's "12 of 36 chunks absent");
    /// the evaluator keeps them per node ([`super::Evaluator::notes`]).
    pub(crate) notes: Vec<String>,
}

impl Outputs {
    pub fn new() -> Self {
        Outputs::default()
    }
    pub fn with(mut self, port: &'static str, v: Value) -> Self {
        self.ports.push((port, v));
        self
    }
    /// Adds a measured quantity to the node's info (shown in `report.json`).
    pub fn with_info(mut self, key: &str, v: impl Into<serde_json::Value>) -> Self {
        self.info.insert(key.to_string(), v.into());
        self
    }
    /// The node's info (empty when it reported nothing).
    pub fn info(&self) -> &serde_json::Map<String, serde_json::Value> {
        &self.info
    }
    /// Adds a note for the user (shown by `voxflow run` and in `report.json`).
    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }
    pub fn get(&self, port: &str) -> Option<&Value> {
        self.ports.iter().find(|(p, _)| *p == port).map(|(_, v)| v)
    }
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &Value)> {
        self.ports.iter().map(|(p, v)| (*p, v))
    }
}
