//! The cache as the viewer's HUD shows it: a snapshot taken after a frame, so the HUD never touches the
//! session (which the native viewer keeps on its render thread).

use gigavox::cache::{CacheManager, CacheStats};

/// The cache as the HUD shows it, after the latest frame.
#[derive(Debug, Clone, Default)]
pub struct CacheState {
    pub slots_in_use: u32,
    pub tiles_in_use: u32,
    pub pending: usize,
    pub totals: CacheStats,
    /// Live nodes with a resident brick per level.
    pub resident_levels: Vec<u32>,
    /// Bytes the process has read since the viewer started (a store's chunks), where the platform says.
    pub bytes_read: Option<u64>,
}

impl CacheState {
    /// The state of `cache` now; `read_at_start` is [`gigavox::stats::bytes_read_so_far`] when the
    /// viewer started.
    pub fn of(cache: &CacheManager, read_at_start: Option<u64>) -> Self {
        let (slots_in_use, tiles_in_use) = cache.occupancy();
        Self {
            slots_in_use,
            tiles_in_use,
            pending: cache.pending(),
            totals: cache.stats(),
            resident_levels: cache.resident_bricks_per_level(),
            bytes_read: gigavox::stats::bytes_read_so_far()
                .zip(read_at_start)
                .map(|(now, start)| now.saturating_sub(start)),
        }
    }
}
