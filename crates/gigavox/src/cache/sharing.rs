//! Shared brick slots: which nodes use each slot, and which content each slot holds.
//!
//! A brick slot is used by one node, or by several when the producer names their bricks' content with
//! the same [`ContentKey`] (instances, a fractal's recurring brick). The LRU order stays per slot (a ray
//! stamping any user keeps the slot), a slot is released only when its last user goes, and evicting a
//! slot detaches every user.
//!
//! Invariants (checked by [`SlotSharing::check`] in tests):
//! - node `u` is in `users[s]` exactly when the manager's node word `u` points at slot `s`;
//! - `slot_of[k] == s` exactly when `content[s] == Some(k)`; a slot with no user holds no content;
//! - a slot whose content has no key is used by at most one node.

use std::collections::HashMap;

use crate::producer::ContentKey;

#[derive(Debug, Clone)]
pub struct SlotSharing {
    users: Vec<Vec<u32>>,
    content: Vec<Option<ContentKey>>,
    slot_of: HashMap<ContentKey, u32>,
    /// Node→slot references: `users` summed over all slots.
    references: u64,
}

impl SlotSharing {
    pub fn new(slots: u32) -> Self {
        Self {
            users: vec![Vec::new(); slots as usize],
            content: vec![None; slots as usize],
            slot_of: HashMap::new(),
            references: 0,
        }
    }

    /// The resident slot holding `key`'s content.
    pub fn lookup(&self, key: ContentKey) -> Option<u32> {
        self.slot_of.get(&key).copied()
    }

    /// Makes `slot` (freshly filled, no user yet) hold content `key` (if the producer named it).
    pub fn bind(&mut self, slot: u32, key: Option<ContentKey>) {
        debug_assert!(self.users[slot as usize].is_empty());
        self.content[slot as usize] = key;
        if let Some(k) = key {
            self.slot_of.insert(k, slot);
        }
    }

    /// Records that `node` now points at `slot`.
    pub fn attach(&mut self, slot: u32, node: u32) {
        debug_assert!(!self.users[slot as usize].contains(&node));
        self.users[slot as usize].push(node);
        self.references += 1;
    }

    /// Records that `node` no longer points at `slot`; true when that was the slot's last user (the
    /// caller releases the slot, whose content is forgotten here).
    pub fn detach(&mut self, slot: u32, node: u32) -> bool {
        let users = &mut self.users[slot as usize];
        if let Some(i) = users.iter().position(|&u| u == node) {
            users.swap_remove(i);
            self.references -= 1;
        }
        if users.is_empty() {
            self.forget(slot);
            true
        } else {
            false
        }
    }

    /// Empties `slot` (it is being evicted or reused): returns every node that pointed at it.
    pub fn take_users(&mut self, slot: u32) -> Vec<u32> {
        let users = std::mem::take(&mut self.users[slot as usize]);
        self.references -= users.len() as u64;
        self.forget(slot);
        users
    }

    fn forget(&mut self, slot: u32) {
        if let Some(k) = self.content[slot as usize].take() {
            self.slot_of.remove(&k);
        }
    }

    pub fn users(&self, slot: u32) -> &[u32] {
        &self.users[slot as usize]
    }

    /// Node→slot references now (counts a shared slot once per user).
    pub fn references(&self) -> u64 {
        self.references
    }

    /// Slots whose content several nodes use now.
    pub fn shared_slots(&self) -> usize {
        self.users.iter().filter(|u| u.len() > 1).count()
    }

    /// Panics if an invariant of the module docs does not hold.
    #[cfg(test)]
    pub fn check(&self, points_at: impl Fn(u32) -> Option<u32>) {
        let mut total = 0;
        for (s, users) in self.users.iter().enumerate() {
            total += users.len() as u64;
            for &u in users {
                assert_eq!(points_at(u), Some(s as u32), "node {u} listed on slot {s}");
            }
            if users.is_empty() {
                assert!(
                    self.content[s].is_none(),
                    "slot {s} unused but holds content"
                );
            }
            if self.content[s].is_none() {
                assert!(users.len() <= 1, "unkeyed slot {s} shared by {users:?}");
            }
        }
        assert_eq!(total, self.references);
        for (k, &s) in &self.slot_of {
            assert_eq!(self.content[s as usize], Some(*k));
        }
    }
}
