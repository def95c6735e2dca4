//! Caches of data derived from immutable inputs (span-space indexes, histograms), keyed by
//! the identity of the `Arc` they were derived from, so a derived structure is built once
//! per input revision and dropped with it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

/// An identity-keyed cache `Arc<K> → Arc<V>` with a build counter.
pub struct DerivedCache<K, V> {
    entries: Mutex<Vec<(Weak<K>, Arc<V>)>>,
    builds: AtomicU64,
}

impl<K, V> Default for DerivedCache<K, V> {
    fn default() -> Self {
        Self::new()
    }
}

impl<K, V> DerivedCache<K, V> {
    pub const fn new() -> Self {
        DerivedCache {
            entries: Mutex::new(Vec::new()),
            builds: AtomicU64::new(0),
        }
    }

    /// The value derived from `key`, building it on first use.
    pub fn get_or_build(&self, key: &Arc<K>, build: impl FnOnce() -> V) -> Arc<V> {
        {
            let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
            e.retain(|(w, _)| w.strong_count() > 0);
            if let Some((_, v)) = e
                .iter()
                .find(|(w, _)| w.upgrade().is_some_and(|k| Arc::ptr_eq(&k, key)))
            {
                return v.clone();
            }
        }
        // Built outside the lock: a long build does not block lookups of other keys.
        let v = Arc::new(build());
        self.builds.fetch_add(1, Ordering::Relaxed);
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        e.push((Arc::downgrade(key), v.clone()));
        v
    }

    /// How many values were built so far.
    pub fn builds(&self) -> u64 {
        self.builds.load(Ordering::Relaxed)
    }
}
