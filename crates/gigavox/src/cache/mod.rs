//! The ray-guided cache manager, written once for every backend.
//!
//! Per frame (GigaVoxels §5): rays report the tiles and slots they used and the nodes they missed
//! ([`Feedback`]); [`CacheManager::end_frame`] stamps the LRU order, filters and prioritises the requests
//! and hands them to producers; [`CacheManager::begin_frame`] of a later frame turns finished productions
//! into an explicit list of pool writes ([`PoolUpdates`]) that the backend applies — the CPU backend by
//! copying, the GPU backend by uploading.
//!
//! Guarantees:
//! - *Bounded*: the pools' capacities never change; production results that find no evictable entry are
//!   dropped (counted in [`CacheStats::failed_allocations`]) and rays keep using coarser data.
//! - *Never evicts in use*: an entry used in the most recent frame that reported feedback is never evicted
//!   — except in a still with [`CacheManager::set_yielding`] on, whose rays hold nothing between passes:
//!   when a pass's stopped rays protect the whole pool, the next pass may evict what they used (least
//!   recently used first), and rays that lose a brick ask for it again (counted as re-produced).
//! - *Only what fits*: a frame dispatches no more productions than its pools have entries to receive
//!   them (free, or evictable under the protection rule), so no producer works for a result that would
//!   be dropped.
//! - *No dangling pointers*: evicting a tile detaches it from every parent and frees its subtree: the
//!   bricks and child tiles that no node outside it uses (a shared child tile stays while another
//!   parent points at it); evicting a brick detaches it from every node using it. A production result
//!   is applied only if its node still exists (tile generations) and still lacks what was produced.
//! - *No stall*: in [`ProductionMode::Async`] production runs on worker threads and a frame takes only the
//!   results that are ready.
//!
//! Priority: requests are served coarse level first (the level of the data they bring: a brick of level
//! `l`, or the children of a node of level `l` which are of level `l+1`), subdivisions before bricks of the
//! same level. Coarse data covers more of the screen and unblocks the finer requests behind it, so under a
//! budget this removes the largest errors first; within a level, request order is screen order. A still's
//! look-ahead requests ([`Feedback::prefetch`]) come after all of the rays' own requests.
//!
//! Sharing ([`sharing`]): bricks whose content the producer names ([`Producer::brick_content`]) and node
//! tiles whose subtree it names ([`Producer::subtree_content`]) are produced once. A request for a
//! content already resident, or being produced for another node, points the node at that slot or tile
//! without producing, counting against the budget or needing room in the pool (`tiles_shared`,
//! `bricks_shared`). So the pools hold a DAG: a tile has a set of parents, all of one level, and is
//! freed when its last parent goes. A tile's nodes are named to producers (their brick and subdivision
//! jobs) by one representative key, the first parent's children: any parent's would do, as the
//! producer promises identical subtrees. Renderers follow node words and compute positions and levels
//! from their own descent, so a shared tile looks to every path like its own.

pub mod lru;
pub mod sharing;

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rayon::prelude::*;
use web_time::Instant;

use crate::brick::{BrickLayout, Normal, Voxel, quantize};
use crate::node::{Node, pack_range};
use crate::pool::{Feedback, NodePatch, PoolLayout, PoolUpdates, Request, RequestKind, TileWrite};
use crate::producer::{Content, ContentKey, NodeClass, ProduceError, Producer};
use crate::tree::{NodeKey, TreeShape};
use lru::{Allocation, LruAllocator};
use sharing::{SlotSharing, SubtreeKey, TileSharing};

/// How much the cache manager may do per frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct FrameBudget {
    /// Bricks produced (dispatched) and applied per frame.
    pub max_bricks: usize,
    /// Node tiles produced and applied per frame.
    pub max_tiles: usize,
    /// Wall time the manager may spend producing inline (deterministic mode) per frame.
    pub max_time: Option<Duration>,
}

impl FrameBudget {
    pub const UNLIMITED: FrameBudget = FrameBudget {
        max_bricks: usize::MAX,
        max_tiles: usize::MAX,
        max_time: None,
    };

    /// A budget for interactive frames.
    pub fn interactive() -> Self {
        Self {
            max_bricks: 256,
            max_tiles: 256,
            max_time: None,
        }
    }
}

/// Where and when producers run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ProductionMode {
    /// Everything dispatched in a frame is produced before the next frame (offline renders, tests).
    Deterministic,
    /// Production runs on `workers` threads; frames apply whatever has finished.
    Async { workers: usize },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct CacheConfig {
    pub budget: FrameBudget,
    pub mode: ProductionMode,
}

impl Default for CacheConfig {
    fn default() -> Self {
        Self {
            budget: FrameBudget::UNLIMITED,
            mode: ProductionMode::Deterministic,
        }
    }
}

/// Counters, cumulative since the manager was created; [`CacheManager::frame_stats`] gives the last
/// frame's increments.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CacheStats {
    /// Requests rays reported.
    pub requests: u64,
    /// Requests handed to producers.
    pub dispatched: u64,
    /// Requests left for later frames because the frame's budget was spent or the pools had no room.
    pub deferred: u64,
    pub bricks_produced: u64,
    /// Bricks produced again after their earlier copy was evicted: the cost of a pool smaller than the
    /// view's working set (thrash).
    pub bricks_reproduced: u64,
    pub tiles_produced: u64,
    pub bricks_evicted: u64,
    pub tiles_evicted: u64,
    /// Bytes of pool writes handed to the backend.
    pub bytes_uploaded: u64,
    /// Results dropped because every entry of the pool was in use by the latest frame: the pool is smaller
    /// than the frame's working set.
    pub failed_allocations: u64,
    /// Results dropped because their node was evicted or already served meanwhile.
    pub stale_results: u64,
    /// Producer errors (the node keeps showing its parent's data).
    pub produce_errors: u64,
    /// Productions the producer answered with [`ProduceError::Later`]: their data is on its way (a
    /// network read), and rays ask again in a later frame.
    pub awaiting_data: u64,
    /// Brick requests served by pointing the node at a slot holding the same content (no production).
    pub bricks_shared: u64,
    /// Subdivision requests served by pointing the node at a tile holding the same subtree's children
    /// (no production).
    pub tiles_shared: u64,
    /// Used-entry reports: slots used that were resident (hits) and requests for bricks (misses).
    pub slot_hits: u64,
    pub brick_misses: u64,
}

impl CacheStats {
    /// Applies `op` to every counter of `self` and `other`: one list of fields for both directions.
    fn zip_with(self, other: CacheStats, op: impl Fn(u64, u64) -> u64) -> CacheStats {
        CacheStats {
            requests: op(self.requests, other.requests),
            dispatched: op(self.dispatched, other.dispatched),
            deferred: op(self.deferred, other.deferred),
            bricks_produced: op(self.bricks_produced, other.bricks_produced),
            bricks_reproduced: op(self.bricks_reproduced, other.bricks_reproduced),
            tiles_produced: op(self.tiles_produced, other.tiles_produced),
            bricks_evicted: op(self.bricks_evicted, other.bricks_evicted),
            tiles_evicted: op(self.tiles_evicted, other.tiles_evicted),
            bytes_uploaded: op(self.bytes_uploaded, other.bytes_uploaded),
            failed_allocations: op(self.failed_allocations, other.failed_allocations),
            stale_results: op(self.stale_results, other.stale_results),
            produce_errors: op(self.produce_errors, other.produce_errors),
            awaiting_data: op(self.awaiting_data, other.awaiting_data),
            bricks_shared: op(self.bricks_shared, other.bricks_shared),
            tiles_shared: op(self.tiles_shared, other.tiles_shared),
            slot_hits: op(self.slot_hits, other.slot_hits),
            brick_misses: op(self.brick_misses, other.brick_misses),
        }
    }

    /// Fraction of brick uses that found their brick resident.
    pub fn hit_rate(&self) -> f64 {
        let total = self.slot_hits + self.brick_misses;
        if total == 0 {
            1.0
        } else {
            self.slot_hits as f64 / total as f64
        }
    }
}

impl std::ops::Add for CacheStats {
    type Output = CacheStats;
    fn add(self, other: CacheStats) -> CacheStats {
        self.zip_with(other, |a, b| a + b)
    }
}

/// Counters are cumulative, so a later snapshot minus an earlier one is what happened in between.
impl std::ops::Sub for CacheStats {
    type Output = CacheStats;
    fn sub(self, earlier: CacheStats) -> CacheStats {
        self.zip_with(earlier, |a, b| a - b)
    }
}

/// The content a job brings, when the producer names it: what other jobs can share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum ShareKey {
    Brick(ContentKey),
    Tile(SubtreeKey),
}

impl ShareKey {
    fn kind(self) -> RequestKind {
        match self {
            ShareKey::Brick(_) => RequestKind::Brick,
            ShareKey::Tile(_) => RequestKind::Subdivide,
        }
    }
}

/// A unit of production: what a request turns into on a worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Job {
    node: u32,
    key: NodeKey,
    kind: RequestKind,
    /// Generation of the node's tile at dispatch: the result applies only to the same tile incarnation.
    generation: u32,
    /// The brick's content key or the subtree's key (producers that name contents).
    share: Option<ShareKey>,
}

#[derive(Debug)]
enum Output {
    Children(Vec<NodeClass>),
    /// Shared slices already, made on the producing thread: the conversion copies, and on the frame
    /// loop's thread it was a serial copy of every brick.
    Brick(Arc<[Voxel]>, Arc<[Normal]>),
    /// The content is resident (or was when the request came): point the node at its slot or tile.
    Shared(ShareKey),
}

#[derive(Debug)]
struct Finished {
    job: Job,
    output: Result<Output, ProduceError>,
}

/// What the last [`CacheManager::end_frame`] decided, for the still-image loop and the streaming stats.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameDecision {
    /// Requests that asked for something the manager can still provide.
    pub actionable: usize,
    pub dispatched: usize,
    pub deferred: usize,
}

#[derive(Debug)]
pub struct CacheManager {
    producer: Arc<dyn Producer>,
    tree: TreeShape,
    layout: PoolLayout,
    brick: BrickLayout,
    config: CacheConfig,
    /// The manager's copy of every node word; the backend's pool equals it after each apply.
    nodes: Vec<Node>,
    /// Key of the node each tile's nodes are children of (tile 0: the root tile): for a shared tile, its
    /// first parent's, which stands for every parent's (module docs). Meaningful while the tile is used.
    tile_parent_key: Vec<NodeKey>,
    tile_generation: Vec<u32>,
    /// Nodes using each brick slot and the content each slot holds.
    slot_sharing: SlotSharing,
    /// Nodes pointing at each tile (its parents; none for the root tile and free tiles) and the subtree
    /// each tile holds.
    tile_sharing: TileSharing,
    /// Contents being produced, with the other jobs (pending too) that wait for the same content.
    waiting: HashMap<ShareKey, Vec<Job>>,
    tiles: LruAllocator,
    slots: LruAllocator,
    /// Requests dispatched and not yet applied or dropped.
    pending: HashSet<(u32, RequestKind)>,
    /// Nodes whose production failed: shown at their parent's level from then on.
    failed: HashMap<NodeKey, String>,
    ready: VecDeque<Finished>,
    results: Receiver<Finished>,
    sender: Sender<Finished>,
    workers: Option<rayon::ThreadPool>,
    /// Entries last used in this frame or later are not evicted: normally the most recent frame whose
    /// feedback arrived.
    protected_since: u32,
    /// See [`CacheManager::set_yielding`].
    yielding: bool,
    /// See [`CacheManager::set_self_check`].
    self_check: bool,
    /// Every node whose brick was ever produced, to count re-productions (one key per distinct brick).
    produced_bricks: HashSet<NodeKey>,
    stats: CacheStats,
    stats_at_frame_start: CacheStats,
    initial: Option<PoolUpdates>,
}

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("producer failed on the root node: {0}")]
    Root(#[from] ProduceError),
    #[error("cannot start {workers} producer threads: {reason}")]
    Workers { workers: usize, reason: String },
}

impl CacheManager {
    /// Creates the manager and the updates that make the pools hold the root (its tile, its node and, for
    /// a data root, its brick, pinned: the coarsest fallback of every ray). Fetch them with
    /// [`CacheManager::take_initial_updates`] before the first frame.
    pub fn new(
        producer: Arc<dyn Producer>,
        layout: PoolLayout,
        config: CacheConfig,
    ) -> Result<Self, CacheError> {
        let tree = producer.info().tree;
        let (sender, results) = channel();
        let workers = match config.mode {
            ProductionMode::Deterministic => None,
            ProductionMode::Async { workers } => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(workers.max(1))
                    .thread_name(|i| format!("gigavox-producer-{i}"))
                    .build()
                    .map_err(|e| CacheError::Workers {
                        workers,
                        reason: e.to_string(),
                    })?,
            ),
        };
        let mut manager = Self {
            tree,
            brick: BrickLayout::new(tree.brick_size),
            layout,
            config,
            nodes: vec![Node::constant(0.0); layout.nodes()],
            tile_parent_key: vec![NodeKey::ROOT; layout.tiles as usize],
            tile_generation: vec![0; layout.tiles as usize],
            slot_sharing: SlotSharing::new(layout.slots()),
            tile_sharing: TileSharing::new(layout.tiles),
            waiting: HashMap::new(),
            tiles: LruAllocator::new(layout.tiles, 1),
            slots: LruAllocator::new(layout.slots(), 0),
            pending: HashSet::new(),
            failed: HashMap::new(),
            ready: VecDeque::new(),
            results,
            sender,
            workers,
            protected_since: 0,
            yielding: false,
            self_check: false,
            produced_bricks: HashSet::new(),
            stats: CacheStats::default(),
            stats_at_frame_start: CacheStats::default(),
            initial: None,
            producer,
        };
        manager.initial = Some(manager.build_root()?);
        Ok(manager)
    }

    fn build_root(&mut self) -> Result<PoolUpdates, CacheError> {
        let class = self.producer.classify(NodeKey::ROOT)?;
        let mut updates = PoolUpdates::default();
        let (root, range) = node_from_class(&class);
        let mut nodes = vec![Node::constant(0.0); self.layout.tile_nodes as usize];
        let mut ranges = vec![0; self.layout.tile_nodes as usize];
        nodes[0] = root;
        ranges[0] = range;
        self.nodes[..nodes.len()].copy_from_slice(&nodes);
        updates.tiles.push(TileWrite {
            tile: 0,
            nodes,
            ranges,
        });
        if matches!(class.content, Content::Data { .. }) {
            let mut voxels = vec![0; self.brick.voxels()];
            self.producer.produce_brick(NodeKey::ROOT, &mut voxels)?;
            let mut normals = Vec::new();
            self.producer
                .produce_normals(NodeKey::ROOT, &voxels, &mut normals)?;
            let slot = self.slots.allocate(0, 0).map(Allocation::id).unwrap_or(0);
            self.slots.pin(slot);
            self.slot_sharing
                .bind(slot, self.producer.brick_content(NodeKey::ROOT));
            self.slot_sharing.attach(slot, 0);
            let coord = self.layout.slot_coord(slot);
            self.nodes[0] = self.nodes[0].with_brick(coord);
            updates.bricks.push(crate::pool::BrickWrite {
                slot: coord,
                voxels: voxels.into(),
                normals: normals.into(),
            });
            updates.patches.push(NodePatch {
                node: 0,
                value: self.nodes[0],
            });
            self.stats.bricks_produced += 1;
        }
        self.stats.bytes_uploaded += updates.bytes();
        Ok(updates)
    }

    /// The writes that put the root into fresh pools; `None` after the first call.
    pub fn take_initial_updates(&mut self) -> Option<PoolUpdates> {
        self.initial.take()
    }

    pub fn tree(&self) -> TreeShape {
        self.tree
    }

    /// The volume the producer makes.
    pub fn volume(&self) -> &crate::volume::VolumeInfo {
        self.producer.info()
    }

    pub fn layout(&self) -> &PoolLayout {
        &self.layout
    }

    pub fn stats(&self) -> CacheStats {
        self.stats
    }

    /// Increments since the last [`CacheManager::begin_frame`].
    pub fn frame_stats(&self) -> CacheStats {
        self.stats - self.stats_at_frame_start
    }

    /// Slots and tiles holding data now.
    pub fn occupancy(&self) -> (u32, u32) {
        (self.slots.in_use(), self.tiles.in_use())
    }

    /// Distinct bricks resident (slots in use) and node→brick references (a shared slot counts once per
    /// node using it).
    pub fn brick_sharing(&self) -> (u32, u64) {
        (self.slots.in_use(), self.slot_sharing.references())
    }

    /// Distinct node tiles resident (tiles in use, the root tile included) and tile references: node→tile
    /// pointers plus one for the root tile, so that the two are equal when no tile is shared (a shared
    /// tile counts once per parent).
    pub fn tile_sharing(&self) -> (u32, u64) {
        (self.tiles.in_use(), self.tile_sharing.references() + 1)
    }

    /// Live nodes with a resident brick, per level of the tree (index = level): what the rays can see
    /// at each level of detail now. Walks each slot's users (exactly the live nodes pointing at it), so
    /// it costs the slots and references, not the node pool.
    pub fn resident_bricks_per_level(&self) -> Vec<u32> {
        let mut levels = vec![0u32; self.tree.depth as usize];
        for slot in 0..self.layout.slots() {
            for &node in self.slot_sharing.users(slot) {
                if let Some(count) = levels.get_mut(self.node_key(node).level as usize) {
                    *count += 1;
                }
            }
        }
        levels
    }

    /// Slots several nodes use now.
    pub fn shared_slots(&self) -> usize {
        self.slot_sharing.shared_entries()
    }

    /// Tiles several parents point at now.
    pub fn shared_tiles(&self) -> usize {
        self.tile_sharing.shared_entries()
    }

    /// Panics unless the pools hold a consistent DAG: every tile in use is reachable from the root tile
    /// through live node words and every one reached is in use (no leak, no dangling child pointer);
    /// every brick pointer of a live node names a slot in use and every slot in use is pointed at; each
    /// tile's parents and each slot's users are exactly the live nodes pointing at it, and reference
    /// counts equal those; tiles are shared between parents of one level only. Linear in the pools: for
    /// tests and diagnostics ([`CacheManager::set_self_check`]).
    pub fn check_invariants(&self) {
        let tile_nodes = self.layout.tile_nodes;
        let mut reached = vec![false; self.layout.tiles as usize];
        reached[0] = true;
        let mut stack = vec![0u32];
        let (mut tile_pointers, mut slot_pointers) = (Vec::new(), Vec::new());
        let mut slot_used = vec![false; self.layout.slots() as usize];
        let mut level_of_tile = vec![None; self.layout.tiles as usize];
        while let Some(tile) = stack.pop() {
            let nodes = if tile == 0 { 0..1 } else { 0..tile_nodes };
            for c in nodes {
                let node = tile * tile_nodes + c;
                assert!(self.node_is_live(node), "node {node} reached but not live");
                let word = self.nodes[node as usize];
                if let Some(coord) = word.brick() {
                    let slot = self.layout.slot_index(coord);
                    assert!(
                        !self.slots.is_free(slot),
                        "node {node} points at free slot {slot}"
                    );
                    slot_pointers.push((node, slot));
                    slot_used[slot as usize] = true;
                }
                let child = word.child_tile();
                if !word.is_constant() && child != 0 {
                    assert!(
                        !self.tiles.is_free(child),
                        "node {node} points at free tile {child}"
                    );
                    tile_pointers.push((node, child));
                    let level = self.node_key(node).level;
                    let first = *level_of_tile[child as usize].get_or_insert(level);
                    assert_eq!(first, level, "tile {child} has parents of two levels");
                    assert_eq!(
                        self.tile_parent_key[child as usize].level, level,
                        "tile {child}'s representative key"
                    );
                    if !reached[child as usize] {
                        reached[child as usize] = true;
                        stack.push(child);
                    }
                }
            }
        }
        for t in 1..self.layout.tiles {
            assert_eq!(
                reached[t as usize],
                !self.tiles.is_free(t),
                "tile {t}: reached from the root exactly when in use"
            );
            assert_eq!(
                reached[t as usize],
                self.tile_sharing.is_used(t),
                "tile {t}: has parents exactly when reached"
            );
        }
        for s in 0..self.layout.slots() {
            assert_eq!(
                slot_used[s as usize],
                !self.slots.is_free(s),
                "slot {s}: pointed at exactly when in use"
            );
        }
        self.slot_sharing.check(slot_pointers);
        self.tile_sharing.check(tile_pointers);
    }

    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Nodes whose production failed, with the producer's error.
    pub fn failures(&self) -> &HashMap<NodeKey, String> {
        &self.failed
    }

    /// The manager's view of the node pool (equal to the backend's after each apply).
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The tree key of the node at pool index `node`. For a node of a shared tile, one of the keys it
    /// stands for: the child of the tile's representative parent key (module docs), which names the
    /// same content as every other parent's child.
    pub fn node_key(&self, node: u32) -> NodeKey {
        let tile = node / self.layout.tile_nodes;
        let child = node % self.layout.tile_nodes;
        if tile == 0 {
            NodeKey::ROOT
        } else {
            self.tile_parent_key[tile as usize].child(self.tree.n, child)
        }
    }

    fn node_is_live(&self, node: u32) -> bool {
        let tile = node / self.layout.tile_nodes;
        (node as usize) < self.nodes.len()
            && if tile == 0 {
                node == 0
            } else {
                self.tile_sharing.is_used(tile)
            }
    }

    /// Takes the productions that have finished and turns them, within the frame budget, into pool
    /// writes for `frame`. Never waits for a producer.
    pub fn begin_frame(&mut self, frame: u32) -> PoolUpdates {
        self.stats_at_frame_start = self.stats;
        while let Ok(done) = self.results.try_recv() {
            self.ready.push_back(done);
        }
        let mut updates = PoolUpdates::default();
        let (mut bricks, mut tiles) = (0usize, 0usize);
        let mut keep = VecDeque::new();
        while let Some(done) = self.ready.pop_front() {
            let is_brick = done.job.kind == RequestKind::Brick;
            if matches!(done.output, Ok(Output::Shared(_))) {
                // An attachment writes one node word: outside the budget.
                self.apply_result(done, frame, &mut updates);
                continue;
            }
            if (is_brick && bricks >= self.config.budget.max_bricks)
                || (!is_brick && tiles >= self.config.budget.max_tiles)
            {
                keep.push_back(done);
                continue;
            }
            if self.apply_result(done, frame, &mut updates) {
                if is_brick { bricks += 1 } else { tiles += 1 }
            }
        }
        self.ready = keep;
        self.stats.bytes_uploaded += updates.bytes();
        if self.self_check {
            self.check_invariants();
        }
        updates
    }

    /// Applies one production result; true when it changed the pools.
    fn apply_result(&mut self, done: Finished, frame: u32, updates: &mut PoolUpdates) -> bool {
        let job = done.job;
        self.pending.remove(&(job.node, job.kind));
        let output = match done.output {
            Ok(output) => output,
            Err(e) if e.is_later() => {
                self.stats.awaiting_data += 1;
                self.release_waiters(job);
                return false;
            }
            Err(e) => {
                self.stats.produce_errors += 1;
                self.failed.insert(job.key, e.to_string());
                self.release_waiters(job);
                return false;
            }
        };
        if !self.job_is_current(job) {
            self.stats.stale_results += 1;
            self.release_waiters(job);
            return false;
        }
        match output {
            Output::Children(classes) => {
                if !self.can_subdivide(job) {
                    self.stats.stale_results += 1;
                    self.release_waiters(job);
                    return false;
                }
                let Some(allocation) = self.tiles.allocate(frame, self.protected_since) else {
                    self.stats.failed_allocations += 1;
                    self.release_waiters(job);
                    return false;
                };
                let new_tile = allocation.id();
                if let Allocation::Evicted(victim) = allocation {
                    self.evict_tile(victim, updates);
                }
                // The eviction may have removed the requesting node itself (it was unused); check again.
                if !self.job_is_current(job) {
                    self.tiles.release(new_tile);
                    self.stats.stale_results += 1;
                    self.release_waiters(job);
                    return false;
                }
                let mut nodes = Vec::with_capacity(classes.len());
                let mut ranges = Vec::with_capacity(classes.len());
                for class in &classes {
                    let (node, range) = node_from_class(class);
                    nodes.push(node);
                    ranges.push(range);
                }
                let base = new_tile as usize * self.layout.tile_nodes as usize;
                self.nodes[base..base + nodes.len()].copy_from_slice(&nodes);
                // Backends apply tiles before patches: a patch made earlier this frame for the tile's
                // previous nodes would overwrite the new ones (the thrash test with shared slots found it).
                let tile_nodes = self.layout.tile_nodes;
                updates.patches.retain(|p| p.node / tile_nodes != new_tile);
                self.tile_parent_key[new_tile as usize] = job.key;
                self.tile_generation[new_tile as usize] =
                    self.tile_generation[new_tile as usize].wrapping_add(1);
                updates.tiles.push(TileWrite {
                    tile: new_tile,
                    nodes,
                    ranges,
                });
                let subtree = match job.share {
                    Some(ShareKey::Tile(k)) => Some(k),
                    _ => None,
                };
                self.tile_sharing.bind(new_tile, subtree);
                self.attach_tile(job.node, new_tile, updates);
                self.stats.tiles_produced += 1;
                // Nodes that asked for the same subtree meanwhile point at this tile too.
                if let Some(share) = job.share {
                    self.serve_waiters(share, new_tile, updates);
                }
                true
            }
            Output::Brick(voxels, normals) => {
                if !self.can_attach(job) {
                    self.stats.stale_results += 1;
                    self.release_waiters(job);
                    return false;
                }
                let Some(allocation) = self.slots.allocate(frame, self.protected_since) else {
                    self.stats.failed_allocations += 1;
                    self.release_waiters(job);
                    return false;
                };
                let slot = allocation.id();
                if let Allocation::Evicted(victim_slot) = allocation {
                    // Every node using the victim loses its brick (shared slots have several).
                    for user in self.slot_sharing.take_users(victim_slot) {
                        let detached = self.nodes[user as usize].without_brick();
                        self.nodes[user as usize] = detached;
                        updates.patches.push(NodePatch {
                            node: user,
                            value: detached,
                        });
                    }
                    self.stats.bricks_evicted += 1;
                }
                let coord = self.layout.slot_coord(slot);
                let content = match job.share {
                    Some(ShareKey::Brick(k)) => Some(k),
                    _ => None,
                };
                self.slot_sharing.bind(slot, content);
                self.attach(job.node, slot, updates);
                updates.bricks.push(crate::pool::BrickWrite {
                    slot: coord,
                    voxels,
                    normals,
                });
                self.stats.bricks_produced += 1;
                if !self.produced_bricks.insert(job.key) {
                    self.stats.bricks_reproduced += 1;
                }
                // Jobs that asked for the same content meanwhile use this slot too.
                if let Some(share) = job.share {
                    self.serve_waiters(share, slot, updates);
                }
                true
            }
            Output::Shared(share) => {
                let shared = self
                    .lookup(share)
                    .filter(|&entry| self.share_with(share, job, entry, updates));
                match (shared, share) {
                    // The attached node counts as a use now: the entry is as recent as its user (a
                    // tile's subtree keeps its own stamps).
                    (Some(slot), ShareKey::Brick(_)) => self.slots.touch(slot, frame),
                    (Some(tile), ShareKey::Tile(_)) => self.tiles.touch(tile, frame),
                    // Evicted since the request, or the node changed: rays ask again.
                    (None, _) => self.stats.stale_results += 1,
                }
                shared.is_some()
            }
        }
    }

    /// Points `job`'s node at `entry`, the resident slot or tile holding `share`'s content, if the node
    /// still wants it (counted as shared); false if it does not.
    fn share_with(
        &mut self,
        share: ShareKey,
        job: Job,
        entry: u32,
        updates: &mut PoolUpdates,
    ) -> bool {
        match share {
            ShareKey::Brick(_) if self.can_attach(job) => {
                self.attach(job.node, entry, updates);
                self.stats.bricks_shared += 1;
                true
            }
            ShareKey::Tile(_) if self.can_subdivide(job) => {
                self.attach_tile(job.node, entry, updates);
                self.stats.tiles_shared += 1;
                true
            }
            _ => false,
        }
    }

    /// Serves the jobs that waited for `share` while it was produced: each points at `entry`, where the
    /// content now is, or counts as stale.
    fn serve_waiters(&mut self, share: ShareKey, entry: u32, updates: &mut PoolUpdates) {
        for waiter in self.waiting.remove(&share).unwrap_or_default() {
            self.pending.remove(&(waiter.node, waiter.kind));
            if !self.share_with(share, waiter, entry, updates) {
                self.stats.stale_results += 1;
            }
        }
    }

    /// The resident slot or tile holding `share`'s content.
    fn lookup(&self, share: ShareKey) -> Option<u32> {
        match share {
            ShareKey::Brick(k) => self.slot_sharing.lookup(k),
            ShareKey::Tile(k) => self.tile_sharing.lookup(k),
        }
    }

    /// The job's node is still the one it was dispatched for (same tile incarnation).
    fn job_is_current(&self, job: Job) -> bool {
        let tile = (job.node / self.layout.tile_nodes) as usize;
        self.node_is_live(job.node) && self.tile_generation[tile] == job.generation
    }

    /// The job's node is current and still a data node without a brick.
    fn can_attach(&self, job: Job) -> bool {
        let word = self.nodes[job.node as usize];
        self.job_is_current(job) && !word.is_constant() && !word.has_brick()
    }

    /// The job's node is current and still a data node that has children in the full tree but none
    /// resident.
    fn can_subdivide(&self, job: Job) -> bool {
        let word = self.nodes[job.node as usize];
        self.job_is_current(job)
            && !word.is_constant()
            && !word.is_terminal()
            && word.child_tile() == 0
    }

    /// Points `node` at `slot` (whose content is written or resident) and records the use.
    fn attach(&mut self, node: u32, slot: u32, updates: &mut PoolUpdates) {
        let patched = self.nodes[node as usize].with_brick(self.layout.slot_coord(slot));
        self.nodes[node as usize] = patched;
        self.slot_sharing.attach(slot, node);
        updates.patches.push(NodePatch {
            node,
            value: patched,
        });
    }

    /// Points `node` at `tile` (written this frame or resident) as its children and records the parent.
    fn attach_tile(&mut self, node: u32, tile: u32, updates: &mut PoolUpdates) {
        let patched = self.nodes[node as usize].with_children(tile);
        self.nodes[node as usize] = patched;
        self.tile_sharing.attach(tile, node);
        updates.patches.push(NodePatch {
            node,
            value: patched,
        });
    }

    /// A production for `job`'s content will not land: the jobs waiting for it stop pending, so rays
    /// ask again.
    fn release_waiters(&mut self, job: Job) {
        if let Some(share) = job.share {
            for waiter in self.waiting.remove(&share).unwrap_or_default() {
                self.pending.remove(&(waiter.node, waiter.kind));
            }
        }
    }

    /// Evicts `tile` for reuse: detaches it from every parent (patching their words) and frees what
    /// only it used below ([`Self::free_tile_contents`]). The caller reuses the tile, so it is not
    /// released here.
    fn evict_tile(&mut self, tile: u32, updates: &mut PoolUpdates) {
        for parent in self.tile_sharing.take_users(tile) {
            let detached = self.nodes[parent as usize].without_children();
            self.nodes[parent as usize] = detached;
            updates.patches.push(NodePatch {
                node: parent,
                value: detached,
            });
        }
        self.free_tile_contents(tile);
    }

    /// Frees the nodes of `tile`, which no node points at any more: their bricks that no other node
    /// uses, and their child tiles whose last parent they were, recursively (those tiles' parents are
    /// freed with them and need no patch). Child tiles with a parent elsewhere stay, as do bricks with
    /// another user.
    fn free_tile_contents(&mut self, tile: u32) {
        debug_assert!(!self.tile_sharing.is_used(tile));
        self.tile_generation[tile as usize] = self.tile_generation[tile as usize].wrapping_add(1);
        self.stats.tiles_evicted += 1;
        let base = tile * self.layout.tile_nodes;
        for node in base..base + self.layout.tile_nodes {
            let word = self.nodes[node as usize];
            if word.has_brick() {
                let slot = self.layout.slot_index(word.brick().expect("has_brick"));
                // A shared slot stays while another node uses it.
                if self.slot_sharing.detach(slot, node) {
                    self.slots.release(slot);
                    self.stats.bricks_evicted += 1;
                }
            }
            let child = word.child_tile();
            // A shared child tile stays while another parent points at it.
            if !word.is_constant() && child != 0 && self.tile_sharing.detach(child, node) {
                self.free_tile_contents(child);
                self.tiles.release(child);
            }
            self.nodes[node as usize] = Node::constant(0.0);
        }
    }

    /// Checks [`CacheManager::check_invariants`] after every [`CacheManager::begin_frame`] and
    /// [`CacheManager::end_frame`] (panicking on a violation): for tests that drive a session.
    pub fn set_self_check(&mut self, on: bool) {
        self.self_check = on;
    }

    /// Whether protection may yield (see the module docs): on for a still whose backend resumes rays,
    /// off (the default) for interactive frames, which must never evict what they show.
    pub fn set_yielding(&mut self, yielding: bool) {
        self.yielding = yielding;
    }

    /// Takes a frame's feedback: updates the LRU order, then dispatches the requests that can be served,
    /// by priority, within the budget and the room in the pools. In deterministic mode the productions
    /// finish before returning.
    pub fn end_frame(&mut self, feedback: &Feedback) -> FrameDecision {
        let frame = feedback.frame;
        self.protected_since = frame;
        // In reverse, so that the entries listed first (a still's first rays' needs) are the most
        // recently used and the last to be evicted.
        for &t in feedback.used_tiles.iter().rev() {
            self.tiles.touch(t, frame);
        }
        for &s in feedback.used_slots.iter().rev() {
            self.slots.touch(s, frame);
        }
        self.stats.slot_hits += feedback.used_slots.len() as u64;
        self.stats.requests += (feedback.requests.len() + feedback.prefetch.len()) as u64;
        let mut wanted = self.wanted(&feedback.requests, 0);
        let kinds = [RequestKind::Subdivide, RequestKind::Brick];
        // Requests that attach to a shared slot need no room.
        let count = |m: &Self, w: &[(u32, Job)]| {
            kinds.map(|k| {
                w.iter()
                    .filter(|(_, j)| j.kind == k && !m.is_shared(j))
                    .count()
            })
        };
        let want = count(self, &wanted);
        let mut room = [0, 1].map(|i| self.room(kinds[i], want[i]));
        if self.yielding && (0..2).any(|i| want[i] > 0 && room[i] == 0) {
            // The stopped rays' needs fill a pool: the next frame may evict them, least recently used
            // first — the last rays' needs, as the list is in ray order. Serve the first rays first, and
            // leave the most recent entries alone: the first ray's own needs (two bricks; one tile per
            // level on its path) were touched last. Then the first ray advances, whatever the pool.
            self.protected_since = frame + 1;
            let keep = [self.tree.depth as usize, 2];
            room = [0, 1].map(|i| match self.room(kinds[i], want[i]) {
                0 => 0,
                r => r.saturating_sub(keep[i]).max(1),
            });
        } else {
            wanted.extend(self.wanted(&feedback.prefetch, 1));
            // Stable: within a priority, screen order as the rays reported it.
            wanted.sort_by_key(|(priority, _)| *priority);
            let want = count(self, &wanted);
            room = [0, 1].map(|i| self.room(kinds[i], want[i]));
        }
        let actionable = wanted.len();
        let (mut bricks, mut tiles) = (0usize, 0usize);
        let mut jobs = Vec::new();
        let mut served = 0usize;
        for (_, job) in wanted {
            // A look-ahead may repeat a ray's own request.
            if self.pending.contains(&(job.node, job.kind)) {
                continue;
            }
            if let Some(share) = job.share {
                // Resident content: attach at the next begin_frame. Content in production: wait for it.
                // Neither produces anything, so neither counts against the budget or the room.
                if self.lookup(share).is_some() {
                    self.pending.insert((job.node, job.kind));
                    self.ready.push_back(Finished {
                        job,
                        output: Ok(Output::Shared(share)),
                    });
                    served += 1;
                    continue;
                }
                if let Some(waiters) = self.waiting.get_mut(&share) {
                    self.pending.insert((job.node, job.kind));
                    waiters.push(job);
                    served += 1;
                    continue;
                }
            }
            let (count, limit) = if job.kind == RequestKind::Brick {
                (&mut bricks, self.config.budget.max_bricks.min(room[1]))
            } else {
                (&mut tiles, self.config.budget.max_tiles.min(room[0]))
            };
            if *count >= limit {
                continue;
            }
            *count += 1;
            self.pending.insert((job.node, job.kind));
            if let Some(share) = job.share {
                self.waiting.insert(share, Vec::new());
            }
            jobs.push(job);
        }
        let dispatched = jobs.len() + served;
        self.stats.dispatched += dispatched as u64;
        self.stats.deferred += (actionable - dispatched) as u64;
        self.dispatch(jobs);
        if self.self_check {
            self.check_invariants();
        }
        FrameDecision {
            actionable,
            dispatched,
            deferred: actionable - dispatched,
        }
    }

    /// The requests worth serving, each with its priority (`class` first: 0 for the rays' own requests,
    /// 1 for look-ahead; then coarse level first, subdivisions before bricks of the same level).
    fn wanted(&mut self, requests: &[Request], class: u32) -> Vec<(u32, Job)> {
        let mut wanted = Vec::new();
        for &Request { node, kind } in requests {
            if kind == RequestKind::Brick && class == 0 {
                self.stats.brick_misses += 1;
            }
            if !self.node_is_live(node) || self.pending.contains(&(node, kind)) {
                continue;
            }
            let word = self.nodes[node as usize];
            let useful = match kind {
                RequestKind::Subdivide => {
                    !word.is_constant() && !word.is_terminal() && word.child_tile() == 0
                }
                RequestKind::Brick => !word.is_constant() && !word.has_brick(),
            };
            let key = self.node_key(node);
            if !useful || self.failed.contains_key(&key) {
                continue;
            }
            let tile = node / self.layout.tile_nodes;
            let level_brought = key.level + u32::from(kind == RequestKind::Subdivide);
            let job = Job {
                node,
                key,
                kind,
                generation: self.tile_generation[tile as usize],
                share: match kind {
                    RequestKind::Brick => self.producer.brick_content(key).map(ShareKey::Brick),
                    RequestKind::Subdivide => self.producer.subtree_content(key).map(|content| {
                        ShareKey::Tile(SubtreeKey {
                            level: key.level,
                            content,
                        })
                    }),
                },
            };
            let priority = level_brought * 2 + u32::from(kind == RequestKind::Brick);
            wanted.push((class << 16 | priority, job));
        }
        wanted
    }

    /// Whether serving `job` shares a slot or tile (its content is resident or being produced): no
    /// production, no budget, no room.
    fn is_shared(&self, job: &Job) -> bool {
        job.share
            .is_some_and(|k| self.lookup(k).is_some() || self.waiting.contains_key(&k))
    }

    /// Entries of the pool that `kind` fills that the next frame could allocate (counting up to
    /// `wanted`), less those that productions already dispatched will take.
    fn room(&self, kind: RequestKind, wanted: usize) -> usize {
        if wanted == 0 {
            return 0;
        }
        let waiting = self.pending.iter().filter(|(_, k)| *k == kind).count();
        // Pending attachments to a shared slot or tile take no entry.
        let attaching = self
            .waiting
            .iter()
            .filter(|(share, _)| share.kind() == kind)
            .map(|(_, waiters)| waiters.len())
            .sum::<usize>()
            + self
                .ready
                .iter()
                .filter(|f| matches!(f.output, Ok(Output::Shared(s)) if s.kind() == kind))
                .count();
        let waiting = waiting.saturating_sub(attaching);
        let allocator = match kind {
            RequestKind::Subdivide => &self.tiles,
            RequestKind::Brick => &self.slots,
        };
        allocator
            .evictable(self.protected_since, wanted.saturating_add(waiting))
            .saturating_sub(waiting)
    }

    fn dispatch(&mut self, jobs: Vec<Job>) {
        let producer = self.producer.clone();
        let voxels = self.brick.voxels();
        let n = self.tree.n;
        match &self.workers {
            Some(pool) => {
                for job in jobs {
                    let producer = producer.clone();
                    let sender = self.sender.clone();
                    pool.spawn(move || {
                        // The receiver lives as long as the manager; a send error means it is gone and
                        // the result is no longer wanted.
                        let _ = sender.send(Finished {
                            job,
                            output: produce(&*producer, job, n, voxels),
                        });
                    });
                }
            }
            None => {
                let deadline = self.config.budget.max_time.map(|t| Instant::now() + t);
                let finished = Mutex::new(Vec::with_capacity(jobs.len()));
                jobs.par_iter().for_each(|&job| {
                    if deadline.is_some_and(|d| Instant::now() > d) {
                        return;
                    }
                    let output = produce(&*producer, job, n, voxels);
                    finished
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .push(Finished { job, output });
                });
                let mut finished = finished.into_inner().unwrap_or_else(|p| p.into_inner());
                // Parallel completion order is arbitrary; apply in dispatch order so results are
                // deterministic.
                let order: HashMap<(u32, RequestKind), usize> = jobs
                    .iter()
                    .enumerate()
                    .map(|(i, j)| ((j.node, j.kind), i))
                    .collect();
                finished.sort_by_key(|f| order[&(f.job.node, f.job.kind)]);
                let produced: HashSet<(u32, RequestKind)> =
                    finished.iter().map(|f| (f.job.node, f.job.kind)).collect();
                for job in &jobs {
                    if !produced.contains(&(job.node, job.kind)) {
                        // Cut by the time budget: no longer pending, rays will ask again.
                        self.pending.remove(&(job.node, job.kind));
                        self.release_waiters(*job);
                        self.stats.deferred += 1;
                    }
                }
                self.ready.extend(finished);
            }
        }
    }

    /// Blocks until every dispatched production has finished (async mode), so the next
    /// [`CacheManager::begin_frame`] applies them all. Used when a camera path stops and for tests.
    pub fn wait_for_pending(&mut self) {
        // Jobs waiting for another job's content produce no result of their own.
        let waiters: usize = self.waiting.values().map(Vec::len).sum();
        let expected = self
            .pending
            .len()
            .saturating_sub(self.ready.len() + waiters);
        for _ in 0..expected {
            match self.results.recv() {
                Ok(done) => self.ready.push_back(done),
                Err(_) => break,
            }
        }
    }
}

/// Runs one job on the calling thread.
fn produce(
    producer: &dyn Producer,
    job: Job,
    n: u32,
    voxels: usize,
) -> Result<Output, ProduceError> {
    match job.kind {
        RequestKind::Subdivide => (0..n * n * n)
            .map(|c| producer.classify(job.key.child(n, c)))
            .collect::<Result<Vec<_>, _>>()
            .map(Output::Children),
        RequestKind::Brick => {
            let mut brick = vec![0; voxels];
            producer.produce_brick(job.key, &mut brick)?;
            // Normals are made with the brick, on the producing thread: off the frame loop, once.
            let mut normals = Vec::new();
            producer.produce_normals(job.key, &brick, &mut normals)?;
            Ok(Output::Brick(brick.into(), normals.into()))
        }
    }
}

/// The node word and range word of a freshly classified node.
fn node_from_class(class: &NodeClass) -> (Node, u32) {
    match class.content {
        Content::Empty => (Node::constant(0.0), pack_range(0, 0)),
        Content::Constant(v) => {
            let q = quantize(v);
            (Node::constant(v), pack_range(q, q))
        }
        Content::Data { min, max } => {
            // Round outward so the range word never excludes a stored voxel.
            let lo = (min.clamp(0.0, 1.0) * 65535.0).floor() as u16;
            let hi = (max.clamp(0.0, 1.0) * 65535.0).ceil() as u16;
            (Node::data(class.terminal), pack_range(lo, hi))
        }
    }
}

#[cfg(test)]
mod tests;
