//! GPU stream compaction against a CPU reference, on sizes around the chunk, the block size and their
//! products (one, two and three scan levels), empty and full selections.

mod common;

use gigavox_gpu::compact::{Predicate, compact_values};
use gigavox_gpu::shaders::{REQUEST_FLAG_BITS, SCAN_CHUNK, SCAN_WORKGROUP_SIZE};

/// xorshift: deterministic pseudo-random words without a dependency.
fn random_words(len: usize, seed: u64, modulo: u32) -> Vec<u32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..len)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % modulo as u64) as u32
        })
        .collect()
}

#[test]
fn compaction_matches_a_cpu_prefix_sum() {
    let Some(gpu) = common::gpu() else { return };
    let b = SCAN_WORKGROUP_SIZE as usize;
    let c = SCAN_CHUNK as usize;
    let sizes = [
        0,
        1,
        2,
        c - 1,
        c,
        c + 1,
        255,
        256,
        257,
        1000,
        b * b - 1,
        b * b,
        b * b + 3,
        c * b - 1,
        c * b,
        c * b + 1,
        70_001,
        c * b * b + 5,
    ];
    for (i, &len) in sizes.iter().enumerate() {
        // Timestamps: frames 0..4, select frame 3.
        let stamps = random_words(len, i as u64 + 1, 5);
        let (list, after) = compact_values(gpu, &stamps, Predicate::EqualsKey, 3).unwrap();
        let expected: Vec<u32> = (0..len as u32)
            .filter(|&j| stamps[j as usize] == 3)
            .collect();
        assert_eq!(list, expected, "stamps, len {len}");
        assert_eq!(after, stamps, "EqualsKey leaves its source alone");

        // Request flags in 0..4 (two bits): entries pack index and flags, and the source is cleared.
        let flags = random_words(len, i as u64 + 100, 4);
        let (list, after) = compact_values(gpu, &flags, Predicate::TakeNonZero, 0).unwrap();
        let expected: Vec<u32> = (0..len as u32)
            .filter(|&j| flags[j as usize] != 0)
            .map(|j| (j << REQUEST_FLAG_BITS) | flags[j as usize])
            .collect();
        assert_eq!(list, expected, "flags, len {len}");
        assert!(after.iter().all(|&f| f == 0), "flags taken, len {len}");

        // Sparse requests (about 1 in 97 non-zero), as the ray caster leaves them: most chunks select
        // nothing and skip their elements in the scatter.
        let sparse: Vec<u32> = random_words(len, i as u64 + 200, 97)
            .into_iter()
            .map(|w| if w < 2 { w + 1 } else { 0 })
            .collect();
        let (list, after) = compact_values(gpu, &sparse, Predicate::TakeNonZero, 0).unwrap();
        let expected: Vec<u32> = (0..len as u32)
            .filter(|&j| sparse[j as usize] != 0)
            .map(|j| (j << REQUEST_FLAG_BITS) | sparse[j as usize])
            .collect();
        assert_eq!(list, expected, "sparse flags, len {len}");
        assert!(
            after.iter().all(|&f| f == 0),
            "sparse flags taken, len {len}"
        );
    }
}

#[test]
fn compaction_of_empty_and_full_selections() {
    let Some(gpu) = common::gpu() else { return };
    for len in [1usize, 300, 66_000] {
        let none = vec![0u32; len];
        assert!(
            compact_values(gpu, &none, Predicate::TakeNonZero, 0)
                .unwrap()
                .0
                .is_empty()
        );
        assert!(
            compact_values(gpu, &none, Predicate::EqualsKey, 7)
                .unwrap()
                .0
                .is_empty()
        );
        let all = vec![7u32; len];
        let (list, _) = compact_values(gpu, &all, Predicate::EqualsKey, 7).unwrap();
        assert_eq!(list, (0..len as u32).collect::<Vec<_>>());
        let (list, _) = compact_values(gpu, &all, Predicate::TakeNonZero, 0).unwrap();
        assert_eq!(list.len(), len);
    }
}
