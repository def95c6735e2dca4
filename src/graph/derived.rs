//! Caches of data derived from immutable inputs (span-space indexes, histograms), keyed by
//! the identity of the `Arc` they were derived from, so a derived structure is built once
//! per input revision and dropped with it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

/// An identity-keyed cache `Arc<K> → Arc<V>` with a build counter.
pub struct DerivedCache<K, V> {
    entries: Mutex<Vec<(Weak<K>, Arc<V>)>>,
    /// Keys asked for once through [`DerivedCache::get_on_reuse`], nothing built yet.
    seen: Mutex<Vec<Weak<K>>>,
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
            seen: Mutex::new(Vec::new()),
            builds: AtomicU64::new(0),
        }
    }

    /// The value derived from `key`, if it was built.
    pub fn get(&self, key: &Arc<K>) -> Option<Arc<V>> {
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        e.retain(|(w, _)| w.strong_count() > 0);
        e.iter()
            .find(|(w, _)| w.upgrade().is_some_and(|k| Arc::ptr_eq(&k, key)))
            .map(|(_, v)| v.clone())
    }

    /// The value derived from `key`, building it on first use.
    pub fn get_or_build(&self, key: &Arc<K>, build: impl FnOnce() -> V) -> Arc<V> {
        if let Some(v) = self.get(key) {
            return v;
        }
        // Built outside the lock: a long build does not block lookups of other keys.
        let v = Arc::new(build());
        self.builds.fetch_add(1, Ordering::Relaxed);
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        e.push((Arc::downgrade(key), v.clone()));
        v
    }

    /// The value derived from `key` from the second time `key` is asked for on: the first call
    /// only records `key` and returns `None`. For structures that pay off only when reused
    /// (an index that speeds up later queries of the same input): a one-off use skips the build.
    pub fn get_on_reuse(&self, key: &Arc<K>, build: impl FnOnce() -> V) -> Option<Arc<V>> {
        if let Some(v) = self.get(key) {
            return Some(v);
        }
        {
            let mut seen = self.seen.lock().unwrap_or_else(|p| p.into_inner());
            seen.retain(|w| w.strong_count() > 0);
            let known = seen
                .iter()
                .any(|w| w.upgrade().is_some_and(|k| Arc::ptr_eq(&k, key)));
            if !known {
                seen.push(Arc::downgrade(key));
                return None;
            }
        }
        Some(self.get_or_build(key, build))
    }

    /// How many values were built so far.
    pub fn builds(&self) -> u64 {
        self.builds.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn get_on_reuse_builds_on_the_second_ask_per_key_and_forgets_dropped_keys() {
        let cache: DerivedCache<u32, u32> = DerivedCache::new();
        let (a, b) = (Arc::new(1), Arc::new(2));
        assert_eq!(cache.get_on_reuse(&a, || unreachable!()), None);
        assert_eq!(cache.get_on_reuse(&b, || unreachable!()), None);
        assert_eq!(cache.builds(), 0);
        assert_eq!(cache.get_on_reuse(&a, || 10).as_deref(), Some(&10));
        assert_eq!(
            cache.get_on_reuse(&a, || unreachable!()).as_deref(),
            Some(&10)
        );
        assert_eq!(cache.get(&b), None);
        assert_eq!(cache.builds(), 1);
        // An equal value in another Arc is another key.
        let a2 = Arc::new(1);
        assert_eq!(cache.get_on_reuse(&a2, || unreachable!()), None);
        drop(a);
        assert_eq!(
            cache
                .entries
                .lock()
                .map(|mut e| {
                    e.retain(|(w, _)| w.strong_count() > 0);
                    e.len()
                })
                .unwrap_or(99),
            0
        );
        assert_eq!(*cache.get_or_build(&b, || 20), 20);
    }
}
