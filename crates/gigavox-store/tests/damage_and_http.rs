//! A damaged store fails per brick with an error naming the chunk (never a panic), and a store served
//! over HTTP (a tiny range-capable server in this test) gives the same bricks as the local one.

mod common;

use std::path::{Path, PathBuf};

use gigavox::mip::DType;
use gigavox::producer::{ProduceError, Producer};
use gigavox::tree::NodeKey;
use gigavox_store::StoreProducer;

fn make_store(dir: &Path) -> PathBuf {
    common::converted_store(dir, [40, 24, 20], DType::U16, 8, 2)
}

fn all_bricks(p: &StoreProducer) -> Vec<Result<Vec<u16>, String>> {
    let m = p.info().tree.brick_size as usize;
    let mut out = Vec::new();
    for l in 0..p.info().tree.depth {
        let k = 1u32 << l;
        for z in 0..k {
            for y in 0..k {
                for x in 0..k {
                    let mut b = vec![0u16; (m + 2).pow(3)];
                    let key = NodeKey::new(l, x, y, z);
                    out.push(
                        p.produce_brick(key, &mut b)
                            .map(|_| b)
                            .map_err(|e| e.to_string()),
                    );
                }
            }
        }
    }
    out
}

#[test]
fn missing_and_corrupt_chunks_are_errors_for_their_bricks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = make_store(dir.path());
    // Level 0's shard (0,0,0) holds node (0,0,0) of the finest tree level.
    let shard = store.join("0/c/0/0/0");
    assert!(shard.is_file());
    let finest = StoreProducer::open(&store.display().to_string())
        .expect("open")
        .info()
        .tree
        .finest_level();
    let key = NodeKey::new(finest, 0, 0, 0);
    let far = NodeKey::new(finest, 4, 2, 2); // another shard

    let bytes = std::fs::read(&shard).expect("read shard");
    std::fs::remove_file(&shard).expect("remove");
    let p = StoreProducer::open(&store.display().to_string()).expect("open");
    let mut b = vec![0u16; 1000];
    match p.produce_brick(key, &mut b) {
        Err(ProduceError::Corrupt { key: k, reason }) => {
            assert_eq!(k, key);
            assert!(
                reason.contains("0/c/0/0/0") && reason.contains("missing"),
                "{reason}"
            );
        }
        other => panic!("expected a missing-chunk error, got {other:?}"),
    }
    assert!(p.produce_brick(far, &mut b).is_ok());

    let mut garbage = bytes.clone();
    for v in garbage.iter_mut() {
        *v ^= 0x5A;
    }
    std::fs::write(&shard, &garbage).expect("write");
    let p = StoreProducer::open(&store.display().to_string()).expect("open");
    match p.produce_brick(key, &mut b) {
        Err(ProduceError::Corrupt { key: k, .. }) | Err(ProduceError::Io { key: k, .. }) => {
            assert_eq!(k, key)
        }
        other => panic!("expected a corrupt-chunk error, got {other:?}"),
    }
    std::fs::write(&shard, &bytes[..bytes.len() / 3]).expect("truncate");
    let p = StoreProducer::open(&store.display().to_string()).expect("open");
    assert!(p.produce_brick(key, &mut b).is_err());
    // Every brick either succeeds or errors; none panics.
    let results = all_bricks(&p);
    assert!(results.iter().any(|r| r.is_ok()) && results.iter().any(|r| r.is_err()));
}

#[test]
fn http_store_matches_local_store() {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = make_store(dir.path());
    let local = StoreProducer::open(&store.display().to_string()).expect("open local");
    let server = common::http::serve(dir.path().to_owned());
    let remote = StoreProducer::open(&format!("{}/v.zarr", server.url)).expect("open over http");
    assert_eq!(local.info(), remote.info());
    let (a, b) = (all_bricks(&local), all_bricks(&remote));
    assert!(a.iter().all(|r| r.is_ok()));
    assert_eq!(a, b);
    let f = local.info().tree.finest_level();
    assert_eq!(
        local.classify(NodeKey::new(f, 1, 1, 1)).ok(),
        remote.classify(NodeKey::new(f, 1, 1, 1)).ok()
    );
    // Nothing at that path: one clear error.
    let err =
        StoreProducer::open(&format!("{}/nothing.zarr", server.url)).expect_err("no store there");
    assert!(err.to_string().contains("zarr.json"), "{err}");
}
