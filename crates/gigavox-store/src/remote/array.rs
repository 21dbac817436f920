//! The part of Zarr v3 that gigavox stores use, read without zarrs (which needs C zstd, absent from a
//! wasm32 build): an array's metadata (`zarr.json`), its chunk keys, the shard index of
//! `sharding_indexed`, and the decoding of one chunk (`bytes`, optionally `zstd`).
//!
//! What `gigavox convert` writes, and so what this reads (anything else is refused with the reason):
//! regular chunk grids with the `default` chunk key encoding; level arrays sharded (`sharding_indexed`,
//! index at the end, encoded `bytes` + `crc32c`) with inner chunks `bytes` (little-endian) + `zstd`;
//! statistics arrays unsharded, `bytes` + `zstd`.

use gigavox::mip::{DType, Sample};
use serde_json::Value;

use crate::samples;

/// The codecs of one (inner) chunk after its `bytes` codec.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    None,
    Zstd,
}

/// How an array's shards hold their inner chunks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sharding {
    /// Inner chunk shape, array order.
    pub inner: Vec<u64>,
    /// The index ends with a CRC-32C of its entries.
    pub index_crc: bool,
}

impl Sharding {
    /// Inner chunks per shard, per axis.
    pub fn per_shard(&self, shard: &[u64]) -> Vec<u64> {
        shard.iter().zip(&self.inner).map(|(s, c)| s / c).collect()
    }
}

/// An array's layout: what it takes to find and decode its chunks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArrayFormat {
    /// Array order (`z, y, x` for levels).
    pub shape: Vec<u64>,
    pub dtype: DType,
    /// The chunk grid's chunk: the shard when sharded.
    pub chunk: Vec<u64>,
    /// Key separator of the `default` encoding (`/` or `.`).
    pub separator: char,
    pub sharding: Option<Sharding>,
    pub compression: Compression,
}

impl ArrayFormat {
    /// Reads an array's `zarr.json`; the error says what is not supported.
    pub fn parse(json: &Value) -> Result<Self, String> {
        if json["zarr_format"] != 3 || json["node_type"] != "array" {
            return Err("is not a Zarr v3 array".into());
        }
        let shape = u64s(&json["shape"]).ok_or("has no shape")?;
        let type_name = json["data_type"].as_str().unwrap_or_default();
        let dtype = samples::dtype_of_zarr(type_name).ok_or_else(|| {
            format!("has data type {type_name:?}; gigavox reads uint8, uint16, int16 and float32")
        })?;
        if json["chunk_grid"]["name"] != "regular" {
            return Err("has an irregular chunk grid".into());
        }
        let chunk = u64s(&json["chunk_grid"]["configuration"]["chunk_shape"])
            .filter(|c| c.len() == shape.len() && c.iter().all(|&v| v > 0))
            .ok_or("has no valid chunk shape")?;
        let encoding = &json["chunk_key_encoding"];
        if encoding["name"] != "default" {
            return Err(format!("uses chunk key encoding {}", encoding["name"]));
        }
        let separator = match encoding["configuration"]["separator"].as_str() {
            None | Some("/") => '/',
            Some(".") => '.',
            Some(other) => return Err(format!("uses chunk key separator {other:?}")),
        };
        let codecs = json["codecs"].as_array().ok_or("has no codecs")?;
        let (sharding, compression) = match codecs.as_slice() {
            [one] if one["name"] == "sharding_indexed" => {
                let config = &one["configuration"];
                let inner = u64s(&config["chunk_shape"])
                    .filter(|c| {
                        c.len() == chunk.len()
                            && c.iter().zip(&chunk).all(|(i, o)| *i > 0 && o % i == 0)
                    })
                    .ok_or("has a shard whose inner chunks do not tile it")?;
                if config["index_location"].as_str().unwrap_or("end") != "end" {
                    return Err("keeps its shard index at the start".into());
                }
                let index = config["index_codecs"]
                    .as_array()
                    .ok_or("has no index codecs")?;
                let index_crc = match index.as_slice() {
                    [bytes] if is_little_bytes(bytes) => false,
                    [bytes, crc] if is_little_bytes(bytes) && crc["name"] == "crc32c" => true,
                    _ => return Err("encodes its shard index other than bytes + crc32c".into()),
                };
                let compression =
                    chunk_codecs(config["codecs"].as_array().ok_or("has no inner codecs")?)?;
                (Some(Sharding { inner, index_crc }), compression)
            }
            _ => (None, chunk_codecs(codecs)?),
        };
        Ok(Self {
            shape,
            dtype,
            chunk,
            separator,
            sharding,
            compression,
        })
    }

    /// The chunk the store reads at a time: the inner chunk when sharded.
    pub fn read_chunk(&self) -> &[u64] {
        self.sharding.as_ref().map_or(&self.chunk, |s| &s.inner)
    }

    /// The key (relative to the store's root) of the grid chunk `idx` of the array at `path`.
    pub fn chunk_key(&self, path: &str, idx: &[u64]) -> String {
        let sep = self.separator.to_string();
        let parts: Vec<String> = idx.iter().map(u64::to_string).collect();
        format!("{}/c{sep}{}", path.trim_matches('/'), parts.join(&sep))
    }

    /// Samples in one read chunk.
    pub fn read_chunk_len(&self) -> usize {
        self.read_chunk().iter().product::<u64>() as usize
    }
}

fn u64s(v: &Value) -> Option<Vec<u64>> {
    v.as_array()?.iter().map(Value::as_u64).collect()
}

fn is_little_bytes(codec: &Value) -> bool {
    codec["name"] == "bytes"
        && matches!(
            codec["configuration"]["endian"].as_str(),
            None | Some("little")
        )
}

fn chunk_codecs(codecs: &[Value]) -> Result<Compression, String> {
    match codecs {
        [bytes] if is_little_bytes(bytes) => Ok(Compression::None),
        [bytes, zstd] if is_little_bytes(bytes) && zstd["name"] == "zstd" => Ok(Compression::Zstd),
        _ => Err(format!(
            "encodes chunks with {}; gigavox reads bytes (little-endian) + zstd",
            codecs
                .iter()
                .map(|c| c["name"].to_string())
                .collect::<Vec<_>>()
                .join(" + ")
        )),
    }
}

/// A shard's index: (offset, length) of each inner chunk, inner chunks in C order; `None` for a chunk
/// the shard does not hold (fill value).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShardIndex(Vec<Option<(u64, u64)>>);

impl ShardIndex {
    /// Bytes at the end of a shard that hold the index of `chunks` inner chunks.
    pub fn encoded_len(chunks: usize, crc: bool) -> u64 {
        16 * chunks as u64 + if crc { 4 } else { 0 }
    }

    /// Decodes an index read from a shard's end.
    pub fn parse(bytes: &[u8], chunks: usize, crc: bool) -> Result<Self, String> {
        let entries = 16 * chunks;
        if bytes.len() as u64 != Self::encoded_len(chunks, crc) {
            return Err(format!(
                "shard index has {} bytes, expected {}",
                bytes.len(),
                Self::encoded_len(chunks, crc)
            ));
        }
        if crc {
            let stored = u32::from_le_bytes([
                bytes[entries],
                bytes[entries + 1],
                bytes[entries + 2],
                bytes[entries + 3],
            ]);
            if crc32c::crc32c(&bytes[..entries]) != stored {
                return Err("shard index fails its CRC-32C".into());
            }
        }
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&bytes[8 * i..8 * i + 8]);
            u64::from_le_bytes(w)
        };
        Ok(Self(
            (0..chunks)
                .map(|c| {
                    let (offset, len) = (word(2 * c), word(2 * c + 1));
                    (offset != u64::MAX || len != u64::MAX).then_some((offset, len))
                })
                .collect(),
        ))
    }

    /// An index of a shard the store does not hold: every chunk is fill.
    pub fn empty(chunks: usize) -> Self {
        Self(vec![None; chunks])
    }

    pub fn entry(&self, chunk: usize) -> Option<(u64, u64)> {
        self.0.get(chunk).copied().flatten()
    }
}

/// Decodes one chunk of `len` samples of `T` (little-endian, after `compression`).
pub fn decode<T: Sample>(
    bytes: &[u8],
    compression: Compression,
    len: usize,
) -> Result<Vec<T>, String> {
    let raw;
    let plain = match compression {
        Compression::None => bytes,
        Compression::Zstd => {
            let mut out = Vec::with_capacity(len * std::mem::size_of::<T>());
            let mut decoder =
                ruzstd::decoding::StreamingDecoder::new(bytes).map_err(|e| format!("zstd: {e}"))?;
            std::io::Read::read_to_end(&mut decoder, &mut out).map_err(|e| format!("zstd: {e}"))?;
            raw = out;
            &raw
        }
    };
    let expected = len * std::mem::size_of::<T>();
    if plain.len() != expected {
        return Err(format!(
            "chunk decodes to {} bytes, expected {expected}",
            plain.len()
        ));
    }
    // Little-endian on every target gigavox builds for (x86-64, aarch64, wasm32).
    let mut values = vec![T::zeroed(); len];
    bytemuck::cast_slice_mut::<T, u8>(&mut values).copy_from_slice(plain);
    Ok(values)
}
