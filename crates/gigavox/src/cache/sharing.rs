//! Shared pool entries: which nodes use each brick slot or node tile, and which content each holds.
//!
//! One structure serves both pools. A *user* of a brick slot is a node whose word points at it as its
//! brick; a user of a node tile is a node whose word points at it as its children (its *parent*). An
//! entry has one user, or several when the producer names the content with the same key: a slot's
//! [`ContentKey`] ([`crate::producer::Producer::brick_content`]: instances, a fractal's recurring
//! brick), a tile's [`SubtreeKey`] ([`crate::producer::Producer::subtree_content`] and the level of its
//! parents: instances, a fractal's recurring subtree). The LRU order stays per entry (a ray stamping it
//! through any user keeps it), an entry is released only when its last user goes, and evicting an entry
//! detaches every user.
//!
//! Invariants (checked by [`Sharing::check`], which tests call):
//! - node `u` is in `users[e]` exactly when the manager's node word `u` points at entry `e`;
//! - `entry_of[k] == e` exactly when `content[e] == Some(k)`; an entry with no user holds no content;
//! - an entry whose content has no key is used by at most one node;
//! - `references` is the number of (user, entry) pairs.

use std::collections::HashMap;
use std::hash::Hash;

use crate::producer::ContentKey;

/// What a shared node tile holds: the children of nodes of `level` whose subtree key is `content`. Tiles
/// are shared between parents of one level only, so levels stay consistent along every path (and no
/// producer's mistake can make a tile its own descendant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SubtreeKey {
    pub level: u32,
    pub content: ContentKey,
}

/// Users and content of every entry of one pool (see the module docs).
#[derive(Debug, Clone)]
pub struct Sharing<K> {
    users: Vec<Vec<u32>>,
    content: Vec<Option<K>>,
    entry_of: HashMap<K, u32>,
    /// User→entry references: `users` summed over all entries.
    references: u64,
}

/// Brick slots and the nodes using them as their brick.
pub type SlotSharing = Sharing<ContentKey>;
/// Node tiles and the nodes using them as their children.
pub type TileSharing = Sharing<SubtreeKey>;

impl<K: Copy + Eq + Hash + std::fmt::Debug> Sharing<K> {
    pub fn new(entries: u32) -> Self {
        Self {
            users: vec![Vec::new(); entries as usize],
            content: vec![None; entries as usize],
            entry_of: HashMap::new(),
            references: 0,
        }
    }

    /// The resident entry holding `key`'s content.
    pub fn lookup(&self, key: K) -> Option<u32> {
        self.entry_of.get(&key).copied()
    }

    /// Makes `entry` (freshly filled, no user yet) hold content `key` (if the producer named it).
    pub fn bind(&mut self, entry: u32, key: Option<K>) {
        debug_assert!(self.users[entry as usize].is_empty());
        debug_assert!(key.is_none_or(|k| !self.entry_of.contains_key(&k)));
        self.content[entry as usize] = key;
        if let Some(k) = key {
            self.entry_of.insert(k, entry);
        }
    }

    /// Records that `node` now points at `entry`.
    pub fn attach(&mut self, entry: u32, node: u32) {
        debug_assert!(!self.users[entry as usize].contains(&node));
        self.users[entry as usize].push(node);
        self.references += 1;
    }

    /// Records that `node` no longer points at `entry`; true when that was the entry's last user (the
    /// caller releases the entry, whose content is forgotten here).
    pub fn detach(&mut self, entry: u32, node: u32) -> bool {
        let users = &mut self.users[entry as usize];
        if let Some(i) = users.iter().position(|&u| u == node) {
            users.swap_remove(i);
            self.references -= 1;
        }
        if users.is_empty() {
            self.forget(entry);
            true
        } else {
            false
        }
    }

    /// Empties `entry` (it is being evicted or reused): returns every node that pointed at it.
    pub fn take_users(&mut self, entry: u32) -> Vec<u32> {
        let users = std::mem::take(&mut self.users[entry as usize]);
        self.references -= users.len() as u64;
        self.forget(entry);
        users
    }

    fn forget(&mut self, entry: u32) {
        if let Some(k) = self.content[entry as usize].take() {
            self.entry_of.remove(&k);
        }
    }

    pub fn users(&self, entry: u32) -> &[u32] {
        &self.users[entry as usize]
    }

    /// Whether any node points at `entry`.
    pub fn is_used(&self, entry: u32) -> bool {
        !self.users[entry as usize].is_empty()
    }

    /// User→entry references now (counts a shared entry once per user).
    pub fn references(&self) -> u64 {
        self.references
    }

    /// Entries several nodes use now.
    pub fn shared_entries(&self) -> usize {
        self.users.iter().filter(|u| u.len() > 1).count()
    }

    /// Panics if an invariant of the module docs does not hold. `pointers` lists every (node, entry)
    /// pair that the manager's live node words hold.
    pub fn check(&self, pointers: impl IntoIterator<Item = (u32, u32)>) {
        let mut total = 0;
        for (e, users) in self.users.iter().enumerate() {
            total += users.len() as u64;
            if users.is_empty() {
                assert!(
                    self.content[e].is_none(),
                    "entry {e} unused but holds content {:?}",
                    self.content[e]
                );
            }
            if self.content[e].is_none() {
                assert!(users.len() <= 1, "unkeyed entry {e} shared by {users:?}");
            }
            let mut sorted = users.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), users.len(), "entry {e} lists a user twice");
        }
        assert_eq!(total, self.references, "reference count");
        for (k, &e) in &self.entry_of {
            assert_eq!(self.content[e as usize], Some(*k), "entry {e} of {k:?}");
        }
        // Every pointer is listed, and there are as many pointers as listed users: a bijection.
        let mut pointers_seen = 0u64;
        for (node, entry) in pointers {
            pointers_seen += 1;
            assert!(
                self.users[entry as usize].contains(&node),
                "node {node} points at entry {entry}, whose users are {:?}",
                self.users[entry as usize]
            );
        }
        assert_eq!(
            pointers_seen, self.references,
            "listed users that no live node word points at"
        );
    }
}
