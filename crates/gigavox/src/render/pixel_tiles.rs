//! Square tiles of pixels: the CPU caster's parallel work items, and the order its per-pixel buffers are
//! kept in while it renders.
//!
//! Rays of one tile walk the same nodes and bricks, so a tile's rays find them in cache; tiles balance
//! load across threads far better than bands of rows. At 512² a band of 16 rows is 1/32 of the image,
//! and on the CT bunny the costliest band is 2.5× the mean: with one band per work item, a frame on 16
//! threads waits on its few costly bands (a simulation from measured per-tile times, docs/benchmark-log.md).
//!
//! A tile's pixels are contiguous in a *tile-major* buffer (tiles in row-of-tiles order, each tile's
//! pixels row by row), so each work item owns one slice; [`to_row_major`] turns such a buffer into an
//! image's rows. Tiles are enumerated row of tiles by row of tiles, so the rays of a render, taken tile
//! after tile, come in the same order as bands of tile rows cast tile by tile.

use rayon::prelude::*;

/// Edge of a tile in pixels: small enough to balance load across threads, large enough for cache reuse.
pub const TILE: usize = 16;

/// One tile: pixels `x0..x0 + width` × `y0..y0 + height` (edge tiles are cut by the image).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelTile {
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
}

impl PixelTile {
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }
}

/// The tiles of a `width × height` image, in tile-major order.
pub fn pixel_tiles(width: usize, height: usize) -> Vec<PixelTile> {
    (0..height)
        .step_by(TILE)
        .flat_map(|y0| {
            (0..width).step_by(TILE).map(move |x0| PixelTile {
                x0,
                y0,
                width: TILE.min(width - x0),
                height: TILE.min(height - y0),
            })
        })
        .collect()
}

/// A tile-major buffer cut into one slice per tile, in the order of `tiles`.
pub fn split_by_tile<'a, T>(mut buffer: &'a mut [T], tiles: &[PixelTile]) -> Vec<&'a mut [T]> {
    debug_assert_eq!(
        buffer.len(),
        tiles.iter().map(PixelTile::pixels).sum::<usize>()
    );
    tiles
        .iter()
        .map(|tile| {
            let (own, rest) = std::mem::take(&mut buffer).split_at_mut(tile.pixels());
            buffer = rest;
            own
        })
        .collect()
}

/// A tile-major buffer of a `width`-wide image (its tiles [`pixel_tiles`]) as rows, x fastest.
pub fn to_row_major<T: Copy + Default + Send + Sync>(
    tile_major: &[T],
    width: usize,
    tiles: &[PixelTile],
) -> Vec<T> {
    let mut rows = vec![T::default(); tile_major.len()];
    // A band of TILE rows is one row of tiles, and its pixels are the same contiguous run, `width · TILE`
    // long (shorter for the last band), of the rows and of the tile-major buffer.
    let band_pixels = width * TILE;
    rows.par_chunks_mut(band_pixels)
        .zip(tile_major.par_chunks(band_pixels))
        .zip(tiles.par_chunks(width.div_ceil(TILE)))
        .for_each(|((out, from), band)| {
            let mut next = 0;
            for tile in band {
                for y in 0..tile.height {
                    let at = y * width + tile.x0;
                    out[at..at + tile.width].copy_from_slice(&from[next..next + tile.width]);
                    next += tile.width;
                }
            }
        });
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pixel lies in exactly one tile, tiles come row of tiles by row of tiles, and a buffer
    /// holding each pixel's own coordinates in tile-major order comes out as the image's rows.
    #[test]
    fn tiles_cover_the_image_and_reorder_to_rows() {
        for (width, height) in [(1, 1), (16, 16), (17, 5), (40, 33), (512, 48), (3, 70)] {
            let tiles = pixel_tiles(width, height);
            let mut covered = vec![0u32; width * height];
            let mut tile_major = Vec::new();
            for tile in &tiles {
                for y in tile.y0..tile.y0 + tile.height {
                    for x in tile.x0..tile.x0 + tile.width {
                        covered[y * width + x] += 1;
                        tile_major.push((x as u32, y as u32));
                    }
                }
            }
            assert!(covered.iter().all(|&n| n == 1), "{width}×{height}");
            let starts: Vec<(usize, usize)> = tiles.iter().map(|t| (t.y0, t.x0)).collect();
            assert!(starts.windows(2).all(|w| w[0] < w[1]), "row of tiles order");
            let rows = to_row_major(&tile_major, width, &tiles);
            for (i, &(x, y)) in rows.iter().enumerate() {
                assert_eq!((x as usize, y as usize), (i % width, i / width));
            }
            let mut buffer: Vec<usize> = (0..width * height).collect();
            let slices = split_by_tile(&mut buffer, &tiles);
            assert_eq!(slices.len(), tiles.len());
            let mut next = 0;
            for (slice, tile) in slices.iter().zip(&tiles) {
                assert_eq!(slice.len(), tile.pixels());
                assert_eq!(slice.first().copied(), Some(next));
                next += tile.pixels();
            }
        }
    }
}
