//! A bounded, thread-safe LRU cache of decoded chunks, already normalised to unorm16: the zarrs
//! reader's and the fetch-driven reader's.
//!
//! Chunks are cached normalised because normalisation is per voxel: the brick of a node is then a pure
//! gather, and a cached chunk costs 2 bytes per voxel whatever the source type. The lock is held only to
//! look up or insert, never while reading or decoding, so worker threads decode in parallel; two threads
//! missing on the same chunk at once both decode it (rare, and harmless: same result).

use std::num::NonZeroUsize;
use std::sync::{Arc, Mutex};

use gigavox::brick::Voxel;

/// Identifies a chunk: tree level and chunk indices `[z, y, x]`.
pub type ChunkId = (u32, [u64; 3]);

#[derive(Debug)]
pub struct ChunkCache {
    lru: Mutex<lru::LruCache<ChunkId, Arc<Vec<Voxel>>>>,
}

impl ChunkCache {
    /// A cache holding at most `capacity` chunks (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = NonZeroUsize::new(capacity).unwrap_or(NonZeroUsize::MIN);
        Self {
            lru: Mutex::new(lru::LruCache::new(capacity)),
        }
    }

    /// The cached chunk `id`, or the one `load` produces (then cached).
    pub fn get_or_load<E>(
        &self,
        id: ChunkId,
        load: impl FnOnce() -> Result<Vec<Voxel>, E>,
    ) -> Result<Arc<Vec<Voxel>>, E> {
        if let Some(hit) = self.lock().get(&id) {
            return Ok(hit.clone());
        }
        let chunk = Arc::new(load()?);
        self.lock().put(id, chunk.clone());
        Ok(chunk)
    }

    /// The cached chunk `id`, if there is one (marked as recently used).
    pub fn get(&self, id: ChunkId) -> Option<Arc<Vec<Voxel>>> {
        self.lock().get(&id).cloned()
    }

    /// Whether chunk `id` is cached (its recency unchanged).
    pub fn contains(&self, id: ChunkId) -> bool {
        self.lock().contains(&id)
    }

    /// Caches `chunk` as `id`, evicting the least recently used chunk when full.
    pub fn put(&self, id: ChunkId, chunk: Arc<Vec<Voxel>>) {
        self.lock().put(id, chunk);
    }

    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, lru::LruCache<ChunkId, Arc<Vec<Voxel>>>> {
        // A panic in another thread cannot leave the LRU half-updated in a way that matters here.
        self.lru
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}
