//! Shared helpers of the integration tests: sessions, views and image comparison.
#![allow(dead_code)]

use std::sync::Arc;

use gigavox::backend::CpuBackend;
use gigavox::brick::{BrickLayout, dequantize};
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::dense::VoxelGrid;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::{Session, StillResult};
use gigavox::tree::NodeKey;

pub fn session(
    producer: Arc<dyn Producer>,
    budget: PoolBudget,
    config: CacheConfig,
) -> Session<CpuBackend> {
    let info = producer.info().clone();
    let layout = PoolLayout::new(&info.tree, budget, gigavox::pool::CPU_MAX_TEXTURE_EDGE)
        .expect("test pool layout");
    Session::new(producer, CpuBackend::new(info, layout), config).expect("session starts")
}

/// A session whose brick pool has `slots` slots, or at most `slots/1024` more (a flat grid: the CPU
/// backend has no texture limit, and slot coordinates have 10 bits per axis).
pub fn session_with_slots(
    producer: Arc<dyn Producer>,
    slots: u32,
    config: CacheConfig,
) -> Session<CpuBackend> {
    let info = producer.info().clone();
    let mut layout = PoolLayout::new(&info.tree, BIG, gigavox::pool::CPU_MAX_TEXTURE_EDGE)
        .expect("test pool layout");
    let rows = slots.div_ceil(1024);
    layout.slot_grid = [slots.div_ceil(rows), rows, 1];
    Session::new(producer, CpuBackend::new(info, layout), config).expect("session starts")
}

pub const BIG: PoolBudget = PoolBudget {
    node_pool_bytes: 32 << 20,
    brick_pool_bytes: 512 << 20,
};

pub fn view_of(
    producer: &dyn Producer,
    width: u32,
    height: u32,
    tf: &TransferFunction,
    settings: RenderSettings,
) -> View {
    let extent = producer.info().world_extent();
    View {
        camera: Camera::framing(extent),
        width,
        height,
        tf: Arc::new(TfTables::new(tf)),
        window: Window::IDENTITY,
        settings,
    }
}

pub fn settings(lod_bias: f32, shading: Shading) -> RenderSettings {
    RenderSettings {
        lod_bias,
        shading,
        ..Default::default()
    }
}

pub fn ortho(mut view: View) -> View {
    let w = (view.camera.eye - view.camera.target).length() * 0.5;
    view.camera.projection = Projection::Orthographic { width: w };
    view
}

pub fn converge(producer: Arc<dyn Producer>, view: &View, budget: PoolBudget) -> StillResult {
    let mut s = session(producer, budget, CacheConfig::default());
    s.render_still(view, 200, |_| {}).expect("renders")
}

/// Per-channel 8-bit differences: (fraction of channels within `tol`, largest difference).
pub fn compare(a: &Image, b: &Image, tol: u8) -> (f64, u8) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    a.compare_rgba8(b, tol)
}

/// Fraction of pixels (not channels) whose every channel is within `tol`.
pub fn pixels_within(a: &Image, b: &Image, tol: u8) -> f64 {
    let (pa, pb) = (a.to_rgba8(), b.to_rgba8());
    let ok = pa
        .chunks(4)
        .zip(pb.chunks(4))
        .filter(|(x, y)| x.iter().zip(y.iter()).all(|(p, q)| p.abs_diff(*q) <= tol))
        .count();
    ok as f64 / (pa.len() / 4) as f64
}

/// The finest level of any producer assembled into a dense grid, brick by brick (the oracle's input),
/// with the producer's normals at every voxel corner when they are its own (not derived from the voxels:
/// then the oracle derives them itself, independently).
pub struct FinestGrid {
    pub dims: [u64; 3],
    pub spacing: [f64; 3],
    pub values: Vec<f32>,
    /// `(dims + 1)` corners per axis, x fastest.
    pub normals: Option<Vec<gigavox::brick::Normal>>,
}

impl FinestGrid {
    pub fn of(producer: &dyn Producer) -> Self {
        let info = producer.info();
        let tree = info.tree;
        let m = tree.brick_size as u64;
        let layout = BrickLayout::new(tree.brick_size);
        let dims = info.dims;
        let mut values = vec![0.0f32; (dims[0] * dims[1] * dims[2]) as usize];
        let level = tree.finest_level();
        let nodes: Vec<u64> = dims.iter().map(|d| d.div_ceil(m)).collect();
        let mut brick = vec![0u16; layout.voxels()];
        let corners = dims.map(|d| d + 1);
        let mut normals = vec![[0i8; 4]; (corners[0] * corners[1] * corners[2]) as usize];
        let mut brick_normals = Vec::new();
        let mut derived = Vec::new();
        let mut own_normals = false;
        for nz in 0..nodes[2] {
            for ny in 0..nodes[1] {
                for nx in 0..nodes[0] {
                    let key = NodeKey::new(level, nx as u32, ny as u32, nz as u32);
                    let class = producer.classify(key).expect("classify");
                    match class.constant_value() {
                        Some(v) => brick.fill(gigavox::brick::quantize(v)),
                        None => producer.produce_brick(key, &mut brick).expect("brick"),
                    }
                    producer
                        .produce_normals(key, &brick, &mut brick_normals)
                        .expect("normals");
                    gigavox::brick::normals(&brick, layout, &mut derived);
                    own_normals |= derived != brick_normals;
                    for z in 0..=m {
                        for y in 0..=m {
                            for x in 0..=m {
                                let c = [nx * m + x, ny * m + y, nz * m + z];
                                if c[0] < corners[0] && c[1] < corners[1] && c[2] < corners[2] {
                                    let i =
                                        (c[0] + corners[0] * (c[1] + corners[1] * c[2])) as usize;
                                    normals[i] = brick_normals
                                        [layout.index(x as usize, y as usize, z as usize)];
                                }
                            }
                        }
                    }
                    for z in 0..m {
                        for y in 0..m {
                            for x in 0..m {
                                let g = [nx * m + x, ny * m + y, nz * m + z];
                                if g[0] < dims[0] && g[1] < dims[1] && g[2] < dims[2] {
                                    let i = (g[0] + dims[0] * (g[1] + dims[1] * g[2])) as usize;
                                    values[i] = dequantize(
                                        brick[layout.index(
                                            x as usize + 1,
                                            y as usize + 1,
                                            z as usize + 1,
                                        )],
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
        Self {
            dims,
            spacing: info.spacing,
            values,
            normals: own_normals.then_some(normals),
        }
    }
}

impl VoxelGrid for FinestGrid {
    fn dims(&self) -> [u64; 3] {
        self.dims
    }
    fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
    fn voxel(&self, x: u64, y: u64, z: u64) -> f32 {
        self.values[(x + self.dims[0] * (y + self.dims[1] * z)) as usize]
    }
    fn corner_normal(&self, c: [u64; 3]) -> Option<gigavox::brick::Normal> {
        let (cx, cy) = (self.dims[0] + 1, self.dims[1] + 1);
        self.normals
            .as_ref()
            .map(|n| n[(c[0] + cx * (c[1] + cy * c[2])) as usize])
    }
}
