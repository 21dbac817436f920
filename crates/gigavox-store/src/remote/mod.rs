//! [`RemoteStore`]: a gigavox store read through asynchronous reads that nothing waits for — the web
//! viewer's `fetch` with HTTP range requests — as a `gigavox::producer::Producer`.
//!
//! The cache manager asks it for the bricks the rays missed, as it asks every producer. A brick whose
//! chunks are decoded at hand is gathered at once (the same [`StoreGeometry`] as [`crate::StoreProducer`],
//! so the bricks are bit-identical); otherwise the store starts the reads the brick needs — the shard's
//! index (its last bytes), then each inner chunk's byte range — and answers
//! [`ProduceError::Later`]. The frame goes on with coarser data; when the rays ask again, a later frame,
//! the chunks have arrived. Classes come from the statistics read at open time, never from the network.
//!
//! Reads that fail (a dropped connection, a server error) are forgotten and started again at the next
//! request, up to [`RemoteOptions::max_tries`] times per read; a shard the store lacks is damage in a
//! store whose attributes say every chunk was written. Reads in flight are capped
//! ([`RemoteOptions::max_in_flight`]) so that the cache manager's order — coarse levels first — is the
//! order data arrives in.

pub mod array;

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};

use gigavox::brick::Voxel;
use gigavox::mip::DType;
use gigavox::producer::{self as gp, NodeClass, ProduceError, Producer};
use gigavox::tree::NodeKey;
use gigavox::volume::VolumeInfo;

use crate::chunk_cache::{ChunkCache, ChunkId};
use crate::error::{Error, Result};
use crate::geometry::{self, LevelGeometry, StoreGeometry, level_dims, normaliser};
use crate::layout;
use crate::metadata;
use array::{ArrayFormat, ShardIndex};

/// Which bytes of a key to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ByteRange {
    All,
    /// `len` bytes from `offset`.
    Span {
        offset: u64,
        len: u64,
    },
    /// The last `len` bytes.
    Suffix(u64),
}

impl ByteRange {
    /// The HTTP `Range` header value; `None` for the whole key.
    pub fn header(&self) -> Option<String> {
        match *self {
            ByteRange::All => None,
            ByteRange::Span { offset, len } => {
                Some(format!("bytes={offset}-{}", offset + len.max(1) - 1))
            }
            ByteRange::Suffix(len) => Some(format!("bytes=-{len}")),
        }
    }
}

/// What a read brings: the bytes, `None` when the key does not exist, or why it failed.
pub type FetchResult = std::result::Result<Option<Vec<u8>>, String>;

/// Called once with a read's result.
pub type FetchDone = Box<dyn FnOnce(FetchResult) + Send>;

/// Starts reads; each calls its `done` exactly once, later or at once (never while the caller
/// waits for it: a browser's `fetch` resolves from the event loop).
pub trait Fetch: Send + Sync + fmt::Debug {
    /// Starts reading `range` of `key` (relative to the store's root, e.g. `0/c/1/2/3`).
    fn fetch(&self, key: &str, range: ByteRange, done: FetchDone);
}

/// Reads `range` of `key`, as a future (open time: metadata, statistics, the root's chunks), trying
/// up to `tries` times; counts the reads in `stats`.
async fn get(
    fetch: &dyn Fetch,
    key: &str,
    range: ByteRange,
    tries: u32,
    stats: &Mutex<FetchStats>,
) -> FetchResult {
    let count =
        |f: &dyn Fn(&mut FetchStats)| f(&mut stats.lock().unwrap_or_else(|p| p.into_inner()));
    let mut last = String::new();
    for _ in 0..tries.max(1) {
        count(&|s| s.requests += 1);
        let (send, receive) = futures_channel::oneshot::channel();
        fetch.fetch(
            key,
            range,
            Box::new(move |result| {
                // The receiver went away only if opening was abandoned.
                let _ = send.send(result);
            }),
        );
        match receive.await {
            Ok(Ok(bytes)) => {
                let n = bytes.as_ref().map_or(0, Vec::len) as u64;
                count(&|s| s.bytes += n);
                return Ok(bytes);
            }
            Ok(Err(e)) => last = e,
            Err(_) => last = "the read was abandoned".into(),
        }
        count(&|s| s.failures += 1);
    }
    Err(format!("{key}: {last}"))
}

/// How a [`RemoteStore`] reads.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteOptions {
    /// Decoded chunks kept (each M³ unorm16 voxels, 64 KiB for M=32).
    pub cache_chunks: usize,
    /// Reads in flight at once.
    pub max_in_flight: usize,
    /// Tries of one read before its bricks are given up (shown at their parents' level).
    pub max_tries: u32,
}

impl Default for RemoteOptions {
    fn default() -> Self {
        Self {
            cache_chunks: 1024,
            max_in_flight: 32,
            max_tries: 5,
        }
    }
}

/// Counters since the store opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FetchStats {
    /// Reads started (retries included), opening included.
    pub requests: u64,
    /// Bytes the reads brought.
    pub bytes: u64,
    /// Reads that failed (and were tried again, or given up).
    pub failures: u64,
    /// Chunks decoded.
    pub chunks: u64,
}

/// A read the store makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Read {
    /// The index of shard `[z, y, x]` of a tree level.
    Index(u32, [u64; 3]),
    Chunk(ChunkId),
}

struct Level {
    /// The array's path in the store (`"0"`, …).
    path: String,
    format: ArrayFormat,
    /// Inner chunks per shard `[z, y, x]`, when sharded.
    per_shard: Option<[u64; 3]>,
}

#[derive(Debug)]
struct State {
    indices: HashMap<(u32, [u64; 3]), Arc<ShardIndex>>,
    in_flight: HashSet<Read>,
    /// Chunks whose read starts when their shard's index arrives.
    after_index: HashMap<(u32, [u64; 3]), Vec<[u64; 3]>>,
    failures: HashMap<Read, u32>,
    /// Chunks that cannot be read, with the reason.
    broken: HashMap<ChunkId, String>,
    stats: FetchStats,
}

struct Shared {
    location: String,
    dtype: DType,
    geometry: StoreGeometry,
    /// By tree level.
    levels: Vec<Level>,
    fetch: Arc<dyn Fetch>,
    options: RemoteOptions,
    missing_is_damage: bool,
    data_range: [f64; 2],
    /// Decoded chunks (its own lock: gathering a brick does not wait for the read bookkeeping).
    chunks: ChunkCache,
    state: Mutex<State>,
}

/// See the module documentation.
#[derive(Clone)]
pub struct RemoteStore {
    shared: Arc<Shared>,
}

impl fmt::Debug for RemoteStore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RemoteStore")
            .field("location", &self.shared.location)
            .field("info", &self.shared.geometry.info)
            .finish_non_exhaustive()
    }
}

impl RemoteStore {
    /// Opens the gigavox store that `fetch` reads (named `location` in messages): its metadata, every
    /// level's statistics, and the chunks of the root brick, which the cache manager needs at start.
    pub async fn open(
        location: &str,
        fetch: Arc<dyn Fetch>,
        options: RemoteOptions,
    ) -> Result<Self> {
        let location = location.trim_end_matches('/').to_owned();
        let bad = |reason: String| Error::bad_store(location.as_str(), reason);
        let tries = options.max_tries;
        let opening = Mutex::new(FetchStats::default());
        let json = |key: String| {
            let fetch = fetch.clone();
            let location = location.clone();
            let opening = &opening;
            async move {
                let bytes = get(&*fetch, &key, ByteRange::All, tries, opening)
                    .await
                    .map_err(|reason| Error::Unreachable {
                        url: location.clone(),
                        reason,
                    })?;
                bytes
                    .map(|b| {
                        serde_json::from_slice::<serde_json::Value>(&b).map_err(|e| {
                            Error::bad_store(
                                location.as_str(),
                                format!("{key} is not valid JSON: {e}"),
                            )
                        })
                    })
                    .transpose()
            }
        };
        let root = json("zarr.json".into())
            .await?
            .ok_or_else(|| bad("has no zarr.json: not a Zarr v3 (OME-Zarr 0.5) store".into()))?;
        let meta = metadata::parse(&location, &root)?;
        let attrs = meta.gigavox.clone().ok_or_else(|| {
            Error::unsupported(
                location.as_str(),
                "has no gigavox attributes; the web viewer reads stores written by `gigavox convert`",
            )
        })?;
        let (n, m) = (attrs.n, attrs.brick_size);
        let dims0 = attrs.dims.map(|d| d as usize);
        let info = geometry::volume_info(
            &meta.name,
            &location,
            (n, m),
            attrs.dims,
            attrs.spacing,
            attrs.value_range,
        )
        .map_err(bad)?;
        let tree = info.tree;
        let depth = tree.depth as usize;
        if meta.datasets.len() < depth {
            return Err(bad(format!(
                "has {} levels but the tree (N={n}, M={m}) needs {depth}",
                meta.datasets.len()
            )));
        }
        let mut levels = Vec::with_capacity(depth);
        let mut shapes = Vec::with_capacity(depth);
        for (s, dataset) in meta.datasets.iter().take(depth).enumerate() {
            let path = dataset.path.trim_matches('/').to_owned();
            let format = json(format!("{path}/zarr.json"))
                .await?
                .ok_or_else(|| bad(format!("level {path} has no zarr.json")))
                .and_then(|j| {
                    ArrayFormat::parse(&j).map_err(|e| bad(format!("level {path} {e}")))
                })?;
            let dims = level_dims(dims0, n as usize, s);
            if format.shape != [dims[2], dims[1], dims[0]].map(|d| d as u64)
                || format.dtype != attrs.dtype
            {
                return Err(bad(format!(
                    "level {path} is {:?} {} (z, y, x) but the attributes need {:?} {}",
                    format.shape,
                    format.dtype,
                    [dims[2], dims[1], dims[0]],
                    attrs.dtype
                )));
            }
            let read = format.read_chunk();
            let chunk = [read[2], read[1], read[0]].map(|c| c as usize);
            let stats = read_stats(
                &json,
                (&*fetch, tries, &opening),
                &location,
                (s, dims, m as usize),
                &info,
            )
            .await?;
            let per_shard = format.sharding.as_ref().map(|sh| {
                let p = sh.per_shard(&format.chunk);
                [p[0], p[1], p[2]]
            });
            shapes.push(LevelGeometry::new(s, dims, chunk, stats));
            levels.push(Level {
                path,
                format,
                per_shard,
            });
        }
        shapes.reverse();
        levels.reverse();
        let chunks = ChunkCache::new(options.cache_chunks);
        let store = Self {
            shared: Arc::new(Shared {
                location,
                dtype: attrs.dtype,
                geometry: StoreGeometry::new(info, shapes),
                levels,
                fetch,
                options,
                missing_is_damage: attrs.all_chunks_written,
                data_range: attrs.data_range,
                chunks,
                state: Mutex::new(State {
                    indices: HashMap::new(),
                    in_flight: HashSet::new(),
                    after_index: HashMap::new(),
                    failures: HashMap::new(),
                    broken: HashMap::new(),
                    stats: opening.into_inner().unwrap_or_else(|p| p.into_inner()),
                }),
            }),
        };
        store.load_root().await?;
        Ok(store)
    }

    /// The data's own min and max in its units, for a default window.
    pub fn data_range(&self) -> [f64; 2] {
        self.shared.data_range
    }

    pub fn location(&self) -> &str {
        &self.shared.location
    }

    /// What the reads have brought so far.
    pub fn fetch_stats(&self) -> FetchStats {
        self.shared.lock().stats
    }

    /// Reads the root brick's chunks, waiting for each: the cache manager makes the root's brick when it
    /// starts, before any frame.
    async fn load_root(&self) -> Result<()> {
        let key = NodeKey::ROOT;
        let shared = &self.shared;
        if shared
            .geometry
            .classify(key)
            .ok()
            .and_then(|c| c.constant_value())
            .is_some()
        {
            return Ok(());
        }
        for idx in shared.geometry.brick_chunks(key).chunks() {
            let id = (key.level, idx);
            // At most two reads: the shard's index, then the chunk.
            for _ in 0..2 {
                let step = shared.next_step(&mut shared.lock(), id, false);
                let Step::Start(read, name, range) = step else {
                    break;
                };
                let counted = Mutex::new(FetchStats::default());
                let result = get(
                    &*shared.fetch,
                    &name,
                    range,
                    shared.options.max_tries,
                    &counted,
                )
                .await;
                let counted = counted.into_inner().unwrap_or_else(|p| p.into_inner());
                {
                    // `arrived` counts the bytes.
                    let stats = &mut shared.lock().stats;
                    stats.requests += counted.requests;
                    stats.failures += counted.failures;
                }
                let result = result.map_err(|reason| Error::Unreachable {
                    url: self.location().to_owned(),
                    reason,
                })?;
                shared.clone().arrived(read, &name, Ok(result));
                if let Some(reason) = shared.lock().broken.get(&id) {
                    return Err(Error::bad_store(self.location(), reason.clone()));
                }
            }
        }
        Ok(())
    }
}

/// Reads and normalises the statistics of level `s` (at [`layout::stats_paths`]) (`dims` voxels, bricks of `m`); `None` when the store
/// has none. `json` reads a JSON document; `reads` are the fetch, its tries and the counters.
async fn read_stats<J, F>(
    json: &J,
    (fetch, tries, counted): (&dyn Fetch, u32, &Mutex<FetchStats>),
    location: &str,
    (s, dims, m): (usize, [usize; 3], usize),
    info: &VolumeInfo,
) -> Result<Option<Vec<geometry::Range16>>>
where
    J: Fn(String) -> F,
    F: std::future::Future<Output = Result<Option<serde_json::Value>>>,
{
    let mut found = None;
    for candidate in layout::stats_paths(s) {
        let candidate = candidate.trim_matches('/').to_owned();
        if let Some(meta) = json(format!("{candidate}/zarr.json")).await? {
            found = Some((candidate, meta));
            break;
        }
    }
    let Some((path, meta)) = found else {
        return Ok(None);
    };
    let bad = |reason: String| Error::bad_store(location, format!("{path}: {reason}"));
    let format = ArrayFormat::parse(&meta).map_err(bad)?;
    let [bx, by, bz] = dims.map(|d| d.div_ceil(m) as u64);
    let shape = [bz, by, bx, 2];
    if format.shape != shape || format.sharding.is_some() || format.chunk[3] != 2 {
        return Err(bad(format!(
            "has shape {:?} chunked {:?}, expected {shape:?} in unsharded chunks of whole pairs",
            format.shape, format.chunk
        )));
    }
    let c = &format.chunk;
    let grid: Vec<u64> = (0..3).map(|a| shape[a].div_ceil(c[a])).collect();
    let len = format.read_chunk_len();
    crate::with_dtype!(format.dtype, T => {
        let mut raw = vec![T::default(); (bz * by * bx * 2) as usize];
        for gz in 0..grid[0] {
            for gy in 0..grid[1] {
                for gx in 0..grid[2] {
                    let key = format.chunk_key(&path, &[gz, gy, gx, 0]);
                    let bytes = get(fetch, &key, ByteRange::All, tries, counted)
                        .await
                        .map_err(|reason| Error::Unreachable { url: location.to_owned(), reason })?
                        .ok_or_else(|| bad(format!("chunk {key} is missing")))?;
                    let chunk: Vec<T> = array::decode(&bytes, format.compression, len).map_err(|e| bad(format!("{key}: {e}")))?;
                    // Copy the part of the chunk inside the array, pair by pair.
                    for z in 0..c[0] {
                        for y in 0..c[1] {
                            for x in 0..c[2] {
                                let (az, ay, ax) = (gz * c[0] + z, gy * c[1] + y, gx * c[2] + x);
                                if az >= bz || ay >= by || ax >= bx {
                                    continue;
                                }
                                let src = (((z * c[1] + y) * c[2] + x) * 2) as usize;
                                let dst = (((az * by + ay) * bx + ax) * 2) as usize;
                                raw[dst..dst + 2].copy_from_slice(&chunk[src..src + 2]);
                            }
                        }
                    }
                }
            }
        }
        Ok(Some(geometry::normalise_stats(&raw, info)))
    })
}

/// What a chunk needs next.
enum Step {
    /// It is decoded and cached (or is fill, now cached).
    AtHand,
    /// This read: what, the key, the bytes.
    Start(Read, String, ByteRange),
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere cannot leave the maps in a state that matters: at worst a read is redone.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The shard holding chunk `idx` of `level`, and the chunk's place in the shard's index.
    fn shard_of(&self, level: u32, idx: [u64; 3]) -> Option<([u64; 3], usize)> {
        let per = self.levels[level as usize].per_shard?;
        let shard = [0, 1, 2].map(|a| idx[a] / per[a]);
        let within = [0, 1, 2].map(|a| idx[a] % per[a]);
        Some((
            shard,
            ((within[0] * per[1] + within[1]) * per[2] + within[2]) as usize,
        ))
    }

    /// Inner chunks per shard of a tree level (1 unsharded).
    fn shard_chunks(&self, level: u32) -> usize {
        self.levels[level as usize]
            .per_shard
            .map_or(1, |p| p.iter().product::<u64>() as usize)
    }

    /// The read chunk `id` needs next: its shard's index (then, with `queue`, the chunk's read starts
    /// when the index arrives), or its bytes. A chunk the shard does not hold is fill, cached here.
    fn next_step(&self, state: &mut State, id: ChunkId, queue: bool) -> Step {
        let (level, idx) = id;
        if self.chunks.contains(id) {
            return Step::AtHand;
        }
        let array = &self.levels[level as usize];
        let format = &array.format;
        let Some((shard, within)) = self.shard_of(level, idx) else {
            return Step::Start(
                Read::Chunk(id),
                format.chunk_key(&array.path, &idx),
                ByteRange::All,
            );
        };
        let key = format.chunk_key(&array.path, &shard);
        match state
            .indices
            .get(&(level, shard))
            .map(|index| index.entry(within))
        {
            None => {
                if queue {
                    let waiting = state.after_index.entry((level, shard)).or_default();
                    if !waiting.contains(&idx) {
                        waiting.push(idx);
                    }
                }
                let crc = format.sharding.as_ref().is_some_and(|s| s.index_crc);
                let len = ShardIndex::encoded_len(self.shard_chunks(level), crc);
                Step::Start(Read::Index(level, shard), key, ByteRange::Suffix(len))
            }
            Some(None) => {
                // Not in the shard: the fill value, 0.
                let fill = normaliser(&self.geometry.info).voxel(0.0);
                self.chunks
                    .put(id, Arc::new(vec![fill; format.read_chunk_len()]));
                Step::AtHand
            }
            Some(Some((offset, len))) => {
                Step::Start(Read::Chunk(id), key, ByteRange::Span { offset, len })
            }
        }
    }

    /// Starts what chunk `id` needs next unless it is at hand, broken, in flight, or the reads in
    /// flight are at their cap (a later request starts it).
    fn start_chunk(self: Arc<Self>, id: ChunkId) {
        let mut state = self.lock();
        if state.broken.contains_key(&id) || state.in_flight.len() >= self.options.max_in_flight {
            return;
        }
        let Step::Start(read, key, range) = self.next_step(&mut state, id, true) else {
            return;
        };
        if !state.in_flight.insert(read) {
            return;
        }
        state.stats.requests += 1;
        drop(state);
        let this = self.clone();
        let name = key.clone();
        self.fetch.fetch(
            &key,
            range,
            Box::new(move |result| this.arrived(read, &name, result)),
        );
    }

    /// A read has settled: keep what it brought, then start the chunk reads that waited for it.
    fn arrived(self: Arc<Self>, read: Read, key: &str, result: FetchResult) {
        let mut state = self.lock();
        state.in_flight.remove(&read);
        let mut next = Vec::new();
        match result {
            Err(reason) => {
                state.stats.failures += 1;
                let tries = state.failures.entry(read).or_insert(0);
                *tries += 1;
                if *tries >= self.options.max_tries {
                    let reason = format!("{key}: {reason} ({} tries)", self.options.max_tries);
                    self.give_up(&mut state, read, reason);
                } else if let Read::Index(level, shard) = read {
                    // Their next request starts the index again.
                    state.after_index.remove(&(level, shard));
                }
            }
            Ok(None) => match read {
                Read::Index(level, shard) if !self.missing_is_damage => {
                    let empty = ShardIndex::empty(self.shard_chunks(level));
                    state.indices.insert((level, shard), Arc::new(empty));
                    next = state
                        .after_index
                        .remove(&(level, shard))
                        .unwrap_or_default();
                }
                _ => self.give_up(&mut state, read, format!("{key} is missing")),
            },
            Ok(Some(bytes)) => {
                state.stats.bytes += bytes.len() as u64;
                match read {
                    Read::Index(level, shard) => {
                        let format = &self.levels[level as usize].format;
                        let crc = format.sharding.as_ref().is_some_and(|s| s.index_crc);
                        match ShardIndex::parse(&bytes, self.shard_chunks(level), crc) {
                            Ok(index) => {
                                state.indices.insert((level, shard), Arc::new(index));
                                next = state
                                    .after_index
                                    .remove(&(level, shard))
                                    .unwrap_or_default();
                            }
                            Err(e) => self.give_up(&mut state, read, format!("{key}: {e}")),
                        }
                    }
                    Read::Chunk(id) => {
                        // Decoding happens here, outside the frame: on the web, in the event loop
                        // between frames.
                        drop(state);
                        let decoded = self.decode(id, &bytes);
                        state = self.lock();
                        match decoded {
                            Ok(voxels) => {
                                state.stats.chunks += 1;
                                self.chunks.put(id, Arc::new(voxels));
                            }
                            Err(e) => self.give_up(&mut state, read, format!("{key}: {e}")),
                        }
                    }
                }
            }
        }
        drop(state);
        if let Read::Index(level, _) = read {
            for idx in next {
                self.clone().start_chunk((level, idx));
            }
        }
    }

    fn give_up(&self, state: &mut State, read: Read, reason: String) {
        match read {
            Read::Chunk(id) => {
                state.broken.insert(id, reason);
            }
            Read::Index(level, shard) => {
                for idx in state
                    .after_index
                    .remove(&(level, shard))
                    .unwrap_or_default()
                {
                    state.broken.insert((level, idx), reason.clone());
                }
            }
        }
    }

    fn decode(&self, (level, _): ChunkId, bytes: &[u8]) -> std::result::Result<Vec<Voxel>, String> {
        let format = &self.levels[level as usize].format;
        let norm = normaliser(&self.geometry.info);
        crate::with_dtype!(self.dtype, T => {
            let values: Vec<T> = array::decode(bytes, format.compression, format.read_chunk_len())?;
            Ok(values.iter().map(|&v| norm.voxel(gigavox::mip::Sample::to_f64(v))).collect())
        })
    }
}

impl Producer for RemoteStore {
    fn info(&self) -> &VolumeInfo {
        &self.shared.geometry.info
    }

    fn classify(&self, key: NodeKey) -> std::result::Result<NodeClass, ProduceError> {
        self.shared.geometry.classify(key)
    }

    fn produce_brick(
        &self,
        key: NodeKey,
        brick: &mut [Voxel],
    ) -> std::result::Result<(), ProduceError> {
        let shared = &self.shared;
        gp::check_request(&shared.geometry.info, key, Some(brick.len()))?;
        if shared.geometry.outside(key) {
            brick.fill(0);
            return Ok(());
        }
        let plan = shared.geometry.brick_chunks(key);
        let missing = match self.try_gather(key, &plan, brick)? {
            None => return Ok(()),
            Some(missing) => missing,
        };
        let count = missing.len();
        for id in missing {
            shared.clone().start_chunk(id);
        }
        // Reads may settle at once (a local source): then the brick is at hand now.
        if self.try_gather(key, &plan, brick)?.is_none() {
            return Ok(());
        }
        Err(ProduceError::Later {
            key,
            what: format!("{count} chunk(s) of {}", shared.location),
        })
    }
}

impl RemoteStore {
    /// Gathers `key`'s brick if every chunk of `plan` is at hand; else the chunks missing.
    fn try_gather(
        &self,
        key: NodeKey,
        plan: &geometry::BrickChunks,
        brick: &mut [Voxel],
    ) -> std::result::Result<Option<Vec<ChunkId>>, ProduceError> {
        let shared = &self.shared;
        let mut chunks = Vec::with_capacity(plan.len());
        let mut missing = Vec::new();
        {
            let state = shared.lock();
            for idx in plan.chunks() {
                let id = (key.level, idx);
                if let Some(reason) = state.broken.get(&id) {
                    return Err(ProduceError::Corrupt {
                        key,
                        reason: format!("{}: {reason}", shared.location),
                    });
                }
                match shared.chunks.get(id) {
                    Some(chunk) => chunks.push(chunk),
                    None => missing.push(id),
                }
            }
        }
        if !missing.is_empty() {
            return Ok(Some(missing));
        }
        shared.geometry.gather(key, plan, &chunks, brick);
        Ok(None)
    }
}
