//! The conformance suite every [`Producer`] runs: the contract of [`crate::producer`], checked.
//!
//! [`check`] samples nodes deterministically across all levels — every node of the first few levels, the
//! nodes at the origin and far corner of the real volume on every level, and a bounded number of
//! pseudo-random root-to-leaf descents that prefer `Data` children — and checks, for each:
//!
//! - **determinism and thread safety**: classes and bricks produced on worker threads equal those
//!   produced again serially;
//! - **errors, not panics**: a wrong-size buffer is [`ProduceError::BadBuffer`], a key outside the tree is
//!   [`ProduceError::OutOfTree`];
//! - **classes**: `terminal` at the finest level; constant nodes are terminal; nodes beyond the real
//!   volume's dims are `Empty`; a constant node's children are constant with the same value (treating it
//!   as a leaf loses nothing);
//! - **constant bricks**: an `Empty`/`Constant(v)` brick holds `v` (the border too, unless
//!   [`ConformanceOptions::constant_border_exact`] is off);
//! - **bounds**: `Data { min, max }` bounds every voxel, border included;
//! - **borders**: a data brick's border layer equals the face neighbour's adjacent interior layer, and
//!   every layer beyond the real volume replicates the nearest layer inside (clamp-to-edge);
//! - **mip**: a data brick's interior voxel equals the box filter of the finer voxels it covers in its
//!   children's bricks ([`ConformanceOptions::mip_tolerance`]), or, for producers that prefilter
//!   procedurally, the brick's mean equals its children's mean within
//!   [`ConformanceOptions::prefilter_tolerance`];
//! - **shared subtrees**: sampled nodes with the same [`Producer::subtree_content`] have, child by child,
//!   equal classes, brick content keys and subtree keys, and bit-identical bricks and normals
//!   ([`check_subtree_keys`], at most [`ConformanceOptions::subtree_pairs`] pairs).
//!
//! Failures panic with the producer's name, the node, the brick voxel and the values involved, so the
//! suite reads as a test (`check` is meant to be called from `#[test]` functions).

use std::collections::{BTreeSet, HashMap};
use std::panic::{AssertUnwindSafe, catch_unwind};

use rayon::prelude::*;

use crate::brick::{BrickLayout, Voxel, dequantize};
use crate::producer::grid::{beyond_dims, clamp_to_edge, level_dims};
use crate::producer::hash::SplitMix64;
use crate::producer::{Content, ContentKey, NodeClass, ProduceError, Producer};
use crate::tree::{NodeKey, TreeShape};
use crate::volume::VolumeInfo;

pub use crate::brick::QUANTUM;

/// What [`check`] tolerates and how much of the tree it samples.
#[derive(Debug, Clone, PartialEq)]
pub struct ConformanceOptions {
    /// Largest accepted difference between two values that must agree (constant bricks, bounds, borders).
    pub value_tolerance: f32,
    /// Whether the border of an `Empty`/`Constant` brick must hold the constant too. Producers that decide
    /// emptiness on a node's interior only (the Menger sponge) set it to `false`.
    pub constant_border_exact: bool,
    /// Largest accepted difference between a voxel and the box filter of the finer voxels it covers;
    /// `None` for producers that prefilter procedurally instead of box filtering.
    pub mip_tolerance: Option<f32>,
    /// With `mip_tolerance: None`: largest accepted difference between the mean of a brick's interior and
    /// the mean of the finer voxels it covers.
    pub prefilter_tolerance: f32,
    /// Levels whose every node is checked, as long as a level has at most `max_full_level_nodes` nodes.
    pub full_levels: u32,
    pub max_full_level_nodes: u64,
    /// Pseudo-random root-to-leaf descents, each adding one node per level.
    pub descents: u32,
    /// Seed of the descents.
    pub seed: u64,
    /// Pairs of sampled nodes with equal subtree keys whose children are compared.
    pub subtree_pairs: usize,
}

impl Default for ConformanceOptions {
    fn default() -> Self {
        Self {
            value_tolerance: QUANTUM,
            constant_border_exact: true,
            mip_tolerance: Some(1.01 * QUANTUM),
            prefilter_tolerance: 0.02,
            full_levels: 3,
            max_full_level_nodes: 512,
            descents: 12,
            seed: 0x5EED_C0DE_F00D_BEEF,
            subtree_pairs: 8,
        }
    }
}

/// What [`check`] looked at, so tests can assert the suite did not pass vacuously.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ConformanceReport {
    pub nodes: usize,
    pub data_nodes: usize,
    pub constant_nodes: usize,
    /// Brick faces compared with a neighbour's interior.
    pub faces: usize,
    /// Data nodes whose brick was compared with its children's.
    pub mip_nodes: usize,
    /// Pairs of nodes with equal subtree keys whose children were compared.
    pub shared_subtrees: usize,
}

/// Runs the conformance suite on `producer`; panics on the first violation. See the module docs.
pub fn check(producer: &dyn Producer, options: &ConformanceOptions) -> ConformanceReport {
    let mut checker = Checker::new(producer, options);
    checker.check_info();
    checker.check_errors();
    let keys = checker.sample();
    checker.produce_in_parallel(&keys);
    for &key in &keys {
        checker.check_node(key);
    }
    checker.report.shared_subtrees = check_subtree_keys(producer, &keys, options.subtree_pairs);
    checker.report
}

/// Checks the promise of [`Producer::subtree_content`] on `keys`: nodes among them with the same key are
/// compared with the first of them, one pair per key in turn, at most `max_pairs` pairs: child by child
/// (same index), equal classes, equal `brick_content` and `subtree_content`, and for data children
/// bit-identical bricks and normals (equal subtree keys of the children carry the promise further down).
/// Returns the pairs compared; panics on a violation.
pub fn check_subtree_keys(producer: &dyn Producer, keys: &[NodeKey], max_pairs: usize) -> usize {
    let info = producer.info();
    let tree = info.tree;
    let layout = BrickLayout::new(tree.brick_size);
    let mut groups: std::collections::BTreeMap<ContentKey, Vec<NodeKey>> = Default::default();
    for &key in keys {
        if let Some(k) = producer.subtree_content(key) {
            groups.entry(k).or_default().push(key);
        }
    }
    let mut pairs = Vec::new();
    let mut round = 1;
    while pairs.len() < max_pairs {
        let before = pairs.len();
        for members in groups.values().filter(|m| m.len() > round) {
            if pairs.len() < max_pairs {
                pairs.push((members[0], members[round]));
            }
        }
        if pairs.len() == before {
            break;
        }
        round += 1;
    }
    let fail = |a: NodeKey, b: NodeKey, what: String| -> ! {
        panic!(
            "conformance of producer '{}' ({tree}) failed: nodes {a} and {b} have subtree key {:?} but {what}",
            info.name,
            producer.subtree_content(a)
        )
    };
    let produce = |key: NodeKey| {
        let mut brick = vec![0; layout.voxels()];
        let mut normals = Vec::new();
        producer
            .produce_brick(key, &mut brick)
            .and_then(|()| producer.produce_normals(key, &brick, &mut normals))
            .unwrap_or_else(|e| panic!("producing {key} failed: {e}"));
        (brick, normals)
    };
    for &(a, b) in &pairs {
        if a.level + 1 >= tree.depth {
            fail(
                a,
                b,
                format!("{a} is at the finest level: it has no subtree"),
            );
        }
        for c in 0..tree.tile_nodes() {
            let (ca, cb) = (a.child(tree.n, c), b.child(tree.n, c));
            let class = |k: NodeKey| {
                producer
                    .classify(k)
                    .unwrap_or_else(|e| panic!("classify {k} failed: {e}"))
            };
            let (class_a, class_b) = (class(ca), class(cb));
            if class_a != class_b {
                fail(a, b, format!("child {c} is {class_a:?} and {class_b:?}"));
            }
            let (ka, kb) = (producer.brick_content(ca), producer.brick_content(cb));
            if ka != kb {
                fail(
                    a,
                    b,
                    format!("child {c} has brick contents {ka:?} and {kb:?}"),
                );
            }
            let (sa, sb) = (producer.subtree_content(ca), producer.subtree_content(cb));
            if sa != sb {
                fail(
                    a,
                    b,
                    format!("child {c} has subtree keys {sa:?} and {sb:?}"),
                );
            }
            if matches!(class_a.content, Content::Data { .. }) {
                let ((va, na), (vb, nb)) = (produce(ca), produce(cb));
                if let Some(i) = first_difference(&va, &vb) {
                    fail(
                        a,
                        b,
                        format!(
                            "child {c}'s bricks differ at voxel {i}: {} and {}",
                            va[i], vb[i]
                        ),
                    );
                }
                if na != nb {
                    fail(a, b, format!("child {c}'s normals differ"));
                }
            }
        }
    }
    pairs.len()
}

struct Checker<'a> {
    producer: &'a dyn Producer,
    options: &'a ConformanceOptions,
    info: VolumeInfo,
    tree: TreeShape,
    layout: BrickLayout,
    classes: HashMap<NodeKey, NodeClass>,
    bricks: HashMap<NodeKey, Vec<Voxel>>,
    report: ConformanceReport,
}

impl<'a> Checker<'a> {
    fn new(producer: &'a dyn Producer, options: &'a ConformanceOptions) -> Self {
        let info = producer.info().clone();
        let tree = info.tree;
        Self {
            producer,
            options,
            info,
            tree,
            layout: BrickLayout::new(tree.brick_size),
            classes: HashMap::new(),
            bricks: HashMap::new(),
            report: ConformanceReport::default(),
        }
    }

    fn fail(&self, key: Option<NodeKey>, message: String) -> ! {
        match key {
            Some(key) => panic!(
                "conformance of producer '{}' ({}) failed at node {key}: {message}",
                self.info.name, self.tree
            ),
            None => panic!(
                "conformance of producer '{}' ({}) failed: {message}",
                self.info.name, self.tree
            ),
        }
    }

    fn check_info(&self) {
        let info = &self.info;
        let res = self.tree.virtual_resolution();
        if info.dims.iter().any(|&d| d == 0 || d > res) {
            self.fail(
                None,
                format!("dims {:?} must lie in 1..={res} per axis", info.dims),
            );
        }
        if info.spacing.iter().any(|&s| !(s.is_finite() && s > 0.0)) {
            self.fail(
                None,
                format!("spacing {:?} must be finite and positive", info.spacing),
            );
        }
        let [lo, hi] = info.value_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            self.fail(
                None,
                format!("value range [{lo}, {hi}] must be finite and increasing"),
            );
        }
    }

    /// Wrong-size buffers and keys outside the tree are errors, never panics.
    fn check_errors(&self) {
        let good = self.layout.voxels();
        for len in [0, good - 1, good + 1] {
            let mut buffer = vec![0; len];
            let key = NodeKey::ROOT;
            match self.guard("produce_brick with a wrong-size buffer", key, || {
                self.producer.produce_brick(key, &mut buffer)
            }) {
                Err(ProduceError::BadBuffer { got, expected, .. })
                    if got == len && expected == good => {}
                other => self.fail(
                    Some(key),
                    format!(
                        "a buffer of {len} voxels (expected {good}) gave {other:?}, not BadBuffer"
                    ),
                ),
            }
        }
        let depth = self.tree.depth;
        let finest = self.tree.finest_level();
        let past = self.tree.nodes_per_axis(finest) as u32;
        for key in [
            NodeKey::new(depth, 0, 0, 0),
            NodeKey::new(0, 1, 0, 0),
            NodeKey::new(finest, 0, past, 0),
            NodeKey::new(finest, 0, 0, past),
        ] {
            let classified = self.guard("classify outside the tree", key, || {
                self.producer.classify(key).map(|_| ())
            });
            let mut buffer = vec![0; good];
            let produced = self.guard("produce_brick outside the tree", key, || {
                self.producer.produce_brick(key, &mut buffer)
            });
            for (what, result) in [("classify", classified), ("produce_brick", produced)] {
                if !matches!(result, Err(ProduceError::OutOfTree { .. })) {
                    self.fail(
                        Some(key),
                        format!("{what} of a key outside the tree gave {result:?}, not OutOfTree"),
                    );
                }
            }
        }
    }

    /// Runs `f`, turning a panic into a conformance failure that says what was being done.
    fn guard<T>(&self, what: &str, key: NodeKey, f: impl FnOnce() -> T) -> T {
        catch_unwind(AssertUnwindSafe(f))
            .unwrap_or_else(|_| self.fail(Some(key), format!("{what} panicked")))
    }

    fn class(&mut self, key: NodeKey) -> NodeClass {
        if let Some(&class) = self.classes.get(&key) {
            return class;
        }
        let class = self
            .producer
            .classify(key)
            .unwrap_or_else(|e| self.fail(Some(key), format!("classify failed: {e}")));
        self.classes.insert(key, class);
        class
    }

    fn produce(&self, key: NodeKey) -> Vec<Voxel> {
        let mut brick = vec![0; self.layout.voxels()];
        self.producer
            .produce_brick(key, &mut brick)
            .unwrap_or_else(|e| self.fail(Some(key), format!("produce_brick failed: {e}")));
        brick
    }

    fn ensure_brick(&mut self, key: NodeKey) {
        if !self.bricks.contains_key(&key) {
            let brick = self.produce(key);
            self.bricks.insert(key, brick);
        }
    }

    fn brick(&self, key: NodeKey) -> &[Voxel] {
        &self.bricks[&key]
    }

    /// The nodes to check, in a deterministic order.
    fn sample(&mut self) -> Vec<NodeKey> {
        let tree = self.tree;
        let mut keys = BTreeSet::new();
        for level in 0..tree.depth.min(self.options.full_levels) {
            let per_axis = tree.nodes_per_axis(level);
            if per_axis.pow(3) > self.options.max_full_level_nodes {
                break;
            }
            let per_axis = per_axis as u32;
            for z in 0..per_axis {
                for y in 0..per_axis {
                    for x in 0..per_axis {
                        keys.insert(NodeKey::new(level, x, y, z));
                    }
                }
            }
        }
        for level in 0..tree.depth {
            let m = tree.brick_size as u64;
            let far = level_dims(&self.info, level).map(|d| ((d - 1) / m) as u32);
            keys.insert(NodeKey::new(level, 0, 0, 0));
            keys.insert(NodeKey::new(level, far[0], far[1], far[2]));
        }
        let mut rng = SplitMix64(self.options.seed);
        for _ in 0..self.options.descents {
            self.descend(&mut rng, &mut keys);
        }
        keys.into_iter().collect()
    }

    /// One root-to-leaf walk: at each node pick a child, a `Data` one seven times in eight when there is
    /// one, so the walk reaches the finest level where the data is.
    fn descend(&mut self, rng: &mut SplitMix64, keys: &mut BTreeSet<NodeKey>) {
        let n = self.tree.n;
        let mut key = NodeKey::ROOT;
        loop {
            keys.insert(key);
            if key.level == self.tree.finest_level() || self.class(key).terminal {
                return;
            }
            let children: Vec<NodeKey> = (0..self.tree.tile_nodes())
                .map(|c| key.child(n, c))
                .collect();
            let data: Vec<NodeKey> = children
                .iter()
                .copied()
                .filter(|&c| matches!(self.class(c).content, Content::Data { .. }))
                .collect();
            let pool = if !data.is_empty() && rng.next_u64() % 8 != 0 {
                &data
            } else {
                &children
            };
            key = pool[(rng.next_u64() % pool.len() as u64) as usize];
        }
    }

    /// Classifies and produces `keys` on worker threads; [`Self::check_node`] compares each with a serial
    /// repetition.
    fn produce_in_parallel(&mut self, keys: &[NodeKey]) {
        let producer = self.producer;
        let voxels = self.layout.voxels();
        let results: Vec<_> = keys
            .par_iter()
            .map(|&key| {
                let class = producer.classify(key);
                let mut brick = vec![0; voxels];
                let produced = producer.produce_brick(key, &mut brick);
                (key, class, produced.map(|()| brick))
            })
            .collect();
        for (key, class, brick) in results {
            let class =
                class.unwrap_or_else(|e| self.fail(Some(key), format!("classify failed: {e}")));
            let brick = brick
                .unwrap_or_else(|e| self.fail(Some(key), format!("produce_brick failed: {e}")));
            self.classes.insert(key, class);
            self.bricks.insert(key, brick);
        }
    }

    fn check_node(&mut self, key: NodeKey) {
        self.report.nodes += 1;
        let class = self.class(key);
        let again = self
            .producer
            .classify(key)
            .unwrap_or_else(|e| self.fail(Some(key), format!("classify failed: {e}")));
        if again != class {
            self.fail(
                Some(key),
                format!("classify is not deterministic: {class:?}, then {again:?}"),
            );
        }
        self.ensure_brick(key);
        let again = self.produce(key);
        if let Some(i) = first_difference(self.brick(key), &again) {
            self.fail(
                Some(key),
                format!(
                    "produce_brick is not deterministic: voxel {:?} was {}, then {}",
                    self.voxel_position(i),
                    self.brick(key)[i],
                    again[i]
                ),
            );
        }
        self.check_class(key, class);
        match class.content {
            Content::Empty => self.check_constant(key, 0.0),
            Content::Constant(v) => self.check_constant(key, v),
            Content::Data { min, max } => {
                self.report.data_nodes += 1;
                self.check_bounds(key, min, max);
                self.check_edge_replication(key);
                self.check_faces(key);
                if !class.terminal {
                    self.check_mip(key);
                }
            }
        }
    }

    fn check_class(&mut self, key: NodeKey, class: NodeClass) {
        if key.level == self.tree.finest_level() && !class.terminal {
            self.fail(
                Some(key),
                format!("{class:?} is at the finest level but not terminal"),
            );
        }
        if class.constant_value().is_some() && !class.terminal {
            self.fail(Some(key), format!("{class:?} is constant but not terminal"));
        }
        let dims = level_dims(&self.info, key.level);
        if beyond_dims(key, self.tree.brick_size, dims) && class.content != Content::Empty {
            self.fail(
                Some(key),
                format!(
                    "the node lies beyond the level's real dims {dims:?} but is {:?}, not Empty",
                    class.content
                ),
            );
        }
        match class.content {
            Content::Constant(v) if !(0.0..=1.0).contains(&v) => {
                self.fail(Some(key), format!("constant {v} is not a normalised value"));
            }
            Content::Data { min, max } if !(0.0 <= min && min <= max && max <= 1.0) => {
                self.fail(
                    Some(key),
                    format!("data bounds [{min}, {max}] are not an interval in [0,1]"),
                );
            }
            _ => {}
        }
    }

    /// An `Empty`/`Constant(v)` brick holds `v`, and so does every child inside the real volume: the
    /// node is a leaf for the renderer, which never looks below it (and never sees beyond the dims).
    fn check_constant(&mut self, key: NodeKey, value: f32) {
        self.report.constant_nodes += 1;
        let edge = self.layout.edge();
        let tol = self.options.value_tolerance;
        let border = !self.options.constant_border_exact;
        let brick = self.brick(key);
        for (i, &voxel) in brick.iter().enumerate() {
            let [x, y, z] = self.voxel_position(i);
            let on_border = [x, y, z].iter().any(|&b| b == 0 || b == edge - 1);
            if !(on_border && border) && (dequantize(voxel) - value).abs() > tol {
                self.fail(
                    Some(key),
                    format!(
                        "the node is constant {value} but brick voxel ({x},{y},{z}) is {} \
                         (tolerance {tol})",
                        dequantize(voxel)
                    ),
                );
            }
        }
        if key.level < self.tree.finest_level() {
            let child_dims = level_dims(&self.info, key.level + 1);
            for c in 0..self.tree.tile_nodes() {
                let child = key.child(self.tree.n, c);
                if beyond_dims(child, self.tree.brick_size, child_dims) {
                    continue;
                }
                let content = self.class(child).content;
                let same = NodeClass {
                    content,
                    terminal: true,
                }
                .constant_value()
                .is_some_and(|v| (v - value).abs() <= tol);
                if !same {
                    self.fail(
                        Some(key),
                        format!(
                            "the node is constant {value}, but its child {child} is {content:?}: \
                             a constant node must stand for its whole subtree"
                        ),
                    );
                }
            }
        }
    }

    fn check_bounds(&self, key: NodeKey, min: f32, max: f32) {
        let tol = self.options.value_tolerance;
        for (i, &voxel) in self.brick(key).iter().enumerate() {
            let v = dequantize(voxel);
            if v < min - tol || v > max + tol {
                self.fail(
                    Some(key),
                    format!(
                        "brick voxel {:?} is {v}, outside the node's Data bounds [{min}, {max}] \
                         (tolerance {tol})",
                        self.voxel_position(i)
                    ),
                );
            }
        }
    }

    /// Every brick layer whose level voxel lies outside the real volume replicates the nearest layer
    /// inside it (clamp-to-edge): the volume-edge border, and interior layers of nodes that straddle the
    /// end of the real dims.
    fn check_edge_replication(&self, key: NodeKey) {
        let dims = level_dims(&self.info, key.level);
        let first = key.first_voxel(self.tree.brick_size);
        for axis in 0..3 {
            for layer in 0..self.layout.edge() {
                let g = first[axis] + layer as i64 - 1;
                let inside = clamp_to_edge(g, dims[axis]) as i64;
                if inside != g {
                    let source = (inside - first[axis] + 1) as usize;
                    self.compare_layers(key, axis, layer, key, source, "the clamped edge layer");
                }
            }
        }
    }

    /// A border layer inside the real volume equals the face neighbour's adjacent interior layer.
    fn check_faces(&mut self, key: NodeKey) {
        let m = self.tree.brick_size as i64;
        let dims = level_dims(&self.info, key.level);
        let first = key.first_voxel(self.tree.brick_size);
        for axis in 0..3 {
            for layer in [0, self.layout.edge() - 1] {
                let g = first[axis] + layer as i64 - 1;
                if g < 0 || g >= dims[axis] as i64 {
                    continue;
                }
                let mut coords = key.coords();
                coords[axis] = (g / m) as u32;
                let neighbour = NodeKey::new(key.level, coords[0], coords[1], coords[2]);
                self.ensure_brick(neighbour);
                let source = (g - neighbour.first_voxel(self.tree.brick_size)[axis] + 1) as usize;
                self.compare_layers(key, axis, layer, neighbour, source, "the face neighbour");
                self.report.faces += 1;
            }
        }
    }

    /// Layer `layer` of `key`'s brick across `axis` equals layer `source` of `other`'s brick.
    fn compare_layers(
        &self,
        key: NodeKey,
        axis: usize,
        layer: usize,
        other: NodeKey,
        source: usize,
        what: &str,
    ) {
        let tol = self.options.value_tolerance;
        let edge = self.layout.edge();
        let (own, theirs) = (self.brick(key), self.brick(other));
        for v in 0..edge {
            for u in 0..edge {
                let a = self.layer_index(axis, layer, u, v);
                let b = self.layer_index(axis, source, u, v);
                let (va, vb) = (dequantize(own[a]), dequantize(theirs[b]));
                if (va - vb).abs() > tol {
                    self.fail(
                        Some(key),
                        format!(
                            "brick voxel {:?} is {va}, but {what} {other} has {vb} at brick voxel \
                             {:?} (same level voxel; tolerance {tol})",
                            self.voxel_position(a),
                            self.voxel_position(b)
                        ),
                    );
                }
            }
        }
    }

    /// Compares each interior voxel inside the real volume with the box filter of the finer voxels it
    /// covers (those inside the finer level's real dims, as the reduction rule of [`crate::mip`] says).
    fn check_mip(&mut self, key: NodeKey) {
        self.report.mip_nodes += 1;
        let tree = self.tree;
        let (n, m) = (tree.n as u64, tree.brick_size as u64);
        for c in 0..tree.tile_nodes() {
            self.ensure_brick(key.child(tree.n, c));
        }
        let dims = level_dims(&self.info, key.level);
        let finer_dims = level_dims(&self.info, key.level + 1);
        let first = key.first_voxel(tree.brick_size).map(|f| f as u64);
        let (mut own_sum, mut filtered_sum, mut count) = (0.0f64, 0.0f64, 0usize);
        for i in 0..m.pow(3) {
            let local = [i % m, (i / m) % m, i / (m * m)];
            let p = [0, 1, 2].map(|a| first[a] + local[a]);
            if (0..3).any(|a| p[a] >= dims[a]) {
                continue;
            }
            let filtered = self.box_filter(key.level + 1, p, finer_dims);
            let b = local.map(|l| l as usize + 1);
            let own = dequantize(self.brick(key)[self.layout.index(b[0], b[1], b[2])]);
            if let Some(tol) = self.options.mip_tolerance
                && (own as f64 - filtered).abs() > tol as f64
            {
                self.fail(
                    Some(key),
                    format!(
                        "brick voxel {b:?} (level voxel {p:?}) is {own}, but the box filter of \
                         the {n}³ finer voxels in the children's bricks is {filtered} (tolerance {tol})"
                    ),
                );
            }
            own_sum += own as f64;
            filtered_sum += filtered;
            count += 1;
        }
        if self.options.mip_tolerance.is_none() && count > 0 {
            let (own, filtered) = (own_sum / count as f64, filtered_sum / count as f64);
            let tol = self.options.prefilter_tolerance as f64;
            if (own - filtered).abs() > tol {
                self.fail(
                    Some(key),
                    format!(
                        "the brick's mean over its {count} interior voxels is {own}, but the \
                         children's mean over the same region is {filtered} (prefilter tolerance {tol})"
                    ),
                );
            }
        }
    }

    /// Mean of the finer voxels (at `finer_level`, from the children's bricks) covered by voxel `p` of
    /// the level above, counting only those inside `finer_dims`.
    fn box_filter(&self, finer_level: u32, p: [u64; 3], finer_dims: [u64; 3]) -> f64 {
        let (n, m) = (self.tree.n as u64, self.tree.brick_size as u64);
        let (mut sum, mut count) = (0.0f64, 0usize);
        for j in 0..n.pow(3) {
            let f = [
                p[0] * n + j % n,
                p[1] * n + (j / n) % n,
                p[2] * n + j / (n * n),
            ];
            if (0..3).any(|a| f[a] >= finer_dims[a]) {
                continue;
            }
            let node = f.map(|v| (v / m) as u32);
            let b = f.map(|v| (v % m) as usize + 1);
            let child = NodeKey::new(finer_level, node[0], node[1], node[2]);
            sum += dequantize(self.brick(child)[self.layout.index(b[0], b[1], b[2])]) as f64;
            count += 1;
        }
        sum / count as f64
    }

    /// Brick index of voxel `(u, v)` of the layer at `layer` across `axis`, `u` and `v` running over the
    /// other two axes in x, y, z order.
    fn layer_index(&self, axis: usize, layer: usize, u: usize, v: usize) -> usize {
        match axis {
            0 => self.layout.index(layer, u, v),
            1 => self.layout.index(u, layer, v),
            _ => self.layout.index(u, v, layer),
        }
    }

    fn voxel_position(&self, index: usize) -> [usize; 3] {
        let e = self.layout.edge();
        [index % e, (index / e) % e, index / (e * e)]
    }
}

fn first_difference(a: &[Voxel], b: &[Voxel]) -> Option<usize> {
    a.iter().zip(b).position(|(x, y)| x != y)
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicU32, Ordering};

    use super::*;
    use crate::node::unpack_range;
    use crate::producer::check_request;
    use crate::producer::dense::{DenseData, DenseProducer, DenseVolume};

    /// One way of breaking the contract.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Fault {
        None,
        /// Zeroes the low-x border of data bricks that have a low-x neighbour.
        ZeroedBorder,
        /// Zeroes the low-x border of data bricks at the volume's low-x edge.
        NoEdgeClamp,
        /// Reports `Data` bounds that miss the brick's maximum.
        NarrowBounds,
        FinestNotTerminal,
        /// Writes what fits instead of rejecting a wrong-size buffer.
        IgnoresBufferSize,
        /// Brightens the root's brick (bounds widened so only the mip check sees it).
        BrightRoot,
        /// Changes one voxel on every second call.
        NonDeterministic,
        /// Calls nodes beyond the real volume `Data`.
        BeyondIsData,
        /// Calls a node constant when its own brick is, ignoring its subtree.
        OwnRangeConstancy,
        /// Names every subtree of a level alike.
        SubtreeByLevel,
    }

    #[derive(Debug)]
    struct Broken {
        inner: DenseProducer,
        fault: Fault,
        calls: AtomicU32,
    }

    impl Broken {
        fn new(fault: Fault) -> Self {
            let volume = DenseVolume::from_fn([20, 7, 13], [1.0, 0.5, 2.0], |x, y, z| {
                if x < 9 {
                    0.2
                } else {
                    ((x * 7 + y * 3 + z * 5) % 11) as f32
                }
            })
            .expect("valid volume");
            Self::over(volume, fault)
        }

        fn over(volume: DenseVolume, fault: Fault) -> Self {
            let inner = DenseProducer::new(volume, 2, 4)
                .expect("valid tree")
                .named(format!("{fault:?}"));
            Self {
                inner,
                fault,
                calls: AtomicU32::new(0),
            }
        }

        fn is_data(&self, key: NodeKey) -> bool {
            matches!(
                self.inner.classify(key).map(|c| c.content),
                Ok(Content::Data { .. })
            )
        }
    }

    impl Producer for Broken {
        fn info(&self) -> &VolumeInfo {
            self.inner.info()
        }

        fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
            let mut class = self.inner.classify(key)?;
            let finest = key.level == self.info().tree.finest_level();
            match self.fault {
                Fault::NarrowBounds => {
                    if let Content::Data { min, .. } = class.content {
                        class.content = Content::Data { min, max: min };
                    }
                }
                // Widened so that only the border checks see the zeroed layer.
                Fault::ZeroedBorder | Fault::NoEdgeClamp => {
                    if let Content::Data { max, .. } = class.content {
                        class.content = Content::Data { min: 0.0, max };
                    }
                }
                Fault::FinestNotTerminal if finest => class.terminal = false,
                Fault::BrightRoot if key == NodeKey::ROOT => {
                    class.content = Content::Data { min: 0.0, max: 1.0 }
                }
                Fault::BeyondIsData if class.content == Content::Empty => {
                    class = NodeClass::data(0.0, 0.0, finest)
                }
                Fault::OwnRangeConstancy => {
                    if let Some((lo, hi)) = self.inner.node_range(key).map(unpack_range)
                        && lo == hi
                    {
                        class = NodeClass::constant(dequantize(lo));
                    }
                }
                _ => {}
            }
            Ok(class)
        }

        fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
            let layout = BrickLayout::new(self.info().tree.brick_size);
            if self.fault == Fault::IgnoresBufferSize {
                check_request(self.info(), key, None)?;
                let mut full = vec![0; layout.voxels()];
                self.inner.produce_brick(key, &mut full)?;
                let n = brick.len().min(full.len());
                brick[..n].copy_from_slice(&full[..n]);
                return Ok(());
            }
            self.inner.produce_brick(key, brick)?;
            let e = layout.edge();
            let zero_low_x = |brick: &mut [Voxel]| {
                for z in 0..e {
                    for y in 0..e {
                        brick[layout.index(0, y, z)] = 0;
                    }
                }
            };
            match self.fault {
                Fault::ZeroedBorder if key.x > 0 && self.is_data(key) => zero_low_x(brick),
                Fault::NoEdgeClamp if key.x == 0 && self.is_data(key) => zero_low_x(brick),
                Fault::BrightRoot if key == NodeKey::ROOT => {
                    brick.iter_mut().for_each(|v| *v = v.saturating_add(200));
                }
                Fault::NonDeterministic if self.calls.fetch_add(1, Ordering::Relaxed) % 2 == 1 => {
                    brick[0] ^= 1;
                }
                _ => {}
            }
            Ok(())
        }

        fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
            (self.fault == Fault::SubtreeByLevel && key.level + 1 < self.info().tree.depth)
                .then_some(ContentKey(key.level.into()))
        }
    }

    fn run(fault: Fault) -> ConformanceReport {
        let producer = Broken::new(fault);
        let options = ConformanceOptions {
            mip_tolerance: Some(producer.inner.mip_tolerance()),
            ..ConformanceOptions::default()
        };
        check(&producer, &options)
    }

    #[test]
    #[should_panic(expected = "have subtree key")]
    fn a_subtree_key_shared_by_different_subtrees_is_caught() {
        run(Fault::SubtreeByLevel);
    }

    #[test]
    fn the_unbroken_wrapper_passes() {
        let report = run(Fault::None);
        assert!(report.nodes > 50 && report.data_nodes > 10, "{report:?}");
        assert!(report.faces > 20 && report.mip_nodes > 5, "{report:?}");
    }

    #[test]
    #[should_panic(expected = "but the face neighbour")]
    fn a_wrong_border_is_caught() {
        run(Fault::ZeroedBorder);
    }

    #[test]
    #[should_panic(expected = "but the clamped edge layer")]
    fn a_border_that_does_not_clamp_to_the_edge_is_caught() {
        run(Fault::NoEdgeClamp);
    }

    #[test]
    #[should_panic(expected = "outside the node's Data bounds")]
    fn wrong_bounds_are_caught() {
        run(Fault::NarrowBounds);
    }

    #[test]
    #[should_panic(expected = "is at the finest level but not terminal")]
    fn a_finest_node_that_is_not_terminal_is_caught() {
        run(Fault::FinestNotTerminal);
    }

    #[test]
    #[should_panic(expected = "not BadBuffer")]
    fn accepting_a_wrong_size_buffer_is_caught() {
        run(Fault::IgnoresBufferSize);
    }

    #[test]
    #[should_panic(expected = "but the box filter of the 2³ finer voxels")]
    fn a_level_that_is_not_the_box_filter_of_the_next_is_caught() {
        run(Fault::BrightRoot);
    }

    #[test]
    #[should_panic(expected = "produce_brick is not deterministic")]
    fn non_determinism_is_caught() {
        run(Fault::NonDeterministic);
    }

    #[test]
    #[should_panic(expected = "beyond the level's real dims")]
    fn data_beyond_the_volume_is_caught() {
        run(Fault::BeyondIsData);
    }

    #[test]
    #[should_panic(expected = "a constant node must stand for its whole subtree")]
    fn a_constant_node_hiding_detail_below_it_is_caught() {
        // A voxel checkerboard: every brick above the finest level is uniformly grey.
        let data = (0..16 * 16 * 16u64)
            .map(|i| {
                if (i % 16 + i / 16 % 16 + i / 256) % 2 == 0 {
                    0
                } else {
                    255
                }
            })
            .collect();
        let volume = DenseVolume::new(DenseData::U8(data), [16; 3], [1.0; 3]).expect("valid");
        let producer = Broken::over(volume, Fault::OwnRangeConstancy);
        check(&producer, &ConformanceOptions::default());
    }
}
