//! An intrusive least-recently-used list over pool entries (tiles or slots), plus a free list.
//!
//! Entries touched in frame `f` move to the most-recent end with `last_used = f`, so the list is ordered by
//! `last_used`. Eviction takes the least-recent entry only if it was not used in a protected frame; when
//! even the least-recent entry is protected, everything is, and allocation fails instead of evicting data
//! that a ray is using.

const NIL: u32 = u32::MAX;

#[derive(Debug, Clone)]
pub struct LruAllocator {
    prev: Vec<u32>,
    next: Vec<u32>,
    last_used: Vec<u32>,
    linked: Vec<bool>,
    pinned: Vec<bool>,
    head: u32,
    tail: u32,
    free: Vec<u32>,
}

/// Where an allocated entry came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Allocation {
    Free(u32),
    /// The least recently used entry, which the caller must detach from its owner.
    Evicted(u32),
}

impl Allocation {
    pub fn id(self) -> u32 {
        match self {
            Allocation::Free(id) | Allocation::Evicted(id) => id,
        }
    }
}

impl LruAllocator {
    /// `capacity` entries, `reserved` of them (the first ids) pinned and never handed out.
    pub fn new(capacity: u32, reserved: u32) -> Self {
        let n = capacity as usize;
        let mut pinned = vec![false; n];
        pinned[..reserved as usize]
            .iter_mut()
            .for_each(|p| *p = true);
        Self {
            prev: vec![NIL; n],
            next: vec![NIL; n],
            last_used: vec![0; n],
            linked: vec![false; n],
            pinned,
            head: NIL,
            tail: NIL,
            // Pop from the back: hand out low ids first.
            free: (reserved..capacity).rev().collect(),
        }
    }

    pub fn capacity(&self) -> u32 {
        self.prev.len() as u32
    }

    /// Entries currently allocated (pinned ones included).
    pub fn in_use(&self) -> u32 {
        self.capacity() - self.free.len() as u32
    }

    /// Whether `id` is on the free list (not allocated; reserved ids never are): allocated entries are
    /// linked into the LRU list or pinned.
    pub fn is_free(&self, id: u32) -> bool {
        !self.linked[id as usize] && !self.pinned[id as usize]
    }

    pub fn last_used(&self, id: u32) -> u32 {
        self.last_used[id as usize]
    }

    pub fn is_pinned(&self, id: u32) -> bool {
        self.pinned[id as usize]
    }

    /// Pins an allocated entry: it is never evicted (the root's brick).
    pub fn pin(&mut self, id: u32) {
        self.unlink(id);
        self.pinned[id as usize] = true;
    }

    /// Marks `id` used in `frame`. Ignored for entries not allocated (stale reports) and pinned ones.
    pub fn touch(&mut self, id: u32, frame: u32) {
        let i = id as usize;
        if i >= self.prev.len() || self.pinned[i] || !self.linked[i] {
            return;
        }
        self.last_used[i] = frame;
        if self.tail != id {
            self.unlink(id);
            self.push_back(id);
        }
    }

    /// Allocates an entry: a free one, else the least recently used one whose last use is before
    /// `protected_since`. The new entry counts as used in `frame`.
    pub fn allocate(&mut self, frame: u32, protected_since: u32) -> Option<Allocation> {
        let allocation = if let Some(id) = self.free.pop() {
            Allocation::Free(id)
        } else {
            let victim = self.head;
            if victim == NIL || self.last_used[victim as usize] >= protected_since {
                return None;
            }
            self.unlink(victim);
            Allocation::Evicted(victim)
        };
        let id = allocation.id();
        self.last_used[id as usize] = frame;
        self.push_back(id);
        Some(allocation)
    }

    /// How many allocations in a row could succeed with `protected_since` (free entries, then the least
    /// recently used ones last used before it), counting at most `at_most`.
    pub fn evictable(&self, protected_since: u32, at_most: usize) -> usize {
        let mut count = self.free.len();
        let mut cur = self.head;
        while count < at_most && cur != NIL && self.last_used[cur as usize] < protected_since {
            count += 1;
            cur = self.next[cur as usize];
        }
        count.min(at_most)
    }

    /// Returns an allocated entry to the free list (its owner is gone).
    pub fn release(&mut self, id: u32) {
        debug_assert!(
            !self.pinned[id as usize],
            "pinned entries are never released"
        );
        if self.linked[id as usize] {
            self.unlink(id);
            self.free.push(id);
        }
    }

    fn unlink(&mut self, id: u32) {
        let i = id as usize;
        if !self.linked[i] {
            return;
        }
        let (p, n) = (self.prev[i], self.next[i]);
        if p == NIL {
            self.head = n
        } else {
            self.next[p as usize] = n
        }
        if n == NIL {
            self.tail = p
        } else {
            self.prev[n as usize] = p
        }
        self.prev[i] = NIL;
        self.next[i] = NIL;
        self.linked[i] = false;
    }

    fn push_back(&mut self, id: u32) {
        let i = id as usize;
        self.prev[i] = self.tail;
        self.next[i] = NIL;
        if self.tail == NIL {
            self.head = id
        } else {
            self.next[self.tail as usize] = id
        }
        self.tail = id;
        self.linked[i] = true;
    }

    /// Allocated, unpinned ids from least to most recently used (for tests and diagnostics).
    pub fn order(&self) -> Vec<u32> {
        let mut out = Vec::new();
        let mut cur = self.head;
        while cur != NIL {
            out.push(cur);
            cur = self.next[cur as usize];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evicts_in_least_recently_used_order_and_never_a_protected_entry() {
        let mut lru = LruAllocator::new(4, 1);
        let a: Vec<u32> = (0..3).map(|f| lru.allocate(f, f).unwrap().id()).collect();
        assert_eq!(a, vec![1, 2, 3]);
        // Full: protected since frame 1, only entry 1 (last used in frame 0) may go.
        assert_eq!(lru.allocate(5, 1), Some(Allocation::Evicted(1)));
        assert_eq!(
            lru.allocate(5, 1),
            None,
            "entries 2 and 3 are protected, 1 was just reused"
        );
        assert_eq!(lru.last_used(1), 5);
    }

    #[test]
    fn order_follows_touches() {
        let mut lru = LruAllocator::new(5, 1);
        for f in 0..4 {
            lru.allocate(f, 0).unwrap();
        }
        assert_eq!(lru.order(), vec![1, 2, 3, 4]);
        lru.touch(2, 10);
        lru.touch(1, 11);
        assert_eq!(lru.order(), vec![3, 4, 2, 1]);
        // Protected since frame 10: 3 and 4 (last used 2, 3) are evictable, 2 and 1 are not.
        assert_eq!(lru.evictable(10, usize::MAX), 2);
        assert_eq!(lru.evictable(10, 1), 1);
        assert_eq!(lru.evictable(12, usize::MAX), 4);
        assert_eq!(lru.allocate(12, 10), Some(Allocation::Evicted(3)));
        assert_eq!(lru.allocate(12, 10), Some(Allocation::Evicted(4)));
        assert_eq!(lru.allocate(12, 10), None);
        lru.release(2);
        assert_eq!(lru.allocate(12, 12), Some(Allocation::Free(2)));
        assert_eq!(lru.in_use(), 5);
        lru.touch(0, 99); // pinned: ignored
        assert!(!lru.order().contains(&0));
    }
}
