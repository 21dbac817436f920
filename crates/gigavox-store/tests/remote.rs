//! The fetch-driven reader (the web viewer's) against the zarrs one: same classes, bit-identical bricks,
//! reads only of what a brick needs, data that arrives later, and reads that fail and are tried again.

mod common;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use gigavox::mip::DType;
use gigavox::producer::{ProduceError, Producer};
use gigavox::tree::NodeKey;
use gigavox_store::StoreProducer;
use gigavox_store::remote::{ByteRange, Fetch, FetchDone, RemoteOptions, RemoteStore};

/// How the folder source answers.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Answer {
    /// At once, inside `fetch`.
    AtOnce,
    /// When the test calls `deliver`.
    Queued,
}

/// Reads a store's files with byte ranges, as `fetch` over HTTP would, logging each read; every
/// `fail_every`-th read fails.
struct Folder {
    root: PathBuf,
    answer: Answer,
    fail_every: Option<usize>,
    log: Mutex<Vec<(String, ByteRange)>>,
    queue: Mutex<VecDeque<(String, ByteRange, FetchDone)>>,
}

impl std::fmt::Debug for Folder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Folder")
            .field("root", &self.root)
            .finish_non_exhaustive()
    }
}

impl Folder {
    fn new(root: &Path, answer: Answer, fail_every: Option<usize>) -> Arc<Self> {
        Arc::new(Self {
            root: root.to_owned(),
            answer,
            fail_every,
            log: Mutex::default(),
            queue: Mutex::default(),
        })
    }

    fn read(&self, key: &str, range: ByteRange, nth: usize) -> Result<Option<Vec<u8>>, String> {
        if self.fail_every.is_some_and(|k| nth % k == k - 1) {
            return Err("connection reset".into());
        }
        let Ok(bytes) = std::fs::read(self.root.join(key)) else {
            return Ok(None);
        };
        let len = bytes.len() as u64;
        let (a, b) = match range {
            ByteRange::All => (0, len),
            ByteRange::Span { offset, len: n } => (offset, offset + n),
            ByteRange::Suffix(n) => (len - n.min(len), len),
        };
        assert!(b <= len, "{key}: range {range:?} beyond its {len} bytes");
        Ok(Some(bytes[a as usize..b as usize].to_vec()))
    }

    /// Answers every queued read (also those that answering starts).
    fn deliver(&self) -> usize {
        let mut answered = 0;
        loop {
            let next = self.queue.lock().unwrap().pop_front();
            let Some((key, range, done)) = next else {
                return answered;
            };
            let nth = answered + 1_000_000;
            done(self.read(&key, range, nth));
            answered += 1;
        }
    }

    fn reads(&self) -> Vec<(String, ByteRange)> {
        self.log.lock().unwrap().clone()
    }
}

impl Fetch for Folder {
    fn fetch(&self, key: &str, range: ByteRange, done: FetchDone) {
        let nth = {
            let mut log = self.log.lock().unwrap();
            log.push((key.to_owned(), range));
            log.len() - 1
        };
        match self.answer {
            Answer::AtOnce => done(self.read(key, range, nth)),
            Answer::Queued => self
                .queue
                .lock()
                .unwrap()
                .push_back((key.to_owned(), range, done)),
        }
    }
}

fn open(store: &Path, folder: Arc<Folder>, options: RemoteOptions) -> RemoteStore {
    let fetch: Arc<dyn Fetch> = folder;
    pollster::block_on(RemoteStore::open(
        &store.display().to_string(),
        fetch,
        options,
    ))
    .expect("the store opens")
}

fn every_key(p: &dyn Producer) -> Vec<NodeKey> {
    let tree = p.info().tree;
    let mut keys = Vec::new();
    for l in 0..tree.depth {
        let k = tree.nodes_per_axis(l) as u32;
        for z in 0..k {
            for y in 0..k {
                for x in 0..k {
                    keys.push(NodeKey::new(l, x, y, z));
                }
            }
        }
    }
    keys
}

fn brick_len(p: &dyn Producer) -> usize {
    (p.info().tree.brick_size as usize + 2).pow(3)
}

#[test]
fn every_class_and_brick_equals_the_zarrs_readers() {
    for (dims, dtype, brick, n) in [
        ([40, 24, 20], DType::U16, 8, 2),
        ([30, 17, 25], DType::I16, 4, 3),
        ([21, 19, 9], DType::F32, 4, 2),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let store = common::converted_store(dir.path(), dims, dtype, brick, n);
        let zarrs = StoreProducer::open(store.to_str().unwrap()).unwrap();
        let folder = Folder::new(&store, Answer::AtOnce, None);
        let remote = open(&store, folder, RemoteOptions::default());
        assert_eq!(remote.info(), zarrs.info(), "{dtype}");
        assert_eq!(remote.data_range(), zarrs.data_range().unwrap());
        let (mut a, mut b) = (vec![0; brick_len(&zarrs)], vec![1; brick_len(&zarrs)]);
        let mut data = 0;
        for key in every_key(&zarrs) {
            assert_eq!(
                remote.classify(key).ok(),
                zarrs.classify(key).ok(),
                "{dtype} {key}"
            );
            zarrs.produce_brick(key, &mut a).unwrap();
            // Reads answered at once: no brick ever waits.
            remote.produce_brick(key, &mut b).unwrap();
            assert_eq!(a, b, "{dtype} {key}: bit-identical bricks");
            data += usize::from(a.iter().any(|&v| v != a[0]));
        }
        assert!(data > 4, "{dtype}: the volume has varied bricks ({data})");
    }
}

#[test]
fn a_brick_reads_only_its_chunks_and_arrives_later() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::converted_store(dir.path(), [40, 24, 20], DType::U16, 8, 2);
    let zarrs = StoreProducer::open(store.to_str().unwrap()).unwrap();
    let folder = Folder::new(&store, Answer::Queued, None);
    // Opening waits for its reads: answer them as they come.
    let opening = {
        let folder = folder.clone();
        std::thread::spawn(move || {
            for _ in 0..2000 {
                folder.deliver();
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        })
    };
    let remote = open(&store, folder.clone(), RemoteOptions::default());
    opening.join().unwrap();
    let opened = folder.reads().len();
    let finest = zarrs.info().tree.finest_level();
    let key = NodeKey::new(finest, 2, 1, 1);
    let mut brick = vec![0; brick_len(&zarrs)];
    match remote.produce_brick(key, &mut brick) {
        Err(ProduceError::Later { key: k, .. }) => assert_eq!(k, key),
        other => panic!("a brick whose chunks are not at hand waits: {other:?}"),
    }
    // The brick (8³ voxels plus a border) overlaps 3 chunks per axis when interior: 27 chunks in
    // shards of 2³ chunks, spread over at most 8 shards; first their indices are read.
    let first: Vec<_> = folder.reads()[opened..].to_vec();
    assert!(
        first.iter().all(|(_, r)| matches!(r, ByteRange::Suffix(_))),
        "{first:?}"
    );
    assert!(
        (1..=8).contains(&first.len()),
        "{} index reads",
        first.len()
    );
    // Each index that arrives starts the chunk reads waiting on it.
    folder.deliver();
    let all: Vec<_> = folder.reads()[opened..].to_vec();
    let chunks = all
        .iter()
        .filter(|(_, r)| matches!(r, ByteRange::Span { .. }))
        .count();
    assert_eq!(chunks, 27, "one read per chunk the brick overlaps");
    remote.produce_brick(key, &mut brick).unwrap();
    let mut expected = vec![0; brick_len(&zarrs)];
    zarrs.produce_brick(key, &mut expected).unwrap();
    assert_eq!(brick, expected, "bit-identical once arrived");
    // Asking again reads nothing: the chunks and indices are cached.
    let before = folder.reads().len();
    remote.produce_brick(key, &mut brick).unwrap();
    assert_eq!(folder.reads().len(), before);
    let stats = remote.fetch_stats();
    assert!(
        stats.chunks >= 27,
        "the brick's chunks (and the root's) were decoded"
    );
    assert!(stats.bytes > 0 && stats.failures == 0);
}

#[test]
fn reads_that_fail_are_tried_again_and_a_lasting_failure_gives_the_brick_up() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::converted_store(dir.path(), [40, 24, 20], DType::U16, 8, 2);
    let zarrs = StoreProducer::open(store.to_str().unwrap()).unwrap();
    // Every third read fails, opening's too.
    let folder = Folder::new(&store, Answer::AtOnce, Some(3));
    let remote = open(&store, folder.clone(), RemoteOptions::default());
    let (mut a, mut b) = (vec![0; brick_len(&zarrs)], vec![0; brick_len(&zarrs)]);
    for key in every_key(&zarrs) {
        zarrs.produce_brick(key, &mut a).unwrap();
        let mut tries = 0;
        loop {
            match remote.produce_brick(key, &mut b) {
                Ok(()) => break,
                Err(e) if e.is_later() => tries += 1,
                Err(e) => panic!("{key}: {e}"),
            }
            assert!(tries < 20, "{key} never arrives");
        }
        assert_eq!(a, b, "{key}");
    }
    assert!(remote.fetch_stats().failures > 10, "reads did fail");

    // A shard that never answers: its bricks are given up after the tries, with a reason.
    let broken = store.join("0/c/0/0/0");
    std::fs::rename(&broken, store.join("moved")).unwrap();
    let folder = Folder::new(&store, Answer::AtOnce, None);
    let remote = open(&store, folder, RemoteOptions::default());
    let key = NodeKey::new(zarrs.info().tree.finest_level(), 0, 0, 0);
    match remote.produce_brick(key, &mut b) {
        Err(ProduceError::Corrupt { reason, .. }) => {
            assert!(
                reason.contains("0/c/0/0/0") && reason.contains("missing"),
                "{reason}"
            )
        }
        other => panic!("a missing shard of a gigavox store is damage: {other:?}"),
    }
}

#[test]
fn a_store_not_written_by_gigavox_is_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::converted_store(dir.path(), [16, 16, 16], DType::U8, 8, 2);
    let root = store.join("zarr.json");
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&root).unwrap()).unwrap();
    json["attributes"]
        .as_object_mut()
        .unwrap()
        .remove("gigavox");
    std::fs::write(&root, serde_json::to_vec(&json).unwrap()).unwrap();
    let fetch: Arc<dyn Fetch> = Folder::new(&store, Answer::AtOnce, None);
    let err = pollster::block_on(RemoteStore::open("s", fetch, RemoteOptions::default()))
        .expect_err("refused");
    let msg = err.to_string();
    assert!(
        msg.contains("gigavox convert") && !msg.contains('\n'),
        "{msg}"
    );
    assert!(err.is_user_error());
}
