//! How a store says it wants to be shown: the OME-Zarr `omero` block (one channel: its name, colour and
//! window), which napari, napari-ome-zarr and other viewers read for their contrast limits. The window
//! is the one the user gave `convert`, else robust percentiles of the data, so a CT whose few metal
//! voxels or padding reach far beyond the tissue still opens with a useful contrast.

use crate::error::{Error, Result};
use gigavox::mip::Sample;

/// The percentiles of the data a store's default window spans: robust against a few outliers at
/// either end, and wide enough to show everything else.
pub const WINDOW_PERCENTILES: [f64; 2] = [0.5, 99.5];

/// About this many voxels are kept to estimate the percentiles: every k-th voxel in file order,
/// k fixed by the volume's size, so the estimate is deterministic and memory stays bounded.
const SAMPLE_VOXELS: u64 = 1 << 20;

/// The robust display window of a volume streamed through it once, in any order of slabs.
#[derive(Debug, Clone)]
pub struct DisplayWindow {
    stride: u64,
    /// File-order index of the next voxel to keep, relative to the start of the next slab.
    next: u64,
    kept: Vec<f64>,
}

impl DisplayWindow {
    /// For a volume of `voxels` voxels in all.
    pub fn new(voxels: u64) -> Self {
        let stride = voxels.div_ceil(SAMPLE_VOXELS).max(1);
        Self {
            stride,
            next: 0,
            kept: Vec::with_capacity((voxels / stride + 1) as usize),
        }
    }

    /// Takes the next slab of voxels in file order.
    pub fn observe<T: Sample>(&mut self, slab: &[T]) {
        let len = slab.len() as u64;
        let mut i = self.next;
        while i < len {
            self.kept.push(slab[i as usize].to_f64());
            i += self.stride;
        }
        self.next = i - len;
    }

    /// The [`WINDOW_PERCENTILES`] of the kept voxels (nearest rank); `[0, 0]` for no voxels.
    pub fn percentiles(mut self) -> [f64; 2] {
        if self.kept.is_empty() {
            return [0.0, 0.0];
        }
        self.kept.sort_by(f64::total_cmp);
        let last = self.kept.len() - 1;
        WINDOW_PERCENTILES.map(|p| self.kept[((p / 100.0) * last as f64).round() as usize])
    }
}

/// A window given to `convert` must be two finite values, low below high.
pub fn check_window(window: [f64; 2]) -> Result<()> {
    let [lo, hi] = window;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(Error::BadOptions(format!(
            "the window must be two finite values LO,HI with LO < HI, got {lo},{hi}"
        )));
    }
    Ok(())
}

/// The OME-Zarr `omero` block of a one-channel store: the channel named `name`, white, its window
/// `[start, end]` inside the data's range `[min, max]` (widened to hold the window, which viewers
/// expect).
pub fn omero_attrs(name: &str, data_range: [f64; 2], window: [f64; 2]) -> serde_json::Value {
    let [start, end] = window;
    let min = data_range[0].min(start);
    let max = data_range[1].max(end);
    serde_json::json!({
        "channels": [{
            "label": name,
            "color": "FFFFFF",
            "active": true,
            "coefficient": 1,
            "family": "linear",
            "inverted": false,
            "window": {"min": min, "max": max, "start": start, "end": end},
        }],
        "rdefs": {"model": "greyscale", "defaultT": 0, "defaultZ": 0},
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_ramp_streamed_in_uneven_slabs() {
        // 0..10000 in file order: the 0.5th and 99.5th percentiles are 50 and 9949 (nearest rank of
        // 10000 values), whatever the slabs.
        let values: Vec<u16> = (0..10_000).collect();
        for slab in [1, 7, 333, 10_000] {
            let mut w = DisplayWindow::new(values.len() as u64);
            for chunk in values.chunks(slab) {
                w.observe(chunk);
            }
            assert_eq!(w.percentiles(), [50.0, 9949.0], "slab {slab}");
        }
    }

    #[test]
    fn a_large_volume_is_sampled_with_a_stride_that_keeps_the_file_order_phase() {
        // 4·2^20 voxels: every 4th is kept; slabs whose length is no multiple of 4 must keep the phase.
        let n = 4u64 << 20;
        let mut w = DisplayWindow::new(n);
        assert_eq!(w.stride, 4);
        let mut start = 0u64;
        for len in std::iter::repeat([1001u64, 3, 77_777]).flatten() {
            if start >= n {
                break;
            }
            let len = len.min(n - start);
            let slab: Vec<f32> = (start..start + len).map(|i| i as f32).collect();
            w.observe(&slab);
            start += len;
        }
        assert_eq!(w.kept.len(), 1 << 20);
        assert!(w.kept.iter().all(|&v| v as u64 % 4 == 0));
    }

    #[test]
    fn outliers_leave_the_window_but_stay_in_its_range() {
        let mut v = vec![100i16; 10_000];
        v[17] = -2000;
        v[4242] = 30_000;
        for (i, x) in v.iter_mut().enumerate().skip(1000).take(8000) {
            *x = 100 + (i % 900) as i16;
        }
        let mut w = DisplayWindow::new(v.len() as u64);
        w.observe(&v);
        let [lo, hi] = w.percentiles();
        assert!(
            (100.0..200.0).contains(&lo) && (900.0..1000.0).contains(&hi),
            "{lo} {hi}"
        );
        let o = omero_attrs("ct", [-2000.0, 30_000.0], [lo, hi]);
        let win = &o["channels"][0]["window"];
        assert_eq!(win["min"], -2000.0);
        assert_eq!(win["max"], 30_000.0);
        assert_eq!(win["start"], lo);
        assert!(check_window([1.0, 1.0]).is_err() && check_window([f64::NAN, 2.0]).is_err());
    }
}
