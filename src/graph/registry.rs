//! The registry of module types: an explicit list (see `modules/mod.rs`), keyed by `type_id`.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::module::{Module, NodeModule, Typed};

/// Known module types, sorted by `type_id`.
#[derive(Default, Clone)]
pub struct Registry {
    modules: BTreeMap<&'static str, Arc<dyn Module>>,
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Registry::default()
    }
    /// The registry with every built-in module.
    pub fn builtin() -> Self {
        let mut r = Registry::new();
        crate::modules::register_builtin(&mut r);
        r
    }
    /// Registers a typed module. Registering the same `type_id` twice is a programming
    /// error and panics at start-up, never on user input.
    pub fn register<M: NodeModule>(&mut self) {
        let m: Arc<dyn Module> = Arc::new(Typed::<M>::default());
        let id = m.info().type_id;
        assert!(
            self.modules.insert(id, m).is_none(),
            "module type {id} registered twice"
        );
    }
    pub fn get(&self, type_id: &str) -> Option<&Arc<dyn Module>> {
        self.modules.get(type_id)
    }
    pub fn type_ids(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.modules.keys().copied()
    }
    pub fn iter(&self) -> impl Iterator<Item = &Arc<dyn Module>> {
        self.modules.values()
    }
}
