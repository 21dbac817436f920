//! Bricks: `M³` voxels of one node at its level of detail, plus a 1-voxel border on every side.
//!
//! A brick is stored as `(M+2)³` unorm16 voxels, x fastest. Brick voxel `b ∈ [0, M+2)` per axis holds voxel
//! `first_voxel + b − 1` of the node's level, so `b = 0` and `b = M+1` are the border: the neighbouring
//! nodes' voxels (or, at the edge of the volume, the nearest voxel inside it). With the border, trilinear
//! filtering anywhere in the node's region reads only this brick and agrees with the neighbour at the
//! shared face: no seams.
//!
//! *Brick coordinates* are continuous: voxel `b` covers `[b, b+1)`, its centre is `b + ½`, and the node's
//! region is `[1, M+1]`. A node-local position `u ∈ [0,1]³` is brick coordinate `1 + u·M`.
//!
//! Values are *normalised*: `[0,1]` spans the volume's value range ([`crate::volume::VolumeInfo`]), stored
//! as unorm16 (`value·65535`, rounded) — the format the GPU brick pool samples with hardware filtering.
//!
//! Beside the values, every brick stores *normals* ([`Normal`], [`normals`]): the direction of the level's
//! gradient on the grid of voxel corners, computed once when the brick is made from the level's own
//! (mip-filtered) data, border included. Shading interpolates normals trilinearly like the values, so one fetch per level
//! gives value and normal, the normals are as smooth as the field is (no terraces at voxel boundaries), and
//! coarse levels shade with the filtered field's normals instead of differentiating detail that the level
//! of detail has averaged away. Cost: 4 bytes per voxel beside the 2 of the value, so a brick pool of a
//! given byte budget holds a third as many bricks ([`BrickLayout::bytes`]).

use std::ops::RangeInclusive;

use wide::{CmpGe, CmpLt, f32x4, i32x4, u32x4};

/// One stored voxel: a unorm16 normalised value.
pub type Voxel = u16;

/// Below this squared length a gradient (normalised value per voxel, where normals are made) or an
/// interpolated normal (where shading uses it) is undefined: its normal is stored as zero and the
/// sample is left unshaded.
pub const MIN_GRADIENT_SQUARED: f32 = 1e-10;

/// One stored quantum of a voxel, as a normalised value: the resolution of [`quantize`].
pub const QUANTUM: f32 = 1.0 / 65535.0;

/// Converts a normalised value to its stored voxel, clamping to `[0,1]`.
#[inline]
pub fn quantize(value: f32) -> Voxel {
    (value.clamp(0.0, 1.0) * 65535.0 + 0.5) as Voxel
}

/// Converts a stored voxel back to its normalised value.
#[inline]
pub fn dequantize(voxel: Voxel) -> f32 {
    voxel as f32 * (1.0 / 65535.0)
}

/// The size and indexing of bricks of edge `M` (border excluded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BrickLayout {
    pub brick_size: u32,
}

impl BrickLayout {
    pub fn new(brick_size: u32) -> Self {
        Self { brick_size }
    }

    /// Stored edge: M + 2.
    #[inline]
    pub fn edge(&self) -> usize {
        self.brick_size as usize + 2
    }

    /// Stored voxels: (M + 2)³.
    #[inline]
    pub fn voxels(&self) -> usize {
        self.edge().pow(3)
    }

    /// Bytes one brick costs in a brick pool: its values, its normals and its macro-cell ranges (one
    /// packed range word per cell, [`cell_ranges`]), which both backends hold per slot.
    pub fn bytes(&self) -> usize {
        self.voxels() * (std::mem::size_of::<Voxel>() + std::mem::size_of::<Normal>())
            + cells_per_axis(self.brick_size).pow(3) * std::mem::size_of::<u32>()
    }

    /// Index of brick voxel `(x, y, z)`, each in `[0, M+2)`.
    #[inline]
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        let e = self.edge();
        debug_assert!(x < e && y < e && z < e);
        x + e * (y + e * z)
    }
}

/// Trilinear interpolation of a brick at brick coordinates `c` (voxel centres at `b + ½`).
///
/// `c` is clamped to `[½, M+1½]` per axis so the 2×2×2 neighbourhood stays inside the brick: inside the
/// node's region `[1, M+1]` the clamp never acts, and gradients taken half a voxel beyond it stay defined.
#[inline(always)]
pub fn sample_trilinear(brick: &[Voxel], edge: usize, c: [f32; 3]) -> f32 {
    trilinear_at(brick, edge, f32x4::new([c[0], c[1], c[2], 0.5]))
}

/// [`sample_trilinear`] at brick coordinates `c` in lanes x, y, z (lane 3 is ignored): for a caster that
/// keeps its positions in lanes, so each fetch does not gather them again.
#[inline(always)]
pub fn trilinear_at(brick: &[Voxel], edge: usize, c: f32x4) -> f32 {
    debug_assert_eq!(brick.len(), edge * edge * edge);
    let (i0, f) = trilinear_cell(edge, c);
    let (sy, sz) = (edge, edge * edge);
    // One bounds check for the whole 2×2×2 neighbourhood: every offset below is < sz + sy + 2.
    let w = &brick[i0..i0 + sz + sy + 2];
    // Each x-edge's two voxels, neighbours in memory, as one word (the lower voxel in the low half): four
    // reads for the eight, split and converted four at once (exact: every u16 is an f32).
    let pair = |i: usize| u32::from(w[i]) | u32::from(w[i + 1]) << 16;
    let pairs = u32x4::new([pair(0), pair(sy), pair(sz), pair(sz + sy)]);
    let as_floats = |v: u32x4| bytemuck::cast::<u32x4, i32x4>(v).round_float();
    // The four x-edges of the cell interpolated at once, lanes (y, z) = (0,0), (1,0), (0,1), (1,1); per
    // lane the same operations as one scalar lerp, so the result is the scalar one bit for bit.
    let (lo, hi) = (
        as_floats(pairs & u32x4::splat(0xffff)),
        as_floats(pairs >> 16),
    );
    let [c00, c10, c01, c11] = (lo + (hi - lo) * f32x4::splat(f[0])).to_array();
    let c0 = c00 + (c10 - c00) * f[1];
    let c1 = c01 + (c11 - c01) * f[1];
    (c0 + (c1 - c0) * f[2]) * (1.0 / 65535.0)
}

/// A normal of a brick's normal grid: the unit gradient direction in brick space as snorm8 `x, y, z`
/// (`v/127`), `w = 0`; all zero where the gradient vanishes. The GPU stores it as an `Rgba8Snorm` texel.
pub type Normal = [i8; 4];

/// The normals of a brick, on the *dual grid*: normal `(i, j, k)`, for `i, j, k ∈ [0, M]`, sits at brick
/// coordinates `(i+1, j+1, k+1)` — the corner shared by voxels `i..=i+1 × j..=j+1 × k..=k+1` — and is the
/// gradient there of the trilinear field those 8 voxels span (per axis, the mean of the 4 differences
/// along it). The `(M+1)³` corners cover the node's region `[1, M+1]` exactly, so interpolating them needs
/// nothing beyond the brick's 1-voxel border, and two bricks compute the same normals on their shared
/// face from the same voxels: the normal field is continuous across voxels and bricks alike. Stored in an
/// `(M+2)³` array indexed like the voxels (the last layer on each axis is unused and zero), so values and
/// normals share slot addressing. Gradients are in brick space (per voxel); the casters scale them by the
/// inverse spacing to get world directions.
pub fn normals(brick: &[Voxel], layout: BrickLayout, out: &mut Vec<Normal>) {
    let e = layout.edge();
    debug_assert_eq!(brick.len(), e * e * e);
    out.clear();
    out.resize(e * e * e, [0; 4]);
    // Per column x of the four rows (y, z), (y+1, z), (y, z+1), (y+1, z+1) around a row of corners: the
    // sum of its four voxels and its differences along y and along z. A corner's gradient is, per axis,
    // the sum of the four differences of the eight voxels around it: along x the difference of its two
    // columns' sums, along y and z the sum of its two columns' differences. The voxels are integers
    // below 2¹⁶ and every sum here is below 2²⁴, so these are exact in f32 in any order: the same normals
    // as differencing the eight voxels corner by corner, with half the reads and adds.
    let mut sum = vec![0.0f32; e];
    let mut dy = vec![0.0f32; e];
    let mut dz = vec![0.0f32; e];
    for k in 0..e - 1 {
        for j in 0..e - 1 {
            let row = |y: usize, z: usize| &brick[layout.index(0, y, z)..][..e];
            let (r00, r10, r01, r11) = (row(j, k), row(j + 1, k), row(j, k + 1), row(j + 1, k + 1));
            for i in 0..e {
                let (a, b, c, d) = (r00[i] as f32, r10[i] as f32, r01[i] as f32, r11[i] as f32);
                sum[i] = (a + b) + (c + d);
                dy[i] = (b - a) + (d - c);
                dz[i] = (c - a) + (d - b);
            }
            let at = layout.index(0, j, k);
            let row = &mut out[at..at + e - 1];
            let gradient = |i: usize| {
                [sum[i + 1] - sum[i], dy[i] + dy[i + 1], dz[i] + dz[i + 1]]
                    .map(|d| d * (0.25 / 65535.0))
            };
            // Four corners at a time, each lane the scalar operations ([`encode_normals4`]).
            let mut quads = row.chunks_exact_mut(4);
            for (q, normals4) in (&mut quads).enumerate() {
                let i = 4 * q;
                // Columns i..i+4 and i+1..i+5 of a row of sums or differences.
                let at = |a: &[f32], from: usize| {
                    let four: [f32; 4] = a[from..from + 4].try_into().expect("four lanes");
                    f32x4::from(four)
                };
                let scale = f32x4::splat(0.25 / 65535.0);
                normals4.copy_from_slice(&encode_normals4([
                    (at(&sum, i + 1) - at(&sum, i)) * scale,
                    (at(&dy, i) + at(&dy, i + 1)) * scale,
                    (at(&dz, i) + at(&dz, i + 1)) * scale,
                ]));
            }
            let rest = quads.into_remainder();
            let done = e - 1 - rest.len();
            for (r, normal) in rest.iter_mut().enumerate() {
                *normal = encode_normal(gradient(done + r));
            }
        }
    }
}

/// The snorm8 encoding of the direction of `g` (zero when `g` vanishes).
#[inline]
pub fn encode_normal(g: [f32; 3]) -> Normal {
    let len2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
    if len2 < MIN_GRADIENT_SQUARED {
        return [0; 4];
    }
    let inv = 127.0 / len2.sqrt();
    let q = |v: f32| (v * inv).round().clamp(-127.0, 127.0) as i8;
    [q(g[0]), q(g[1]), q(g[2]), 0]
}

/// [`encode_normal`] of four gradients given per component (`[x, y, z]`, one gradient per lane): per lane
/// the same operations — `f32::round`'s halfway cases away from zero included — so the same normals.
#[inline]
fn encode_normals4([x, y, z]: [f32x4; 3]) -> [Normal; 4] {
    let len2 = x * x + y * y + z * z;
    let vanishes = len2.cmp_lt(f32x4::splat(MIN_GRADIENT_SQUARED));
    let inv = f32x4::splat(127.0) / len2.sqrt();
    let quantise = |v: f32x4| {
        let v = v * inv;
        // Round half away from zero: the truncation, plus one toward v's sign where the dropped
        // fraction (exact: |v| < 2²³) is at least a half.
        let t = v.trunc_int().round_float();
        let up = (v - t).abs().cmp_ge(f32x4::splat(0.5));
        let r = t + (f32x4::ONE.copysign(v) & up);
        let q = r
            .fast_max(f32x4::splat(-127.0))
            .fast_min(f32x4::splat(127.0));
        // Vanishing gradients encode as zero (their lanes may hold NaN before this).
        vanishes.blend(f32x4::ZERO, q).trunc_int().to_array()
    };
    let (qx, qy, qz) = (quantise(x), quantise(y), quantise(z));
    std::array::from_fn(|l| [qx[l] as i8, qy[l] as i8, qz[l] as i8, 0])
}

/// Trilinear interpolation of a brick's normal grid ([`normals`]) at brick coordinates `c`, clamped to the
/// node's region `[1, M+1]`; in snorm units (length about 1 for agreeing unit normals; not renormalised).
#[inline(always)]
pub fn sample_normal(normals: &[Normal], edge: usize, c: [f32; 3]) -> [f32; 3] {
    normal_at(normals, edge, f32x4::new([c[0], c[1], c[2], 1.0]))
}

/// [`sample_normal`] at brick coordinates `c` in lanes x, y, z (lane 3 is ignored).
#[inline(always)]
pub fn normal_at(normals: &[Normal], edge: usize, c: f32x4) -> [f32; 3] {
    debug_assert_eq!(normals.len(), edge * edge * edge);
    // Normal i sits at brick coordinate i + 1; M + 1 of them per axis.
    let last = edge as f32 - 2.0;
    let p = (c - f32x4::ONE)
        .fast_max(f32x4::ZERO)
        .fast_min(f32x4::splat(last));
    let (i0, f) = cell_of(p, edge as i32 - 3, edge);
    let (sy, sz) = (edge, edge * edge);
    // One bounds check for the whole neighbourhood.
    let w = &normals[i0..i0 + sz + sy + 2];
    // A normal as a vector (x, y, z, 0): one lane-wise lerp per corner pair performs, per component, the
    // scalar operations, so the result is the scalar one bit for bit.
    // The normal's four bytes as one word, copied to every lane; each lane shifts its byte to the top
    // (a product by a power of two) and back down with its sign: x, y, z and a zero lane from one read.
    let to_top = i32x4::new([1 << 24, 1 << 16, 1 << 8, 0]);
    let v = |i: usize| {
        let word = i32::from_le_bytes(bytemuck::cast::<Normal, [u8; 4]>(w[i]));
        ((i32x4::splat(word) * to_top) >> 24_i32).round_float()
    };
    let lerp = |a: f32x4, b: f32x4, t: f32| a + (b - a) * f32x4::splat(t);
    let c00 = lerp(v(0), v(1), f[0]);
    let c10 = lerp(v(sy), v(sy + 1), f[0]);
    let c01 = lerp(v(sz), v(sz + 1), f[0]);
    let c11 = lerp(v(sz + sy), v(sz + sy + 1), f[0]);
    let c0 = lerp(c00, c10, f[1]);
    let c1 = lerp(c01, c11, f[1]);
    let [x, y, z, _] = (lerp(c0, c1, f[2]) * f32x4::splat(1.0 / 127.0)).to_array();
    [x, y, z]
}

/// The first voxel of the 2×2×2 neighbourhood trilinear filtering reads at `c`, and the weights
/// (clamped as [`sample_trilinear`] documents).
#[inline(always)]
fn trilinear_cell(edge: usize, c: f32x4) -> (usize, [f32; 3]) {
    let hi = edge as f32 - 0.5;
    // p ∈ [0, edge−1]; the upper neighbour of the last voxel is itself (weight 0).
    let p = c.fast_max(f32x4::splat(0.5)).fast_min(f32x4::splat(hi)) - f32x4::splat(0.5);
    cell_of(p, edge as i32 - 2, edge)
}

/// The grid cell holding `p` (lanes x, y, z; each `≥ 0`), its index at most `max_index` per axis, as the
/// linear index of its first voxel and the fractions within it. Three lanes at once: one truncation
/// (`p` is never negative, so truncating is flooring) instead of three saturating float-to-int casts.
#[inline(always)]
fn cell_of(p: f32x4, max_index: i32, edge: usize) -> (usize, [f32; 3]) {
    let i = p
        .fast_trunc_int()
        .max(i32x4::ZERO)
        .min(i32x4::splat(max_index));
    let [fx, fy, fz, _] = (p - f32x4::from_i32x4(i)).to_array();
    // The linear index `x + edge·(y + edge·z)` as one lane-wise product and a sum (below edge³ < 2³¹).
    let e = edge as i32;
    let index = (i * i32x4::new([1, e, e * e, 0])).reduce_add();
    (index as usize, [fx, fy, fz])
}

/// Edge, in voxels, of the *macro cells* a brick is divided into for empty-space skipping inside it.
pub const CELL_VOXELS: usize = 4;

/// Macro cells per brick axis: `ceil(M / CELL_VOXELS)`.
pub fn cells_per_axis(brick_size: u32) -> usize {
    (brick_size as usize).div_ceil(CELL_VOXELS)
}

/// The value range of every macro cell of a brick (x fastest), packed like node ranges
/// ([`crate::node::pack_range`]). Cell `k` covers brick coordinates `[1 + 4k, 1 + 4k + 4]` (clamped to the
/// node's region `[1, M+1]`); its range spans every voxel trilinear filtering reads there — voxels
/// `4k ..= 4k + 5` (a sample at `c` reads voxels `⌊c − ½⌋` and the next) — so any sample inside the cell
/// lies within it.
pub fn cell_ranges(brick: &[Voxel], layout: BrickLayout, out: &mut Vec<u32>) {
    let e = layout.edge();
    // The voxels of cell `c` along one axis: the cell's four, its neighbours' shared faces, and the
    // trilinear reach beyond them (six, fewer at the brick's far side).
    let spans: Vec<_> = (0..cells_per_axis(layout.brick_size))
        .map(|c| CELL_VOXELS * c..=(CELL_VOXELS * c + CELL_VOXELS + 1).min(e - 1))
        .collect();
    box_ranges(brick, e, [&spans, &spans, &spans], out);
}

/// How far beyond a child's macro cell, in voxels of its parent, [`footprint_ranges`] reaches on each
/// side: more than rounding moves a sample's brick coordinates (a few ulps of `M`), less than the sixth of
/// a parent voxel by which, for N = 2 with even `M` and for N = 3, a cell's footprint already clears the
/// voxel boundaries — so it adds no voxel there. Shared with the GPU's `cell_range`.
pub const FOOTPRINT_MARGIN: f32 = 0.125;

/// For each macro cell of child `child` (per axis, `node mod N`) of the node whose brick is `parent`: the
/// packed range of every parent voxel that trilinear filtering reads at the parent's brick coordinates of
/// the cell's points (x fastest, as [`cell_ranges`]). A march that blends a child with its parent
/// ([`crate::render::lod`]) takes its values between the two levels' samples, so the union of a cell's own
/// range and this one bounds every blended sample inside the cell.
///
/// Child brick coordinate `c` is parent brick coordinate `1 + (child·M + c − 1) / N`, so child cell `k`,
/// `[1 + 4k, 1 + min(4k + 4, M)]`, is the parent's `[a₀, a₁]` and reads parent voxels
/// `⌊a₀ − ½⌋ ..= ⌊a₁ − ½⌋ + 1`, widened by [`FOOTPRINT_MARGIN`]: for N = 2, four per axis, where the
/// parent's own macro cell holding it reaches six.
pub fn footprint_ranges(
    parent: &[Voxel],
    layout: BrickLayout,
    n: u32,
    child: [u8; 3],
    out: &mut Vec<u32>,
) {
    let (m, e) = (layout.brick_size as usize, layout.edge());
    let cells = cells_per_axis(layout.brick_size);
    // In f32, as the GPU's `cell_range` computes it: the coordinates are multiples of 1/N below 2¹²,
    // and the margin keeps every floor ⅛ voxel away from where rounding could move it.
    let span = |o: u8, k: usize| {
        let coordinate = |c: usize| 1.0 + (o as usize * m + c) as f32 / n as f32;
        let a0 = coordinate(CELL_VOXELS * k);
        let a1 = coordinate((CELL_VOXELS * (k + 1)).min(m));
        let first = (a0 - 0.5 - FOOTPRINT_MARGIN).floor().max(0.0) as usize;
        let last = ((a1 - 0.5 + FOOTPRINT_MARGIN).floor() as usize + 1).min(e - 1);
        first..=last
    };
    let spans = child.map(|o| (0..cells).map(|k| span(o, k)).collect::<Vec<_>>());
    box_ranges(parent, e, [&spans[0], &spans[1], &spans[2]], out);
}

/// The packed range of each box `spans[0][i] × spans[1][j] × spans[2][k]` of a brick of edge `e`, x
/// fastest. Each axis's spans ascend (start and end alike).
///
/// Separably, one axis at a time — a box's min and max are those of its rows' — so each voxel is read
/// about twice instead of once per box that reaches it (up to eight times for macro cells).
fn box_ranges(
    brick: &[Voxel],
    e: usize,
    [xs, ys, zs]: [&[RangeInclusive<usize>]; 3],
    out: &mut Vec<u32>,
) {
    out.clear();
    // The rows the boxes reach: from the first span's start to the last one's end, per axis.
    let (Some(y_first), Some(y_last), Some(z_first), Some(z_last)) =
        (ys.first(), ys.last(), zs.first(), zs.last())
    else {
        return;
    };
    let (y0, z0) = (*y_first.start(), *z_first.start());
    let (ny, nz, nx) = (y_last.end() + 1 - y0, z_last.end() + 1 - z0, xs.len());
    let empty = (Voxel::MAX, Voxel::MIN);
    let union = |(lo, hi): (Voxel, Voxel), (l, h): (Voxel, Voxel)| (lo.min(l), hi.max(h));
    // x: per row (y, z) the rows reach, and box column i.
    let mut by_row = vec![empty; nz * ny * nx];
    for (r, ranges) in by_row.chunks_exact_mut(nx).enumerate() {
        let (y, z) = (y0 + r % ny, z0 + r / ny);
        let row = &brick[e * (y + e * z)..][..e];
        for (range, span) in ranges.iter_mut().zip(xs) {
            *range = row[span.clone()]
                .iter()
                .fold(empty, |(lo, hi), &v| (lo.min(v), hi.max(v)));
        }
    }
    // y: per slice z, box row j and column i.
    let mut by_slice = vec![empty; by_row.len() / ny * ys.len()];
    for (zi, slice) in by_slice.chunks_exact_mut(ys.len() * nx).enumerate() {
        for (ranges, span) in slice.chunks_exact_mut(nx).zip(ys) {
            for y in span.clone() {
                let rows = &by_row[(zi * ny + y - y0) * nx..][..nx];
                for (range, &r) in ranges.iter_mut().zip(rows) {
                    *range = union(*range, r);
                }
            }
        }
    }
    // z: per box, x fastest.
    let plane_len = ys.len() * nx;
    let mut plane = vec![empty; plane_len];
    for span in zs {
        plane.fill(empty);
        for z in span.clone() {
            let slice = &by_slice[(z - z0) * plane_len..][..plane_len];
            for (range, &r) in plane.iter_mut().zip(slice) {
                *range = union(*range, r);
            }
        }
        out.extend(
            plane
                .iter()
                .map(|&(lo, hi)| crate::node::pack_range(lo, hi)),
        );
    }
}

/// Minimum and maximum voxel of a brick (border included): the node's range word.
pub fn voxel_range(brick: &[Voxel]) -> (Voxel, Voxel) {
    brick.iter().fold((Voxel::MAX, Voxel::MIN), |(lo, hi), &v| {
        (lo.min(v), hi.max(v))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_random::xorshift;

    /// Scalar trilinear filtering, one lerp at a time: the reference the SIMD sampling must equal.
    fn trilinear_reference<T: Copy>(
        grid: &[T],
        edge: usize,
        c: [f32; 3],
        (offset, max_index): (f32, usize),
        value: impl Fn(T) -> [f32; 3],
    ) -> [f32; 3] {
        let (mut i, mut f) = ([0usize; 3], [0f32; 3]);
        for a in 0..3 {
            let p = if offset == 0.5 {
                c[a].clamp(0.5, edge as f32 - 0.5) - 0.5
            } else {
                (c[a] - 1.0).clamp(0.0, edge as f32 - 2.0)
            };
            i[a] = (p as usize).min(max_index);
            f[a] = p - i[a] as f32;
        }
        let at = |dx, dy, dz| value(grid[i[0] + dx + edge * (i[1] + dy + edge * (i[2] + dz))]);
        let lerp = |a: [f32; 3], b: [f32; 3], t: f32| [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t);
        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), f[0]);
        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), f[0]);
        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), f[0]);
        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), f[0]);
        lerp(lerp(x00, x10, f[1]), lerp(x01, x11, f[1]), f[2])
    }

    #[test]
    fn simd_sampling_equals_the_scalar_reference_bit_for_bit() {
        let layout = BrickLayout::new(9);
        let e = layout.edge();
        let mut next = xorshift(0x9e37_79b9u32);
        let brick: Vec<Voxel> = (0..layout.voxels()).map(|_| next() as u16).collect();
        let normal_grid: Vec<Normal> = (0..layout.voxels())
            .map(|_| next().to_le_bytes().map(|b| b as i8))
            .collect();
        // Inside, on voxel centres and faces, and beyond the clamps on every side.
        let coord = |r: u32| match r % 8 {
            0 => (r % 12) as f32,
            1 => (r % 12) as f32 + 0.5,
            2 => -3.0,
            3 => e as f32 + 4.0,
            _ => (r >> 8) as f32 / (1 << 24) as f32 * (e as f32 + 2.0) - 1.0,
        };
        for _ in 0..20_000 {
            let c = [coord(next()), coord(next()), coord(next())];
            let value = trilinear_reference(&brick, e, c, (0.5, e - 2), |v| [v as f32; 3])[0];
            assert_eq!(
                sample_trilinear(&brick, e, c).to_bits(),
                (value * (1.0 / 65535.0)).to_bits(),
                "{c:?}"
            );
            // Coordinates in lanes: the fourth lane, whatever it holds, changes nothing.
            let lanes = f32x4::new([c[0], c[1], c[2], coord(next())]);
            assert_eq!(
                trilinear_at(&brick, e, lanes).to_bits(),
                (value * (1.0 / 65535.0)).to_bits(),
                "{c:?}"
            );
            assert_eq!(
                normal_at(&normal_grid, e, lanes).map(f32::to_bits),
                sample_normal(&normal_grid, e, c).map(f32::to_bits),
                "{c:?}"
            );
            let n = trilinear_reference(&normal_grid, e, c, (1.0, e - 3), |n| {
                [n[0] as f32, n[1] as f32, n[2] as f32]
            })
            .map(|x| x * (1.0 / 127.0));
            assert_eq!(
                sample_normal(&normal_grid, e, c).map(f32::to_bits),
                n.map(f32::to_bits),
                "{c:?}"
            );
        }
    }

    /// The normal of each corner as the docs of [`normals`] define it, from its eight voxels alone.
    fn corner_normal_reference(
        brick: &[Voxel],
        layout: BrickLayout,
        i: usize,
        j: usize,
        k: usize,
    ) -> Normal {
        let v = |x: usize, y: usize, z: usize| brick[layout.index(i + x, j + y, k + z)] as f32;
        let mut g = [0.0f32; 3];
        for a in 0..2 {
            for b in 0..2 {
                g[0] += v(1, a, b) - v(0, a, b);
                g[1] += v(a, 1, b) - v(a, 0, b);
                g[2] += v(a, b, 1) - v(a, b, 0);
            }
        }
        encode_normal(g.map(|d| d * (0.25 / 65535.0)))
    }

    /// The four-lane encoding is the scalar one: random directions and lengths (vanishing ones and
    /// ones just above the threshold included), axis directions, and components whose scaled value
    /// lands on a half, where rounding conventions differ.
    #[test]
    fn four_normals_encode_as_one_does() {
        let mut random = xorshift(0x9e37_79b9u32);
        let mut next = move || random() as f32 / u32::MAX as f32 * 2.0 - 1.0;
        let mut gradients: Vec<[f32; 3]> = (0..40_000)
            .map(|k| {
                let scale = [1.0, 1e-3, 1e-5, 1.0000001e-5, 0.0][k % 5];
                [next() * scale, next() * scale, next() * scale]
            })
            .collect();
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                let mut g = [0.0; 3];
                g[axis] = sign;
                gradients.push(g);
            }
        }
        // |g| = 254 with a component of ±k + ½ gives a scaled component of exactly that half.
        for k in 0..127 {
            for sign in [1.0f32, -1.0] {
                let x = sign * (k as f32 + 0.5) * 2.0;
                let y = (254.0f32 * 254.0 - x * x).sqrt();
                gradients.push([x, y, 0.0]);
            }
        }
        for quad in gradients.chunks_exact(4) {
            let lanes = |a: usize| f32x4::new(std::array::from_fn(|l| quad[l][a]));
            let got = encode_normals4([lanes(0), lanes(1), lanes(2)]);
            for (l, g) in quad.iter().enumerate() {
                assert_eq!(got[l], encode_normal(*g), "{g:?}");
            }
        }
    }

    #[test]
    fn normals_equal_the_corner_by_corner_definition() {
        for m in [4u32, 9, 32] {
            let layout = BrickLayout::new(m);
            let e = layout.edge();
            let mut next = xorshift(0x1234_5677u32 ^ m);
            // Random values, runs of the extremes (the largest sums), and flat patches (zero gradients).
            let brick: Vec<Voxel> = (0..layout.voxels())
                .map(|idx| match (idx / 7) % 4 {
                    0 => next() as u16,
                    1 => [0, u16::MAX][(next() % 2) as usize],
                    2 => 1000,
                    _ => (next() % 64) as u16,
                })
                .collect();
            let mut got = Vec::new();
            normals(&brick, layout, &mut got);
            assert_eq!(got.len(), layout.voxels());
            for k in 0..e {
                for j in 0..e {
                    for i in 0..e {
                        let want = if i < e - 1 && j < e - 1 && k < e - 1 {
                            corner_normal_reference(&brick, layout, i, j, k)
                        } else {
                            [0; 4]
                        };
                        assert_eq!(
                            got[layout.index(i, j, k)],
                            want,
                            "M = {m} corner {i} {j} {k}"
                        );
                    }
                }
            }
        }
    }

    /// Each cell's range read directly from every voxel it spans: the definition the separable
    /// [`cell_ranges`] must equal.
    fn cell_ranges_reference(brick: &[Voxel], layout: BrickLayout) -> Vec<u32> {
        let cells = cells_per_axis(layout.brick_size);
        let e = layout.edge();
        let span = |c: usize| CELL_VOXELS * c..=(CELL_VOXELS * c + CELL_VOXELS + 1).min(e - 1);
        let mut out = Vec::new();
        for cz in 0..cells {
            for cy in 0..cells {
                for cx in 0..cells {
                    let (mut lo, mut hi) = (Voxel::MAX, Voxel::MIN);
                    for z in span(cz) {
                        for y in span(cy) {
                            for x in span(cx) {
                                let v = brick[layout.index(x, y, z)];
                                lo = lo.min(v);
                                hi = hi.max(v);
                            }
                        }
                    }
                    out.push(crate::node::pack_range(lo, hi));
                }
            }
        }
        out
    }

    #[test]
    fn cell_ranges_are_the_ranges_of_every_voxel_each_cell_spans() {
        for m in [4u32, 9, 27, 32] {
            let layout = BrickLayout::new(m);
            let mut next = xorshift(0x5eed_0001u32 ^ m);
            // Random voxels, with rare extremes so that one voxel decides a cell's range.
            let brick: Vec<Voxel> = (0..layout.voxels())
                .map(|_| match next() % 64 {
                    0 => 0,
                    1 => Voxel::MAX,
                    _ => 20_000 + (next() % 20_000) as Voxel,
                })
                .collect();
            let mut got = Vec::new();
            cell_ranges(&brick, layout, &mut got);
            assert_eq!(got, cell_ranges_reference(&brick, layout), "M = {m}");
        }
    }

    #[test]
    fn cell_ranges_bound_every_sample_in_their_cell() {
        let layout = BrickLayout::new(9);
        let e = layout.edge();
        let brick = increasing_brick(layout);
        let mut cells = Vec::new();
        cell_ranges(&brick, layout, &mut cells);
        let per = cells_per_axis(9);
        assert_eq!(cells.len(), per * per * per);
        // Sample densely inside the node region; each value lies in its cell's range.
        let steps = 37;
        for iz in 0..=steps {
            for iy in 0..=steps {
                for ix in 0..=steps {
                    let c = [ix, iy, iz].map(|i| 1.0 + 9.0 * i as f32 / steps as f32);
                    let v = (sample_trilinear(&brick, e, c) * 65535.0).round() as u16;
                    let k = c.map(|x| (((x - 1.0) / CELL_VOXELS as f32) as usize).min(per - 1));
                    let (lo, hi) =
                        crate::node::unpack_range(cells[k[0] + per * (k[1] + per * k[2])]);
                    assert!(lo <= v && v <= hi, "{c:?}: {v} outside [{lo}, {hi}]");
                }
            }
        }
    }

    /// A brick whose voxels increase along every axis, all distinct and as far apart as unorm16 allows:
    /// every box's range is its corner voxels, so a range that misses a voxel its samples read shows at
    /// once.
    fn increasing_brick(layout: BrickLayout) -> Vec<Voxel> {
        let e = layout.edge();
        let apart = Voxel::MAX as usize / layout.voxels();
        (0..layout.voxels())
            .map(|i| {
                let (x, y, z) = (i % e, (i / e) % e, i / (e * e));
                ((x + y * e + z * e * e) * apart) as Voxel
            })
            .collect()
    }

    /// Every point of a child's macro cell (and points 10⁻³ voxels beyond it, far more than rounding), sampled in the parent's
    /// brick at the corresponding coordinates, lies in the cell's footprint range; for N = 2 and M = 32 the
    /// footprint spans four parent voxels per axis, tighter than the six of the parent's own macro cell.
    #[test]
    fn footprint_ranges_bound_the_parent_samples_of_each_child_cell() {
        for (n, m) in [(2u32, 32u32), (2, 8), (3, 9), (3, 10), (4, 6), (2, 9)] {
            let layout = BrickLayout::new(m);
            let e = layout.edge();
            let parent = increasing_brick(layout);
            let per = cells_per_axis(m);
            for child in [[0u8, 0, 0], [1, 0, 1], [(n - 1) as u8, 1, (n - 1) as u8]] {
                let mut ranges = Vec::new();
                footprint_ranges(&parent, layout, n, child, &mut ranges);
                assert_eq!(ranges.len(), per * per * per);
                for k in [
                    [0, 0, 0],
                    [per - 1, 1 % per, per / 2],
                    [1 % per, per - 1, per - 1],
                ] {
                    let (lo, hi) =
                        crate::node::unpack_range(ranges[k[0] + per * (k[1] + per * k[2])]);
                    // Per axis, the cell's child coordinates, a little beyond both faces.
                    let bounds = k.map(|k| {
                        let c0 = 1.0 + (CELL_VOXELS * k) as f32;
                        let c1 = 1.0 + ((CELL_VOXELS * (k + 1)).min(m as usize)) as f32;
                        (c0 - 1e-3, c1 + 1e-3)
                    });
                    let steps: usize = 12;
                    for s in 0..(steps + 1) * (steps + 1) * (steps + 1) {
                        let i = [
                            s % (steps + 1),
                            s / (steps + 1) % (steps + 1),
                            s / (steps + 1).pow(2),
                        ];
                        let c = std::array::from_fn(|a| {
                            let (c0, c1) = bounds[a];
                            let fine = c0 + (c1 - c0) * i[a] as f32 / steps as f32;
                            1.0 + (child[a] as f32 * m as f32 + fine - 1.0) / n as f32
                        });
                        let v = sample_trilinear(&parent, e, c) * 65535.0;
                        assert!(
                            lo as f32 - 1e-2 <= v && v <= hi as f32 + 1e-2,
                            "N={n} M={m} child {child:?} cell {k:?} at {c:?}: {v} outside [{lo}, {hi}]"
                        );
                    }
                }
            }
            if (n, m) == (2, 32) {
                let mut ranges = Vec::new();
                footprint_ranges(&parent, layout, n, [1, 0, 1], &mut ranges);
                // Cell (2, 3, 4) of child (1, 0, 1): parent coordinates from 1 + (32 + 8) / 2 = 21 on x,
                // 1 + 12 / 2 = 7 on y, 1 + (32 + 16) / 2 = 25 on z; four voxels from 20, 6, 24.
                let (lo, hi) = crate::node::unpack_range(ranges[2 + per * (3 + per * 4)]);
                assert_eq!(lo, parent[layout.index(20, 6, 24)]);
                assert_eq!(hi, parent[layout.index(23, 9, 27)]);
            }
        }
    }

    #[test]
    fn quantization_round_trips_within_half_a_step() {
        for i in 0..=1000 {
            let v = i as f32 / 1000.0;
            assert!((dequantize(quantize(v)) - v).abs() <= 0.5 / 65535.0 + 1e-7);
        }
        assert_eq!(quantize(-1.0), 0);
        assert_eq!(quantize(2.0), 65535);
    }

    #[test]
    fn trilinear_reproduces_a_linear_field_exactly_inside_the_region() {
        // A field linear in brick coordinates is reproduced exactly by trilinear interpolation.
        let layout = BrickLayout::new(6);
        let e = layout.edge();
        let f = |x: f32, y: f32, z: f32| (0.02 * x + 0.05 * y + 0.03 * z) * 65535.0 / 2.0;
        let mut brick = vec![0u16; layout.voxels()];
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    brick[layout.index(x, y, z)] =
                        f(x as f32 + 0.5, y as f32 + 0.5, z as f32 + 0.5).round() as u16;
                }
            }
        }
        for &(x, y, z) in &[
            (1.0, 1.0, 1.0),
            (3.3, 4.7, 2.2),
            (7.0, 7.0, 7.0),
            (1.5, 6.99, 4.0),
        ] {
            let got = sample_trilinear(&brick, e, [x, y, z]) * 65535.0;
            assert!((got - f(x, y, z)).abs() < 1.0, "{got} vs {}", f(x, y, z));
        }
        // At a voxel centre the sample is that voxel.
        assert_eq!(
            sample_trilinear(&brick, e, [2.5, 3.5, 4.5]),
            dequantize(brick[layout.index(2, 3, 4)])
        );
        // Far outside, the clamp keeps reads in bounds and returns the corner voxel.
        assert_eq!(
            sample_trilinear(&brick, e, [100.0, -5.0, 100.0]),
            dequantize(brick[layout.index(e - 1, 0, e - 1)])
        );
    }
}
