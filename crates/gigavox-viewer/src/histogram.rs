//! The transfer-function editor's histogram: how often each value occurs, so a user places control points
//! where the data is.
//!
//! The sample is the volume's two coarsest levels (the root's brick and its children's), produced once
//! when the viewer opens: at most `(1 + N³)·M³` voxels, cheap for any source (a store reads a handful of
//! chunks), and because every coarse voxel is the mean of the finest voxels under it, the shape of the
//! distribution is the data's at the coarse level's resolution. Constant children count with their
//! voxels; padding beyond the volume's real extent (the tree cube is larger) is left out. Values are
//! binned in transfer-function coordinates under the current window; values outside the window are not
//! counted (they would pile up at the ends).

use gigavox::brick::{BrickLayout, dequantize};
use gigavox::producer::{Content, Producer};
use gigavox::render::transfer::Window;
use gigavox::tree::NodeKey;

/// Normalised values (`[0, 1]`, as bricks store them) with how many voxels each stands for.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct ValueSample {
    values: Vec<(f32, u32)>,
}

impl ValueSample {
    /// The root's brick and its children's, inside the volume's real extent. A producer error leaves
    /// the sample without that brick (the histogram is a guide, the renderer reports errors itself).
    pub fn of(producer: &dyn Producer) -> Self {
        let info = producer.info();
        let tree = info.tree;
        let m = tree.brick_size as usize;
        let layout = BrickLayout::new(tree.brick_size);
        // Fraction of the tree cube the real volume covers, per axis.
        let covered = (info.world_extent() / info.tree_extent()).to_array();
        let mut sample = Self::default();
        let mut brick = vec![0; layout.voxels()];
        let mut nodes = vec![NodeKey::ROOT];
        if tree.depth > 1 {
            let n = tree.n;
            nodes.extend((0..n * n * n).map(|c| NodeKey::ROOT.child(n, c)));
        }
        for key in nodes {
            let Ok(class) = producer.classify(key) else {
                continue;
            };
            let size = 1.0 / tree.n.pow(key.level) as f32;
            let lo = key.coords().map(|c| c as f32 * size);
            // Voxel i of the node (0-based, without the border) lies inside along `axis`.
            let inside = |axis: usize, i: usize| {
                lo[axis] + (i as f32 + 0.5) / m as f32 * size < covered[axis]
            };
            let counts = [0, 1, 2].map(|a| (0..m).filter(|&i| inside(a, i)).count() as u32);
            if counts.contains(&0) {
                continue;
            }
            match class.content {
                Content::Empty => sample.values.push((0.0, counts.iter().product())),
                Content::Constant(v) => sample.values.push((v, counts.iter().product())),
                Content::Data { .. } => {
                    if producer.produce_brick(key, &mut brick).is_err() {
                        continue;
                    }
                    for z in (0..m).filter(|&z| inside(2, z)) {
                        for y in (0..m).filter(|&y| inside(1, y)) {
                            for x in (0..m).filter(|&x| inside(0, x)) {
                                let v = dequantize(brick[layout.index(x + 1, y + 1, z + 1)]);
                                sample.values.push((v, 1));
                            }
                        }
                    }
                }
            }
        }
        sample
    }

    /// Voxel counts in `bins` equal bins of the transfer-function coordinate `[0, 1]` under `window`.
    pub fn histogram(&self, window: &Window, bins: usize) -> Vec<u64> {
        let mut counts = vec![0u64; bins];
        if bins == 0 {
            return counts;
        }
        for &(v, weight) in &self.values {
            // The window without its clamp: values outside it are not counted.
            let x = v * window.scale + window.offset;
            if (0.0..=1.0).contains(&x) {
                counts[((x * bins as f32) as usize).min(bins - 1)] += u64::from(weight);
            }
        }
        counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};

    /// A 16×16×8 u16 volume whose value is its x index times 4096: 16 values, equally often.
    fn ramp() -> DenseProducer {
        let mut v = Vec::new();
        for _z in 0..8 {
            for _y in 0..16 {
                for x in 0..16u16 {
                    v.push(x * 4096);
                }
            }
        }
        let volume = DenseVolume::new(DenseData::U16(v), [16, 16, 8], [1.0; 3]).unwrap();
        DenseProducer::new(volume, 2, 8).unwrap()
    }

    #[test]
    fn counts_the_real_volume_and_only_values_inside_the_window() {
        let p = ramp();
        let sample = ValueSample::of(&p);
        let range = p.info().value_range;
        let full = Window::new(range, range[0], range[1]).unwrap();
        let h = sample.histogram(&full, 4);
        // The root brick (8³ voxels over the 16³ cube, half of it padding in z) and its children: the
        // padding is left out, so every bin counts the same number of voxels.
        let total: u64 = h.iter().sum();
        assert_eq!(total, (8 * 8 * 4) + 4 * (8 * 8 * 8), "{h:?}");
        assert!(h.iter().all(|&c| c == total / 4), "{h:?}");
        // A window over the lower half of the values: only those are counted, spread over all bins.
        let lower = Window::new(range, range[0], range[0] + (range[1] - range[0]) * 0.5).unwrap();
        let h = sample.histogram(&lower, 4);
        assert!(
            h.iter().sum::<u64>() < total && h.iter().all(|&c| c > 0),
            "{h:?}"
        );
    }
}
