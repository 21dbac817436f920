//! The node word: the one encoding of a tree node that the CPU and GPU backends share bit for bit.
//!
//! Layout version [`NODE_LAYOUT_VERSION`]. The node pool is an array of *node tiles*; a tile holds the N³
//! children of one node in x-fastest order (see [`crate::tree::child_index`]), so the node at pool index
//! `tile·N³ + c` is child `c` of the node that points to `tile`. Tile 0 is the root tile: its node 0 is the
//! root, its other nodes are unused. A node is two little-endian `u32` words (8 bytes, `#[repr(C)]`):
//!
//! ```text
//!  word 0                                            word 1
//!  31  30  29                                   0    31                                              0
//! ┌───┬───┬──────────────────────────────────────┐  ┌─────────────────────────────────────────────────┐
//! │ C │ T │ child tile index (30 bits)           │  │ C=0: brick slot  z:10 │ y:10 │ x:10  (bits 29..0)│
//! └───┴───┴──────────────────────────────────────┘  │      or NO_BRICK (0xFFFF_FFFF): brick not resident│
//!   │   │   0 = children not resident              │ C=1: the constant value, f32 bits (normalised)    │
//!   │   └ T terminal: no children in the full tree └─────────────────────────────────────────────────┘
//!   └──── C constant: the node's region (border included) holds one value; it has no brick and is a leaf
//! ```
//!
//! Invariants: a constant node is terminal and has child index 0; tile index 0 never appears as a child
//! pointer (it is the root tile); a slot coordinate is `< 1024` per axis.
//!
//! Beside the node pool lies the *node range* array (one `u32` per node, same index): the minimum and
//! maximum normalised value of the node's `Data` bounds as two `u16` unorm values, `min | max<<16`. The
//! producers' bounds cover the node's whole subtree (its brick, border included, and every finer brick
//! under it), so rays that skip a data node the transfer function makes transparent, without touching
//! its brick, skip every level below it too.

use bytemuck::{Pod, Zeroable};

/// Bumped whenever the meaning of any bit below changes; the GPU backend checks its WGSL against it.
pub const NODE_LAYOUT_VERSION: u32 = 1;

pub const CHILD_MASK: u32 = (1 << 30) - 1;
pub const TERMINAL_BIT: u32 = 1 << 30;
pub const CONSTANT_BIT: u32 = 1 << 31;
/// Word 1 of a non-constant node whose brick is not in the brick pool.
pub const NO_BRICK: u32 = u32::MAX;
/// Largest child-tile index a node can point to.
pub const MAX_TILE_INDEX: u32 = CHILD_MASK;
/// Slot coordinates are 10 bits per axis.
pub const MAX_SLOT_COORD: u32 = (1 << 10) - 1;

/// Position of a brick slot in the brick pool's 3D grid of slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SlotCoord {
    pub x: u32,
    pub y: u32,
    pub z: u32,
}

impl SlotCoord {
    pub fn pack(self) -> u32 {
        debug_assert!(
            self.x <= MAX_SLOT_COORD && self.y <= MAX_SLOT_COORD && self.z <= MAX_SLOT_COORD
        );
        self.x | (self.y << 10) | (self.z << 20)
    }

    pub fn unpack(bits: u32) -> Self {
        Self {
            x: bits & MAX_SLOT_COORD,
            y: (bits >> 10) & MAX_SLOT_COORD,
            z: (bits >> 20) & MAX_SLOT_COORD,
        }
    }
}

/// One node of the node pool, exactly as stored on both backends.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct Node {
    pub word0: u32,
    pub word1: u32,
}

/// A node decoded into what it means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeKind {
    /// Homogeneous region with this normalised value (0 is empty space); always a leaf.
    Constant(f32),
    /// Region with data: its brick slot if resident, and its child tile if resident.
    Data {
        brick: Option<SlotCoord>,
        children: Option<u32>,
        terminal: bool,
    },
}

impl Node {
    /// A constant (homogeneous) leaf. `value` is normalised to `[0,1]`.
    pub fn constant(value: f32) -> Self {
        Self {
            word0: CONSTANT_BIT | TERMINAL_BIT,
            word1: value.to_bits(),
        }
    }

    /// A data node with neither brick nor children resident yet.
    pub fn data(terminal: bool) -> Self {
        Self {
            word0: if terminal { TERMINAL_BIT } else { 0 },
            word1: NO_BRICK,
        }
    }

    pub fn is_constant(self) -> bool {
        self.word0 & CONSTANT_BIT != 0
    }

    pub fn is_terminal(self) -> bool {
        self.word0 & TERMINAL_BIT != 0
    }

    /// The child tile index; 0 means "not resident".
    pub fn child_tile(self) -> u32 {
        self.word0 & CHILD_MASK
    }

    /// The constant value; meaningful only for constant nodes.
    pub fn constant_value(self) -> f32 {
        f32::from_bits(self.word1)
    }

    pub fn has_brick(self) -> bool {
        !self.is_constant() && self.word1 != NO_BRICK
    }

    pub fn brick(self) -> Option<SlotCoord> {
        self.has_brick().then(|| SlotCoord::unpack(self.word1))
    }

    pub fn with_children(self, tile: u32) -> Self {
        debug_assert!(!self.is_constant() && tile <= MAX_TILE_INDEX);
        Self {
            word0: (self.word0 & !CHILD_MASK) | tile,
            ..self
        }
    }

    pub fn without_children(self) -> Self {
        Self {
            word0: self.word0 & !CHILD_MASK,
            ..self
        }
    }

    pub fn with_brick(self, slot: SlotCoord) -> Self {
        debug_assert!(!self.is_constant());
        Self {
            word1: slot.pack(),
            ..self
        }
    }

    pub fn without_brick(self) -> Self {
        debug_assert!(!self.is_constant());
        Self {
            word1: NO_BRICK,
            ..self
        }
    }

    pub fn kind(self) -> NodeKind {
        if self.is_constant() {
            NodeKind::Constant(self.constant_value())
        } else {
            let tile = self.child_tile();
            NodeKind::Data {
                brick: self.brick(),
                children: (tile != 0).then_some(tile),
                terminal: self.is_terminal(),
            }
        }
    }
}

/// Packs a node's normalised value range (unorm16 each) into its node-range word.
pub fn pack_range(min: u16, max: u16) -> u32 {
    min as u32 | ((max as u32) << 16)
}

pub fn unpack_range(bits: u32) -> (u16, u16) {
    ((bits & 0xFFFF) as u16, (bits >> 16) as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_flag_combination_and_extreme_values_round_trip() {
        for terminal in [false, true] {
            for tile in [0, 1, 2, 12345, MAX_TILE_INDEX - 1, MAX_TILE_INDEX] {
                for slot in [
                    SlotCoord { x: 0, y: 0, z: 0 },
                    SlotCoord {
                        x: MAX_SLOT_COORD,
                        y: 0,
                        z: 0,
                    },
                    SlotCoord {
                        x: 0,
                        y: MAX_SLOT_COORD,
                        z: 0,
                    },
                    SlotCoord {
                        x: 0,
                        y: 0,
                        z: MAX_SLOT_COORD,
                    },
                    SlotCoord {
                        x: MAX_SLOT_COORD,
                        y: MAX_SLOT_COORD,
                        z: MAX_SLOT_COORD,
                    },
                    SlotCoord {
                        x: 513,
                        y: 7,
                        z: 1000,
                    },
                ] {
                    let n = Node::data(terminal).with_children(tile).with_brick(slot);
                    assert!(!n.is_constant());
                    assert_eq!(n.is_terminal(), terminal);
                    assert_eq!(n.child_tile(), tile);
                    assert_eq!(n.brick(), Some(slot));
                    assert_eq!(
                        n.kind(),
                        NodeKind::Data {
                            brick: Some(slot),
                            children: (tile != 0).then_some(tile),
                            terminal
                        }
                    );
                    // Clearing one field leaves the others intact.
                    let n2 = n.without_brick();
                    assert_eq!(n2.brick(), None);
                    assert_eq!(n2.child_tile(), tile);
                    assert_eq!(n2.is_terminal(), terminal);
                    let n3 = n.without_children();
                    assert_eq!(n3.child_tile(), 0);
                    assert_eq!(n3.brick(), Some(slot));
                    assert_eq!(n3.is_terminal(), terminal);
                }
            }
        }
        for v in [0.0f32, 1.0, 0.5, 1e-7, 0.999_999] {
            let c = Node::constant(v);
            assert!(c.is_constant() && c.is_terminal());
            assert_eq!(c.child_tile(), 0);
            assert_eq!(c.brick(), None);
            assert_eq!(c.kind(), NodeKind::Constant(v));
        }
        let fresh = Node::data(false);
        assert_eq!(
            fresh.kind(),
            NodeKind::Data {
                brick: None,
                children: None,
                terminal: false
            }
        );
    }

    #[test]
    fn bits_are_where_the_diagram_says() {
        let n = Node::data(true)
            .with_children(5)
            .with_brick(SlotCoord { x: 1, y: 2, z: 3 });
        assert_eq!(n.word0, (1 << 30) | 5);
        assert_eq!(n.word1, 1 | (2 << 10) | (3 << 20));
        assert_eq!(Node::constant(1.0).word0, 0xC000_0000);
        assert_eq!(Node::constant(1.0).word1, 1.0f32.to_bits());
        assert_eq!(std::mem::size_of::<Node>(), 8);
        assert_eq!(
            bytemuck::bytes_of(&n)[0..4],
            ((1u32 << 30) | 5).to_le_bytes()
        );
    }

    #[test]
    fn ranges_round_trip() {
        for (a, b) in [
            (0u16, 0u16),
            (0, u16::MAX),
            (u16::MAX, u16::MAX),
            (123, 45678),
        ] {
            assert_eq!(unpack_range(pack_range(a, b)), (a, b));
        }
    }
}
