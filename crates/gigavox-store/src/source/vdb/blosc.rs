//! A decoder of Blosc 1 frames with the LZ4 codec, the form OpenVDB's `COMPRESS_BLOSC` writes
//! (`blosc_compress_ctx` with clevel 9, byte shuffle, the "lz4" compressor), on `lz4_flex`.
//!
//! ```text
//! u8 version, u8 codec version, u8 flags, u8 type size, u32 uncompressed bytes, u32 block size,
//! u32 frame bytes; then (unless flags & MEMCPYED) one i32 offset per block, and per block per split
//! an i32 compressed size and the LZ4 block (stored raw when the size equals the split's length).
//! ```
//!
//! Every offset and size is checked against the frame before use; a frame that does not decode to
//! exactly the expected length is an error, never a panic.

const HEADER: usize = 16;
const SHUFFLE: u8 = 0x1;
const MEMCPYED: u8 = 0x2;
const BITSHUFFLE: u8 = 0x4;
const DONT_SPLIT: u8 = 0x10;
const LZ4_FORMAT: u8 = 1;
const MAX_SPLITS: usize = 16;
const MIN_BUFFERSIZE: usize = 128;

fn u32_at(frame: &[u8], at: usize) -> Result<usize, String> {
    let b = frame
        .get(at..at + 4)
        .ok_or_else(|| format!("blosc frame ends at byte {} inside its tables", frame.len()))?;
    Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
}

/// Decodes `frame` into exactly `expected` bytes.
pub fn decode(frame: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    if frame.len() < HEADER {
        return Err(format!(
            "blosc frame of {} bytes has no header",
            frame.len()
        ));
    }
    let flags = frame[2];
    let typesize = usize::from(frame[3]).max(1);
    let nbytes = u32_at(frame, 4)?;
    let blocksize = u32_at(frame, 8)?;
    let cbytes = u32_at(frame, 12)?;
    if nbytes != expected {
        return Err(format!(
            "blosc frame holds {nbytes} bytes, expected {expected}"
        ));
    }
    if cbytes > frame.len() {
        return Err(format!(
            "blosc frame claims {cbytes} bytes but {} are stored",
            frame.len()
        ));
    }
    if flags & MEMCPYED != 0 {
        return frame
            .get(HEADER..HEADER + nbytes)
            .map(<[u8]>::to_vec)
            .ok_or_else(|| "blosc frame is shorter than its stored data".to_owned());
    }
    if flags >> 5 != LZ4_FORMAT {
        return Err(format!(
            "blosc codec {} (gigavox reads blosc with lz4, as OpenVDB writes it)",
            flags >> 5
        ));
    }
    if flags & BITSHUFFLE != 0 {
        return Err("blosc bit shuffle (OpenVDB writes byte shuffle)".to_owned());
    }
    if nbytes == 0 {
        return Ok(Vec::new());
    }
    if blocksize == 0 {
        return Err("blosc frame has block size 0".to_owned());
    }
    let nblocks = nbytes.div_ceil(blocksize);
    let leftover = nbytes % blocksize;
    let mut out = vec![0u8; nbytes];
    let mut block = vec![0u8; blocksize.min(nbytes)];
    for j in 0..nblocks {
        let start = u32_at(frame, HEADER + 4 * j)?;
        let last = j + 1 == nblocks && leftover > 0;
        let bsize = if last { leftover } else { blocksize };
        let split = flags & DONT_SPLIT == 0
            && typesize <= MAX_SPLITS
            && bsize / typesize >= MIN_BUFFERSIZE
            && !last;
        let nsplits = if split { typesize } else { 1 };
        let neblock = bsize / nsplits;
        let mut src = start;
        for s in 0..nsplits {
            let csize = u32_at(frame, src)?;
            src += 4;
            let data = frame
                .get(src..src.saturating_add(csize))
                .ok_or_else(|| format!("blosc block {j} runs past the frame"))?;
            let dst = &mut block[s * neblock..(s + 1) * neblock];
            if csize == neblock {
                dst.copy_from_slice(data);
            } else {
                let n = lz4_flex::block::decompress_into(data, dst)
                    .map_err(|e| format!("blosc block {j}: lz4: {e}"))?;
                if n != neblock {
                    return Err(format!(
                        "blosc block {j} decodes to {n} bytes, expected {neblock}"
                    ));
                }
            }
            src += csize;
        }
        let dst = &mut out[j * blocksize..j * blocksize + bsize];
        if flags & SHUFFLE != 0 && typesize > 1 {
            unshuffle(&block[..bsize], typesize, dst);
        } else {
            dst.copy_from_slice(&block[..bsize]);
        }
    }
    Ok(out)
}

/// Blosc's byte shuffle undone: byte `b` of element `i` was stored at `b·n + i` (`n` whole elements);
/// trailing bytes that make no whole element were stored as they are.
fn unshuffle(src: &[u8], typesize: usize, dst: &mut [u8]) {
    let n = src.len() / typesize;
    for i in 0..n {
        for b in 0..typesize {
            dst[i * typesize + b] = src[b * n + i];
        }
    }
    let tail = n * typesize;
    dst[tail..].copy_from_slice(&src[tail..]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memcpyed_and_garbage_frames() {
        let mut frame = vec![2, 1, MEMCPYED, 4, 4, 0, 0, 0, 4, 0, 0, 0, 20, 0, 0, 0];
        frame.extend([1, 2, 3, 4]);
        assert_eq!(decode(&frame, 4).unwrap(), vec![1, 2, 3, 4]);
        assert!(decode(&frame, 5).is_err());
        assert!(decode(&frame[..10], 4).is_err());
        // An lz4 frame whose block offset points past its end.
        let bad = [
            2, 1, 0x21, 4, 8, 0, 0, 0, 8, 0, 0, 0, 24, 0, 0, 0, 255, 0, 0, 0,
        ];
        assert!(decode(&bad, 8).is_err());
    }

    #[test]
    fn unshuffle_inverts_shuffle() {
        let data: Vec<u8> = (0..11).collect();
        // shuffle with typesize 4: 2 whole elements, 3 trailing bytes
        let shuffled = [0, 4, 1, 5, 2, 6, 3, 7, 8, 9, 10];
        let mut out = vec![0; 11];
        unshuffle(&shuffled, 4, &mut out);
        assert_eq!(out, data);
    }
}
