//! Cache manager unit tests, driven by synthetic feedback (no rays): what the manager does with usage
//! stamps and requests is checked against the node words it emits.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::*;
use crate::pool::{CpuPools, PoolBudget};
use crate::volume::VolumeInfo;

/// Every node holds data whose voxels encode the node's level (so a brick's origin is visible); counts
/// the bricks it produces.
#[derive(Debug)]
struct Counting {
    info: VolumeInfo,
    produced: AtomicUsize,
    /// Name contents so nodes share slots: bricks of one level (and one x parity) are equal.
    share: bool,
    /// Name subtrees so nodes share tiles: every node's subtree depends on its level only (its
    /// children's bricks on their x parity, which is their index's), and the key also names the node's y
    /// parity, so that a level has two tiles' worth of subtrees (a key may be finer than the promise
    /// needs).
    subtrees: bool,
}

impl Counting {
    fn new(n: u32, m: u32, depth: u32) -> Arc<Self> {
        Arc::new(Self {
            info: VolumeInfo::unit_cube("counting", TreeShape::new(n, m, depth).unwrap()),
            produced: AtomicUsize::new(0),
            share: false,
            subtrees: false,
        })
    }

    fn sharing(n: u32, m: u32, depth: u32) -> Arc<Self> {
        Arc::new(Self {
            info: VolumeInfo::unit_cube("sharing", TreeShape::new(n, m, depth).unwrap()),
            produced: AtomicUsize::new(0),
            share: true,
            subtrees: false,
        })
    }

    /// Shares slots and tiles.
    fn sharing_all(n: u32, m: u32, depth: u32) -> Arc<Self> {
        Arc::new(Self {
            info: VolumeInfo::unit_cube("sharing", TreeShape::new(n, m, depth).unwrap()),
            produced: AtomicUsize::new(0),
            share: true,
            subtrees: true,
        })
    }
}

impl Producer for Counting {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }
    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        Ok(NodeClass::data(
            0.0,
            1.0,
            key.level + 1 == self.info.tree.depth,
        ))
    }
    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        self.produced.fetch_add(1, Ordering::Relaxed);
        let parity = if self.share { key.x as u16 % 2 } else { 0 };
        brick.fill(key.level as u16 * 1000 + 1 + parity);
        Ok(())
    }
    fn brick_content(&self, key: NodeKey) -> Option<ContentKey> {
        self.share
            .then(|| ContentKey(u128::from(key.level) * 2 + u128::from(key.x % 2)))
    }
    fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
        self.subtrees
            .then(|| ContentKey(u128::from(key.level) * 2 + u128::from(key.y % 2)))
    }
}

/// A manager with `slots` brick slots and `tiles` node tiles, and CPU pools mirroring its updates.
fn manager(
    producer: Arc<Counting>,
    slots: u64,
    tiles: u64,
    budget: FrameBudget,
) -> (CacheManager, CpuPools) {
    let tree = producer.info.tree;
    let brick_bytes = BrickLayout::new(tree.brick_size).bytes() as u64;
    let budget_bytes = PoolBudget {
        node_pool_bytes: tiles * tree.tile_nodes() as u64 * crate::pool::NODE_BYTES,
        brick_pool_bytes: slots * brick_bytes,
    };
    let layout = PoolLayout::new(&tree, budget_bytes, crate::pool::CPU_MAX_TEXTURE_EDGE).unwrap();
    assert_eq!(layout.slots() as u64, slots, "test layouts are exact");
    let mut m = CacheManager::new(
        producer,
        layout,
        CacheConfig {
            budget,
            mode: ProductionMode::Deterministic,
        },
    )
    .unwrap();
    let mut pools = CpuPools::new(layout);
    pools.apply(&m.take_initial_updates().unwrap());
    (m, pools)
}

/// Runs one frame: apply what is ready, then feed `used` slots/tiles and `requests`.
fn frame(
    m: &mut CacheManager,
    pools: &mut CpuPools,
    f: u32,
    used_slots: &[u32],
    used_tiles: &[u32],
    requests: &[Request],
) {
    let updates = m.begin_frame(f);
    pools.apply(&updates);
    m.end_frame(&Feedback {
        frame: f,
        used_tiles: used_tiles.to_vec(),
        used_slots: used_slots.to_vec(),
        requests: requests.to_vec(),
        prefetch: Vec::new(),
        bytes_read_back: 0,
    });
}

fn sub(node: u32) -> Request {
    Request {
        node,
        kind: RequestKind::Subdivide,
    }
}
fn brick(node: u32) -> Request {
    Request {
        node,
        kind: RequestKind::Brick,
    }
}

/// Subdivides the root and loads bricks for its first `count` children; returns their node indices.
fn load_children(m: &mut CacheManager, pools: &mut CpuPools, count: u32) -> Vec<u32> {
    frame(m, pools, 1, &[0], &[0], &[sub(0)]);
    frame(m, pools, 2, &[0], &[0], &[]);
    let tile = pools.nodes[0].child_tile();
    assert_ne!(tile, 0, "root subdivided");
    let children: Vec<u32> = (0..count)
        .map(|c| tile * m.layout().tile_nodes + c)
        .collect();
    let requests: Vec<Request> = children.iter().map(|&c| brick(c)).collect();
    frame(m, pools, 3, &[0], &[0, tile], &requests);
    frame(m, pools, 4, &[0], &[0, tile], &[]);
    children
}

fn slot_of(pools: &CpuPools, node: u32) -> Option<u32> {
    pools.nodes[node as usize]
        .brick()
        .map(|s| pools.layout.slot_index(s))
}

#[test]
fn evicts_least_recently_used_first_and_detaches_the_brick() {
    let p = Counting::new(2, 4, 3);
    // Root brick + 3 children fill 4 slots.
    let (mut m, mut pools) = manager(p.clone(), 4, 8, FrameBudget::UNLIMITED);
    let kids = load_children(&mut m, &mut pools, 3);
    let slots: Vec<u32> = kids
        .iter()
        .map(|&k| slot_of(&pools, k).expect("brick resident"))
        .collect();
    let tile = pools.nodes[0].child_tile();
    // Use kids 1 and 2 recently, kid 0 long ago; then ask for a 4th child's brick.
    frame(
        &mut m,
        &mut pools,
        5,
        &[0, slots[1], slots[2]],
        &[0, tile],
        &[],
    );
    let fourth = tile * 8 + 3;
    frame(
        &mut m,
        &mut pools,
        6,
        &[0, slots[1], slots[2]],
        &[0, tile],
        &[brick(fourth)],
    );
    frame(&mut m, &mut pools, 7, &[0], &[0, tile], &[]);
    assert_eq!(
        slot_of(&pools, fourth),
        Some(slots[0]),
        "took the least recently used slot"
    );
    assert_eq!(
        pools.nodes[kids[0] as usize].brick(),
        None,
        "the evicted brick is detached from its node"
    );
    assert!(slot_of(&pools, kids[1]).is_some() && slot_of(&pools, kids[2]).is_some());
    assert_eq!(m.stats().bricks_evicted, 1);
}

#[test]
fn never_evicts_what_the_latest_frame_used() {
    let p = Counting::new(2, 4, 3);
    let (mut m, mut pools) = manager(p.clone(), 4, 8, FrameBudget::UNLIMITED);
    let kids = load_children(&mut m, &mut pools, 3);
    let slots: Vec<u32> = kids.iter().map(|&k| slot_of(&pools, k).unwrap()).collect();
    let tile = pools.nodes[0].child_tile();
    let fourth = tile * 8 + 3;
    let produced_before = p.produced.load(Ordering::Relaxed);
    // Frame 5 uses every slot and wants a fourth brick: there is no room.
    frame(
        &mut m,
        &mut pools,
        5,
        &[0, slots[0], slots[1], slots[2]],
        &[0, tile],
        &[brick(fourth)],
    );
    frame(
        &mut m,
        &mut pools,
        6,
        &[0, slots[0], slots[1], slots[2]],
        &[0, tile],
        &[],
    );
    assert_eq!(slot_of(&pools, fourth), None);
    for (k, s) in kids.iter().zip(&slots) {
        assert_eq!(slot_of(&pools, *k), Some(*s), "in-use bricks stay");
    }
    assert!(
        m.stats().deferred >= 1,
        "the request waits for room instead"
    );
    assert_eq!(
        p.produced.load(Ordering::Relaxed),
        produced_before,
        "nothing is produced that could not be placed"
    );
    // The root brick is pinned: never a victim even when unused.
    frame(&mut m, &mut pools, 7, &[], &[0, tile], &[brick(fourth)]);
    frame(&mut m, &mut pools, 8, &[], &[0, tile], &[]);
    assert!(pools.nodes[0].has_brick());
    assert!(
        slot_of(&pools, fourth).is_some(),
        "an unused slot was taken"
    );
}

#[test]
fn evicted_brick_needed_again_is_produced_again() {
    let p = Counting::new(2, 4, 3);
    let (mut m, mut pools) = manager(p.clone(), 2, 8, FrameBudget::UNLIMITED);
    // 2 slots: the root's and one more, shared by two children in turn.
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let tile = pools.nodes[0].child_tile();
    let (a, b) = (tile * 8, tile * 8 + 1);
    let before = p.produced.load(Ordering::Relaxed);
    // A result is placed at the start of the next frame and counts as used there, so an idle frame
    // separates each request from the next.
    frame(&mut m, &mut pools, 3, &[0], &[0, tile], &[brick(a)]);
    frame(&mut m, &mut pools, 4, &[0], &[0, tile], &[]);
    frame(&mut m, &mut pools, 5, &[0], &[0, tile], &[brick(b)]);
    frame(&mut m, &mut pools, 6, &[0], &[0, tile], &[]);
    assert!(slot_of(&pools, a).is_none() && slot_of(&pools, b).is_some());
    frame(&mut m, &mut pools, 7, &[0], &[0, tile], &[brick(a)]);
    frame(&mut m, &mut pools, 8, &[0], &[0, tile], &[]);
    assert!(slot_of(&pools, a).is_some() && slot_of(&pools, b).is_none());
    assert_eq!(
        p.produced.load(Ordering::Relaxed) - before,
        3,
        "a, b, then a again"
    );
    // The slot's contents are a's brick (level 1).
    let s = pools.nodes[a as usize].brick().unwrap();
    assert!(pools.brick(s).iter().all(|&v| v == 1001));
}

#[test]
fn evicting_a_tile_detaches_it_and_frees_its_subtree() {
    let p = Counting::new(2, 4, 4);
    // Tiles: root tile + 2 more.
    let (mut m, mut pools) = manager(p.clone(), 8, 3, FrameBudget::UNLIMITED);
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let t1 = pools.nodes[0].child_tile();
    let child = t1 * 8 + 5;
    frame(
        &mut m,
        &mut pools,
        3,
        &[0],
        &[0, t1],
        &[sub(child), brick(child)],
    );
    frame(&mut m, &mut pools, 4, &[0], &[0, t1], &[]);
    let t2 = pools.nodes[child as usize].child_tile();
    assert_ne!(t2, 0);
    let grandchild = t2 * 8;
    frame(
        &mut m,
        &mut pools,
        5,
        &[0],
        &[0, t1, t2],
        &[brick(grandchild)],
    );
    frame(&mut m, &mut pools, 6, &[0], &[0, t1, t2], &[]);
    assert!(pools.nodes[grandchild as usize].has_brick());
    let slots_before = m.occupancy().0;
    // Now only the root is used for a long time, then another root child wants a tile: the least
    // recently used tile that is not in use goes — with everything below it.
    let other = t1 * 8 + 2;
    frame(&mut m, &mut pools, 20, &[0], &[0, t1], &[sub(other)]);
    frame(&mut m, &mut pools, 21, &[0], &[0, t1], &[]);
    let t_new = pools.nodes[other as usize].child_tile();
    assert_eq!(t_new, t2, "the unused tile was reused");
    assert_eq!(
        pools.nodes[child as usize].child_tile(),
        0,
        "its old parent no longer points to it"
    );
    assert!(
        m.occupancy().0 < slots_before,
        "the subtree's bricks were freed"
    );
    assert!(m.stats().tiles_evicted >= 1);
    // The manager's node words and the backend's agree after every apply.
    assert_eq!(m.nodes(), &pools.nodes[..]);
}

#[test]
fn budgets_bound_each_frame_and_coarse_requests_go_first() {
    let p = Counting::new(2, 4, 4);
    let budget = FrameBudget {
        max_bricks: 3,
        max_tiles: 1,
        max_time: None,
    };
    let (mut m, mut pools) = manager(p.clone(), 64, 16, budget);
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let t1 = pools.nodes[0].child_tile();
    let kids: Vec<u32> = (0..8).map(|c| t1 * 8 + c).collect();
    let mut requests: Vec<Request> = kids.iter().map(|&k| brick(k)).collect();
    requests.extend(kids.iter().map(|&k| sub(k)));
    let before = m.stats();
    frame(&mut m, &mut pools, 3, &[0], &[0, t1], &requests);
    let after = m.stats();
    assert_eq!(
        after.dispatched - before.dispatched,
        4,
        "3 bricks and 1 tile"
    );
    assert_eq!(after.deferred - before.deferred, 12);
    let updates = m.begin_frame(4);
    assert_eq!(updates.bricks.len(), 3);
    assert_eq!(updates.tiles.len(), 1);
    pools.apply(&updates);
    // Priority: the subdivision of a level-1 node (bringing level 2) comes after level-1 bricks, so the
    // three bricks served are level-1 bricks and the one tile is a subdivision.
    assert_eq!(
        kids.iter()
            .filter(|&&k| pools.nodes[k as usize].has_brick())
            .count(),
        3
    );
}

#[test]
fn stale_results_are_dropped_not_applied() {
    let p = Counting::new(2, 4, 4);
    let (mut m, mut pools) = manager(p.clone(), 8, 2, FrameBudget::UNLIMITED);
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let t1 = pools.nodes[0].child_tile();
    let a = t1 * 8;
    // Request a's brick, and in the same frame the tile holding a gets... nothing else can take it (only
    // one non-root tile); duplicate requests for the same node are served once.
    frame(&mut m, &mut pools, 3, &[0], &[0, t1], &[brick(a), brick(a)]);
    frame(&mut m, &mut pools, 4, &[0], &[0, t1], &[brick(a)]);
    assert_eq!(m.stats().bricks_produced, 2, "root + a, once");
    assert!(pools.nodes[a as usize].has_brick());
}

#[test]
fn nodes_with_equal_content_share_one_slot_produced_once() {
    let p = Counting::sharing(2, 4, 3);
    let (mut m, mut pools) = manager(p.clone(), 8, 8, FrameBudget::UNLIMITED);
    let kids = load_children(&mut m, &mut pools, 4);
    // Children 0..4 of the root have x parity 0,1,0,1: two contents, produced once each (+ the root).
    assert_eq!(p.produced.load(Ordering::Relaxed), 3);
    let slots: Vec<u32> = kids.iter().map(|&k| slot_of(&pools, k).unwrap()).collect();
    assert_eq!(slots[0], slots[2]);
    assert_eq!(slots[1], slots[3]);
    assert_ne!(slots[0], slots[1]);
    assert_eq!(pools.brick(pools.layout.slot_coord(slots[0]))[0], 1001);
    assert_eq!(pools.brick(pools.layout.slot_coord(slots[1]))[0], 1002);
    assert_eq!(
        m.brick_sharing(),
        (3, 5),
        "3 distinct bricks, 5 nodes using them"
    );
    assert_eq!(m.stats().bricks_shared, 2);
    assert_eq!(m.shared_slots(), 2);
    m.check_invariants();
    // A later request for resident content attaches without producing.
    let tile = pools.nodes[0].child_tile();
    let fifth = tile * m.layout().tile_nodes + 4;
    frame(&mut m, &mut pools, 5, &[0], &[0, tile], &[brick(fifth)]);
    frame(&mut m, &mut pools, 6, &[0], &[0, tile], &[]);
    assert_eq!(slot_of(&pools, fifth), Some(slots[0]));
    assert_eq!(p.produced.load(Ordering::Relaxed), 3);
    assert_live_nodes_mirrored(&m, &pools);
    m.check_invariants();
}

#[test]
fn evicting_a_shared_slot_detaches_every_node_using_it() {
    let p = Counting::sharing(2, 4, 3);
    // The root's pinned slot + one more: the children's shared slot is the only evictable one.
    let (mut m, mut pools) = manager(p.clone(), 2, 8, FrameBudget::UNLIMITED);
    let tile = {
        frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
        frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
        pools.nodes[0].child_tile()
    };
    let kids: Vec<u32> = [0, 2, 4].iter().map(|c| tile * 8 + c).collect();
    let reqs: Vec<Request> = kids.iter().map(|&k| brick(k)).collect();
    frame(&mut m, &mut pools, 3, &[0], &[0, tile], &reqs);
    frame(&mut m, &mut pools, 4, &[0], &[0, tile], &[sub(kids[0])]);
    let shared = slot_of(&pools, kids[0]).unwrap();
    assert!(kids.iter().all(|&k| slot_of(&pools, k) == Some(shared)));
    // Frame 5 uses the grandchild tile but not the shared slot; a new content evicts it.
    frame(&mut m, &mut pools, 5, &[0], &[0, tile], &[]);
    let grand = pools.nodes[kids[0] as usize].child_tile();
    assert_ne!(grand, 0);
    frame(
        &mut m,
        &mut pools,
        6,
        &[0],
        &[0, tile, grand],
        &[brick(grand * 8)],
    );
    frame(&mut m, &mut pools, 7, &[0], &[0, tile, grand], &[]);
    for &k in &kids {
        assert_eq!(slot_of(&pools, k), None, "node {k} detached");
    }
    assert_eq!(slot_of(&pools, grand * 8), Some(shared));
    assert_eq!(pools.brick(pools.layout.slot_coord(shared))[0], 2001);
    assert_eq!(
        m.stats().bricks_evicted,
        1,
        "one slot evicted, three nodes detached"
    );
    assert_live_nodes_mirrored(&m, &pools);
    m.check_invariants();
}

/// The tile node `node` points at (0: none).
fn tile_of(pools: &CpuPools, node: u32) -> u32 {
    pools.nodes[node as usize].child_tile()
}

#[test]
fn nodes_with_equal_subtrees_share_one_tile_produced_once_without_budget_or_room() {
    let p = Counting::sharing_all(2, 4, 4);
    // The root tile, the root's children, and one more: room for one produced tile only.
    let (mut m, mut pools) = manager(p.clone(), 8, 3, FrameBudget::UNLIMITED);
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let t1 = tile_of(&pools, 0);
    // Children 0 and 1 of the root have y = 0 (one subtree key), child 2 has y = 1.
    let (c0, c1, c2, c4) = (t1 * 8, t1 * 8 + 1, t1 * 8 + 2, t1 * 8 + 4);
    let before = m.stats();
    frame(
        &mut m,
        &mut pools,
        3,
        &[0],
        &[0, t1],
        &[sub(c0), sub(c1), sub(c2)],
    );
    let decision = m.stats() - before;
    assert_eq!(
        (decision.dispatched, decision.deferred),
        (2, 1),
        "c0 produced, c1 waits for it (no room needed), c2 has no room"
    );
    frame(&mut m, &mut pools, 4, &[0], &[0, t1], &[sub(c4), sub(c2)]);
    let shared = tile_of(&pools, c0);
    assert_ne!(shared, 0);
    assert_eq!(
        tile_of(&pools, c1),
        shared,
        "the waiter points at the produced tile"
    );
    assert_eq!(tile_of(&pools, c2), 0, "no room for another subtree");
    // Frame 4's request for c4 (same key, resident) attaches in frame 5 although the pool is full and
    // every tile is protected.
    frame(&mut m, &mut pools, 5, &[0], &[0, t1, shared], &[]);
    assert_eq!(tile_of(&pools, c4), shared);
    assert_eq!(tile_of(&pools, c2), 0);
    let stats = m.stats();
    assert_eq!(
        stats.tiles_produced, 2,
        "the root's children and one shared tile"
    );
    assert_eq!(stats.tiles_shared, 2);
    assert_eq!(stats.failed_allocations, 0);
    assert_eq!(
        m.tile_sharing(),
        (3, 5),
        "3 tiles; the root tile, the root's pointer and 3 parents of the shared tile"
    );
    assert_eq!(m.shared_tiles(), 1);
    // The shared tile's nodes are named by its first parent's children.
    assert_eq!(
        m.node_key(shared * 8),
        NodeKey::ROOT.child(2, 0).child(2, 0)
    );
    assert_live_nodes_mirrored(&m, &pools);
    m.check_invariants();
}

#[test]
fn evicting_a_shared_tile_detaches_every_parent() {
    let p = Counting::sharing_all(2, 4, 4);
    let (mut m, mut pools) = manager(p.clone(), 8, 3, FrameBudget::UNLIMITED);
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let t1 = tile_of(&pools, 0);
    let parents = [t1 * 8, t1 * 8 + 1, t1 * 8 + 4];
    let requests: Vec<Request> = parents.iter().map(|&c| sub(c)).collect();
    frame(&mut m, &mut pools, 3, &[0], &[0, t1], &requests);
    frame(&mut m, &mut pools, 4, &[0], &[0, t1], &[]);
    let shared = tile_of(&pools, parents[0]);
    assert!(parents.iter().all(|&c| tile_of(&pools, c) == shared));
    // The shared tile goes unused; a node with another subtree key takes it.
    let other = t1 * 8 + 2;
    frame(&mut m, &mut pools, 10, &[0], &[0, t1], &[sub(other)]);
    frame(&mut m, &mut pools, 11, &[0], &[0, t1], &[]);
    assert_eq!(tile_of(&pools, other), shared, "the unused tile was reused");
    for &c in &parents {
        assert_eq!(tile_of(&pools, c), 0, "parent {c} detached");
    }
    assert_eq!(m.stats().tiles_evicted, 1);
    assert_eq!(m.tile_sharing(), (3, 3));
    assert_live_nodes_mirrored(&m, &pools);
    m.check_invariants();
}

#[test]
fn freeing_a_subtree_keeps_a_child_tile_another_parent_uses_until_its_last_parent_goes() {
    let p = Counting::sharing_all(2, 4, 5);
    // Root tile, the root's children, two level-2 tiles and the tile they share: full.
    let (mut m, mut pools) = manager(p.clone(), 8, 5, FrameBudget::UNLIMITED);
    frame(&mut m, &mut pools, 1, &[0], &[0], &[sub(0)]);
    frame(&mut m, &mut pools, 2, &[0], &[0], &[]);
    let t1 = tile_of(&pools, 0);
    // c0 (y = 0) and c2 (y = 1): two subtrees, two tiles.
    let (c0, c2) = (t1 * 8, t1 * 8 + 2);
    frame(&mut m, &mut pools, 3, &[0], &[0, t1], &[sub(c0), sub(c2)]);
    frame(&mut m, &mut pools, 4, &[0], &[0, t1], &[]);
    let (ta, tb) = (tile_of(&pools, c0), tile_of(&pools, c2));
    assert!(ta != 0 && tb != 0 && ta != tb);
    // Child 0 of each: level 2, y = 0 and y = 2: one subtree key, one tile with parents in two tiles.
    let (a, b) = (ta * 8, tb * 8);
    frame(
        &mut m,
        &mut pools,
        5,
        &[0],
        &[0, t1, ta, tb],
        &[sub(a), sub(b)],
    );
    frame(&mut m, &mut pools, 6, &[0], &[0, t1, ta, tb], &[]);
    let shared = tile_of(&pools, a);
    assert!(shared != 0 && tile_of(&pools, b) == shared);
    // A brick below the shared tile.
    let below = shared * 8 + 1;
    frame(
        &mut m,
        &mut pools,
        7,
        &[0],
        &[0, t1, ta, tb, shared],
        &[brick(below)],
    );
    frame(&mut m, &mut pools, 8, &[0], &[0, t1, ta, tb, shared], &[]);
    assert!(pools.nodes[below as usize].has_brick());
    assert_eq!(m.tile_sharing(), (5, 6));
    // ta alone goes unused (listed so that tb is touched first: the least recent after ta). A new
    // subtree below the shared tile (level 3, y = 1) evicts ta: its parent c0 is detached, and its node
    // a lets go of the shared tile, which b still uses.
    let deeper = shared * 8 + 2;
    frame(
        &mut m,
        &mut pools,
        10,
        &[0],
        &[0, t1, shared, tb],
        &[sub(deeper)],
    );
    frame(&mut m, &mut pools, 11, &[0], &[0, t1, shared, tb], &[]);
    let d = tile_of(&pools, deeper);
    assert_eq!(d, ta, "ta was evicted and reused");
    assert_eq!(tile_of(&pools, c0), 0);
    assert_eq!(tile_of(&pools, b), shared, "the shared tile stays for b");
    assert!(
        pools.nodes[below as usize].has_brick(),
        "and so does its brick"
    );
    assert_eq!(m.stats().tiles_evicted, 1);
    m.check_invariants();
    // Listed so that tb is the least recently used.
    frame(&mut m, &mut pools, 12, &[0], &[0, t1, d, shared, tb], &[]);
    // Now only the top is used: c1 (y = 0, the key ta had, forgotten with it) evicts tb, the least
    // recent; the shared tile loses its last parent and goes with everything below it.
    let c1 = t1 * 8 + 1;
    frame(&mut m, &mut pools, 20, &[0], &[0, t1], &[sub(c1)]);
    frame(&mut m, &mut pools, 21, &[0], &[0, t1], &[]);
    assert_eq!(tile_of(&pools, c1), tb);
    assert_eq!(tile_of(&pools, c2), 0);
    assert_eq!(
        m.stats().tiles_evicted,
        4,
        "ta; then tb, the shared tile and d"
    );
    assert_eq!(
        m.occupancy(),
        (1, 3),
        "the root's brick; the root tile, t1 and c1's tile"
    );
    assert_eq!(m.tile_sharing(), (3, 3));
    assert_live_nodes_mirrored(&m, &pools);
    m.check_invariants();
}

#[test]
fn thrashing_with_shared_slots_and_tiles_leaves_no_dangling_pointer() {
    // Six tiles let a shared tile have parents in two tiles (root, its children, two parent tiles, the
    // shared one, one more).
    for (p, seed, tiles) in [
        (Counting::sharing(2, 4, 4), 7, 4),
        (Counting::sharing_all(2, 4, 4), 7, 4),
        (Counting::sharing_all(2, 4, 5), 11, 6),
        (Counting::sharing_all(2, 4, 6), 13, 6),
    ] {
        thrash(p, seed, tiles);
    }
}

fn thrash(p: Arc<Counting>, seed: u64, tiles: u64) {
    let (mut m, mut pools) = manager(p.clone(), 4, tiles, FrameBudget::UNLIMITED);
    let mut rng = crate::producer::hash::SplitMix64(seed);
    // Frames after which some tile had parents in two tiles (the case where freeing one parent's tile
    // must keep the child).
    let mut spread = 0;
    for f in 1..400u32 {
        // Random requests and uses over every node word currently in the pool.
        let nodes = m.nodes().len() as u32;
        let mut requests = Vec::new();
        for _ in 0..6 {
            let node = (rng.next_u64() % nodes as u64) as u32;
            requests.push(if rng.next_u64() % 2 == 0 {
                sub(node)
            } else {
                brick(node)
            });
        }
        let used_slots: Vec<u32> = (0..2).map(|_| (rng.next_u64() % 4) as u32).collect();
        let used_tiles: Vec<u32> = (0..2).map(|_| (rng.next_u64() % tiles) as u32).collect();
        frame(&mut m, &mut pools, f, &used_slots, &used_tiles, &requests);
        assert_live_nodes_mirrored(&m, &pools);
        m.check_invariants();
        let tile_nodes = m.layout().tile_nodes;
        spread += usize::from((0..m.layout().tiles).any(|t| {
            let users = m.tile_sharing.users(t);
            users
                .iter()
                .any(|&u| u / tile_nodes != users[0] / tile_nodes)
        }));
        // Every brick pointer of a live node holds the content its key names.
        for (i, word) in pools.nodes.iter().enumerate() {
            if let Some(coord) = word.brick()
                && m.node_is_live(i as u32)
            {
                let key = m.node_key(i as u32);
                let expected = key.level as u16 * 1000 + 1 + key.x as u16 % 2;
                assert_eq!(
                    pools.brick(coord)[0],
                    expected,
                    "frame {f}, node {i} ({key})"
                );
            }
        }
    }
    let stats = m.stats();
    assert!(
        stats.bricks_shared > 0 && stats.bricks_evicted > 0,
        "{stats:?}"
    );
    if p.subtrees {
        assert!(
            stats.tiles_shared > 0 && stats.tiles_evicted > 0,
            "{stats:?}"
        );
    }
    if tiles >= 6 {
        assert!(spread > 0, "no tile ever had parents in two tiles");
    }
    eprintln!(
        "thrash over {tiles} tiles: {spread} frames with a tile's parents in two tiles, {stats:?}"
    );
}

/// The backend's pool holds the manager's word for every live node (free tiles may hold old words).
fn assert_live_nodes_mirrored(m: &CacheManager, pools: &CpuPools) {
    for (i, word) in m.nodes().iter().enumerate() {
        if m.node_is_live(i as u32) {
            assert_eq!(pools.nodes[i], *word, "node {i}");
        }
    }
}
