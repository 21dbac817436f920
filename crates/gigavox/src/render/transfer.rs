//! Transfer functions: control points `[value, r, g, b, extinction]`, named presets, and the
//! pre-integration tables both backends sample.
//!
//! Classification is *post-classification*: rays interpolate the scalar, then classify. Between two samples
//! `x_f` (front) and `x_b` (back) a distance `Δ` apart, the scalar is taken to vary linearly, and the
//! segment is integrated in closed form from two cumulative tables (the "integral function" form of
//! pre-integration, Engel et al. 2001; Lum et al. 2004):
//!
//! ```text
//!   S(x) = ∫₀ˣ σ(s) ds          K(x) = ∫₀ˣ σ(s)·c(s) ds
//!   τ = Δ · (S(x_b) − S(x_f)) / (x_b − x_f)        optical depth of the segment (exact for linear x)
//!   c = (K(x_b) − K(x_f)) / (S(x_b) − S(x_f))       extinction-weighted mean colour
//!   α = 1 − exp(−τ)
//! ```
//!
//! Because the tables do not depend on `Δ`, the step may change along a ray (it follows the level of
//! detail) and a thin feature whose value lies between two samples still contributes. When `x_b ≈ x_f` the
//! point values `σ(x)`, `c(x)` are used, which makes a homogeneous region exact: `α = 1 − exp(−σΔ)`.

use glam::Vec4;
use thiserror::Error;

/// Entries of the lookup tables over `[0,1]`.
pub const TABLE_SIZE: usize = 4096;

#[derive(Debug, Error)]
pub enum TransferError {
    #[error("cannot read transfer function file {path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "transfer function {origin} is not valid JSON of the form {{\"points\": [[v, r, g, b, extinction], ...]}}: {reason}"
    )]
    Json { origin: String, reason: String },
    #[error("transfer function needs at least one control point")]
    NoPoints,
    #[error("control point {index} {point:?}: {reason}")]
    BadPoint {
        index: usize,
        point: [f32; 5],
        reason: &'static str,
    },
    #[error("unknown transfer function preset {0:?} (presets: {presets})", presets = PRESETS.join(", "))]
    UnknownPreset(String),
    #[error("{0:?} is neither a preset ({presets}) nor a readable file", presets = PRESETS.join(", "))]
    NeitherPresetNorFile(String),
    #[error("window {lo},{hi} is empty: lo must be below hi")]
    EmptyWindow { lo: f64, hi: f64 },
}

/// One control point: normalised value in `[0,1]`, colour in `[0,1]³`, extinction ≥ 0 per world unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlPoint {
    pub value: f32,
    pub rgb: [f32; 3],
    pub extinction: f32,
}

/// A piecewise-linear transfer function.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    points: Vec<ControlPoint>,
}

/// Names accepted by [`TransferFunction::preset`].
pub const PRESETS: &[&str] = &["grayscale", "sponge", "cloud", "bone", "fire", "slab"];

#[derive(serde::Deserialize)]
struct TfFile {
    points: Vec<[f32; 5]>,
}

impl TransferFunction {
    /// Validates and sorts control points.
    pub fn new(points: Vec<ControlPoint>) -> Result<Self, TransferError> {
        if points.is_empty() {
            return Err(TransferError::NoPoints);
        }
        for (index, p) in points.iter().enumerate() {
            let as_array = [p.value, p.rgb[0], p.rgb[1], p.rgb[2], p.extinction];
            let bad = |reason| {
                Err(TransferError::BadPoint {
                    index,
                    point: as_array,
                    reason,
                })
            };
            if as_array.iter().any(|v| !v.is_finite()) {
                return bad("values must be finite");
            }
            if !(0.0..=1.0).contains(&p.value) {
                return bad("value must be in [0, 1]");
            }
            if p.rgb.iter().any(|c| !(0.0..=1.0).contains(c)) {
                return bad("colour channels must be in [0, 1]");
            }
            if p.extinction < 0.0 {
                return bad("extinction must be ≥ 0");
            }
        }
        let mut points = points;
        points.sort_by(|a, b| a.value.total_cmp(&b.value));
        Ok(Self { points })
    }

    /// Parses `{"points": [[v, r, g, b, extinction], ...]}`; `origin` names the source in errors.
    pub fn from_json(text: &str, origin: &str) -> Result<Self, TransferError> {
        let file: TfFile = serde_json::from_str(text).map_err(|e| TransferError::Json {
            origin: origin.to_string(),
            reason: e.to_string(),
        })?;
        Self::new(
            file.points
                .into_iter()
                .map(|[value, r, g, b, extinction]| ControlPoint {
                    value,
                    rgb: [r, g, b],
                    extinction,
                })
                .collect(),
        )
    }

    pub fn from_file(path: &std::path::Path) -> Result<Self, TransferError> {
        let text = std::fs::read_to_string(path).map_err(|source| TransferError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// What a user names with `spec` (`--tf`, `Renderer.render(tf=...)`): a preset, scaled by
    /// `scene_size` as [`TransferFunction::preset`] does, or else a JSON file.
    pub fn named(spec: &str, scene_size: f32) -> Result<Self, TransferError> {
        if PRESETS.contains(&spec) {
            Self::preset(spec, scene_size)
        } else if std::path::Path::new(spec).is_file() {
            Self::from_file(std::path::Path::new(spec))
        } else {
            Err(TransferError::NeitherPresetNorFile(spec.to_string()))
        }
    }

    /// A named preset. Preset extinctions are given per `1/scene_size` — `scene_size` is the volume's largest
    /// world extent — so a preset looks alike on a unit-cube fractal and on a 170 mm CT scan.
    pub fn preset(name: &str, scene_size: f32) -> Result<Self, TransferError> {
        let k = 1.0 / scene_size.max(f32::MIN_POSITIVE);
        let p = |value: f32, r: f32, g: f32, b: f32, e: f32| ControlPoint {
            value,
            rgb: [r, g, b],
            extinction: e * k,
        };
        let points = match name {
            "grayscale" => vec![p(0.0, 0.0, 0.0, 0.0, 0.0), p(1.0, 1.0, 1.0, 1.0, 40.0)],
            // Extinction proportional to the sponge's density: its mip levels are exact box filters of the
            // solid, so a linear σ keeps every level's optical depth equal to the full-detail one.
            "sponge" => vec![
                p(0.0, 0.9, 0.55, 0.2, 0.0),
                p(0.5, 0.95, 0.8, 0.45, 1000.0),
                p(1.0, 1.0, 0.97, 0.9, 2000.0),
            ],
            "cloud" => vec![
                p(0.0, 1.0, 1.0, 1.0, 0.0),
                p(0.05, 0.75, 0.8, 0.9, 2.0),
                p(1.0, 1.0, 1.0, 1.0, 120.0),
            ],
            "bone" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(0.3, 0.0, 0.0, 0.0, 0.0),
                p(0.45, 0.85, 0.45, 0.3, 20.0),
                p(0.7, 1.0, 0.95, 0.85, 400.0),
                p(1.0, 1.0, 1.0, 1.0, 800.0),
            ],
            "fire" => vec![
                p(0.0, 0.0, 0.0, 0.0, 0.0),
                p(0.3, 0.8, 0.1, 0.0, 10.0),
                p(0.7, 1.0, 0.7, 0.1, 60.0),
                p(1.0, 1.0, 1.0, 0.8, 150.0),
            ],
            // Linear σ: the physics tests rely on σ(x) = x·σ₁.
            "slab" => vec![p(0.0, 1.0, 1.0, 1.0, 0.0), p(1.0, 1.0, 1.0, 1.0, 1.0)],
            other => return Err(TransferError::UnknownPreset(other.to_string())),
        };
        Self::new(points)
    }

    pub fn points(&self) -> &[ControlPoint] {
        &self.points
    }

    /// Colour and extinction at normalised value `x` (clamped to the end points outside them).
    pub fn eval(&self, x: f32) -> ([f32; 3], f32) {
        let pts = &self.points;
        let first = pts[0];
        let last = pts[pts.len() - 1];
        if x <= first.value {
            return (first.rgb, first.extinction);
        }
        if x >= last.value {
            return (last.rgb, last.extinction);
        }
        let i = pts.partition_point(|p| p.value <= x);
        let (a, b) = (pts[i - 1], pts[i]);
        let f = if b.value > a.value {
            (x - a.value) / (b.value - a.value)
        } else {
            1.0
        };
        let lerp = |u: f32, v: f32| u + (v - u) * f;
        (
            [
                lerp(a.rgb[0], b.rgb[0]),
                lerp(a.rgb[1], b.rgb[1]),
                lerp(a.rgb[2], b.rgb[2]),
            ],
            lerp(a.extinction, b.extinction),
        )
    }
}

/// Maps normalised voxel values to transfer-function coordinates: `x = clamp(scale·v + offset, 0, 1)`,
/// from a window `[lo, hi]` in the data's own units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub scale: f32,
    pub offset: f32,
}

impl Window {
    /// `value_range` is what normalised 0 and 1 stand for; `[lo, hi]` is the window in the same units.
    pub fn new(value_range: [f64; 2], lo: f64, hi: f64) -> Result<Self, TransferError> {
        if hi <= lo || hi.is_nan() || lo.is_nan() {
            return Err(TransferError::EmptyWindow { lo, hi });
        }
        let [r0, r1] = value_range;
        // data = r0 + v·(r1 − r0);  x = (data − lo) / (hi − lo)
        let scale = (r1 - r0) / (hi - lo);
        let offset = (r0 - lo) / (hi - lo);
        Ok(Self {
            scale: scale as f32,
            offset: offset as f32,
        })
    }

    pub const IDENTITY: Window = Window {
        scale: 1.0,
        offset: 0.0,
    };

    #[inline]
    pub fn apply(&self, v: f32) -> f32 {
        (v * self.scale + self.offset).clamp(0.0, 1.0)
    }

    /// A packed unorm16 value range ([`crate::node::pack_range`]: of a node or a macro cell) windowed.
    #[inline(always)]
    pub fn range(&self, packed: u32) -> (f32, f32) {
        let (lo, hi) = crate::node::unpack_range(packed);
        (
            self.apply(lo as f32 / 65535.0),
            self.apply(hi as f32 / 65535.0),
        )
    }
}

/// The tables rays sample: point values and cumulative integrals over `TABLE_SIZE` evenly spaced `x`.
/// Both are `[r, g, b, σ]`-shaped `Vec4`s so one lerp fetches a whole entry (the GPU uploads both into
/// its one `tf` storage buffer).
#[derive(Debug, Clone)]
pub struct TfTables {
    /// `(c, σ)`: colour and extinction at `x_i`. Fixed-size, so look-ups at indices clamped below
    /// `TABLE_SIZE` carry no bounds check.
    pub point: Box<[Vec4; TABLE_SIZE]>,
    /// `(K_r, K_g, K_b, S)` at `x_i`: cumulative integrals of `σ·c` and `σ` from 0.
    pub integral: Box<[Vec4; TABLE_SIZE]>,
    /// For each entry `i`, the first entry `j ≥ i` with `σ_j > 0` (`TABLE_SIZE` if none): transparency
    /// of a range of entries in one lookup.
    next_opaque: Vec<u32>,
}

/// Result of integrating one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub rgb: [f32; 3],
    pub alpha: f32,
}

impl TfTables {
    pub fn new(tf: &TransferFunction) -> Self {
        let last = (TABLE_SIZE - 1) as f32;
        let point: Vec<Vec4> = (0..TABLE_SIZE)
            .map(|i| {
                let (c, s) = tf.eval(i as f32 / last);
                Vec4::new(c[0], c[1], c[2], s)
            })
            .collect();
        let mut integral = Vec::with_capacity(TABLE_SIZE);
        let mut acc = glam::DVec4::ZERO;
        integral.push(Vec4::ZERO);
        let dx = 1.0 / last as f64;
        let weighted = |p: Vec4| {
            glam::DVec4::new(
                p.x as f64 * p.w as f64,
                p.y as f64 * p.w as f64,
                p.z as f64 * p.w as f64,
                p.w as f64,
            )
        };
        for i in 1..TABLE_SIZE {
            acc += (weighted(point[i - 1]) + weighted(point[i])) * (0.5 * dx);
            integral.push(acc.as_vec4());
        }
        let mut next_opaque = vec![TABLE_SIZE as u32; TABLE_SIZE + 1];
        for i in (0..TABLE_SIZE).rev() {
            next_opaque[i] = if point[i].w > 0.0 {
                i as u32
            } else {
                next_opaque[i + 1]
            };
        }
        next_opaque.truncate(TABLE_SIZE);
        let fixed = |table: Vec<Vec4>| -> Box<[Vec4; TABLE_SIZE]> {
            table
                .into_boxed_slice()
                .try_into()
                .unwrap_or_else(|_| unreachable!("both tables have TABLE_SIZE entries"))
        };
        Self {
            point: fixed(point),
            integral: fixed(integral),
            next_opaque,
        }
    }

    #[inline]
    fn lerp_table(table: &[Vec4; TABLE_SIZE], x: f32) -> Vec4 {
        let p = x.clamp(0.0, 1.0) * (TABLE_SIZE - 1) as f32;
        let i = crate::float_index::trunc_index(p).min(TABLE_SIZE - 2);
        let f = p - i as f32;
        table[i].lerp(table[i + 1], f)
    }

    /// The same tables (two transfer functions that render alike), compared entry by entry.
    pub fn same_tables(&self, other: &TfTables) -> bool {
        self.point == other.point && self.integral == other.integral
    }

    /// `(c, σ)` at `x`.
    #[inline]
    pub fn point_at(&self, x: f32) -> Vec4 {
        Self::lerp_table(&self.point, x)
    }

    /// `(K, S)` at `x`. Rays keep the previous sample's value so each sample costs one lookup.
    #[inline]
    pub fn integral_at(&self, x: f32) -> Vec4 {
        Self::lerp_table(&self.integral, x)
    }

    /// Integrates the segment from `x_f` to `x_b` of world length `length`, given their integral entries.
    #[inline]
    pub fn segment(&self, x_f: f32, i_f: Vec4, x_b: f32, i_b: Vec4, length: f32) -> Segment {
        let dx = x_b - x_f;
        // Below half a table cell the difference quotient is noise; use the point value at the midpoint.
        if dx.abs() < 0.5 / (TABLE_SIZE - 1) as f32 {
            let p = self.point_at(0.5 * (x_f + x_b));
            // σ = 0 gives 1 − e⁰ = 0 exactly: no exponential for the transparent samples most rays
            // spend most of their samples in.
            let alpha = if p.w == 0.0 {
                0.0
            } else {
                1.0 - (-p.w * length).exp()
            };
            return Segment {
                rgb: [p.x, p.y, p.z],
                alpha,
            };
        }
        let d = i_b - i_f;
        if d.w.abs() <= f32::MIN_POSITIVE {
            return Segment {
                rgb: [0.0; 3],
                alpha: 0.0,
            };
        }
        let tau = (length * d.w / dx).max(0.0);
        let alpha = 1.0 - (-tau).exp();
        let inv = 1.0 / d.w;
        Segment {
            rgb: [
                (d.x * inv).clamp(0.0, 1.0),
                (d.y * inv).clamp(0.0, 1.0),
                (d.z * inv).clamp(0.0, 1.0),
            ],
            alpha,
        }
    }

    /// True when σ is zero over all of `[x_lo, x_hi]` (to table resolution): a region whose values all lie
    /// in it is invisible and rays skip it without sampling.
    #[inline]
    pub fn is_transparent(&self, x_lo: f32, x_hi: f32) -> bool {
        self.is_transparent_entries(Self::entry_range(x_lo, x_hi))
    }

    /// The table entries `[⌊x_lo·(T−1)⌋, ⌈x_hi·(T−1)⌉]` (clamped to the table) that decide whether
    /// `[x_lo, x_hi]` is transparent. Both ends are monotone in `x`, so the entry range of a union of
    /// ranges is the union (min, max) of their entry ranges, exactly: ranges converted once can be
    /// merged without going back to `x`.
    #[inline]
    pub fn entry_range(x_lo: f32, x_hi: f32) -> EntryRange {
        let last = (TABLE_SIZE - 1) as f32;
        let (lo, hi) = crate::float_index::floor_ceil_index(
            x_lo.clamp(0.0, 1.0) * last,
            x_hi.clamp(0.0, 1.0) * last,
        );
        EntryRange {
            lo: lo.min(TABLE_SIZE - 1) as u16,
            hi: hi.min(TABLE_SIZE - 1) as u16,
        }
    }

    /// [`Self::is_transparent`] of the values an [`EntryRange`] stands for.
    #[inline]
    pub fn is_transparent_entries(&self, r: EntryRange) -> bool {
        // Every σ sample in [lo, hi] is 0 (equivalently: S is flat there and σ vanishes at both ends, the
        // form the GPU evaluates from the integral table).
        self.next_opaque[r.lo as usize] > r.hi as u32
    }
}

/// A value range as the transfer-function table entries that decide its transparency
/// ([`TfTables::entry_range`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EntryRange {
    pub lo: u16,
    pub hi: u16,
}

impl EntryRange {
    /// The entry range of the union of the two value ranges.
    #[inline]
    pub fn union(self, other: EntryRange) -> EntryRange {
        EntryRange {
            lo: self.lo.min(other.lo),
            hi: self.hi.max(other.hi),
        }
    }

    /// Packed in one word (`lo | hi << 16`), for tables of them.
    #[inline]
    pub fn pack(self) -> u32 {
        self.lo as u32 | (self.hi as u32) << 16
    }

    #[inline]
    pub fn unpack(bits: u32) -> EntryRange {
        EntryRange {
            lo: bits as u16,
            hi: (bits >> 16) as u16,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear(sigma: f32) -> TransferFunction {
        TransferFunction::new(vec![
            ControlPoint {
                value: 0.0,
                rgb: [1.0, 0.0, 0.0],
                extinction: 0.0,
            },
            ControlPoint {
                value: 1.0,
                rgb: [1.0, 0.0, 0.0],
                extinction: sigma,
            },
        ])
        .unwrap()
    }

    #[test]
    fn homogeneous_segment_is_beer_lambert() {
        let t = TfTables::new(&linear(3.0));
        let x = 0.4;
        let s = t.segment(x, t.integral_at(x), x, t.integral_at(x), 0.7);
        assert!((s.alpha - (1.0 - (-3.0f32 * 0.4 * 0.7).exp())).abs() < 1e-5);
    }

    #[test]
    fn linear_ramp_integrates_the_mean_extinction() {
        // σ(x) = 3x, x from 0.2 to 0.8 over length 2: τ = 2 · mean(σ) = 2 · 1.5 = 3.
        let t = TfTables::new(&linear(3.0));
        let s = t.segment(0.2, t.integral_at(0.2), 0.8, t.integral_at(0.8), 2.0);
        assert!(
            (s.alpha - (1.0 - (-3.0f32).exp())).abs() < 1e-4,
            "{}",
            s.alpha
        );
        assert!((s.rgb[0] - 1.0).abs() < 1e-4 && s.rgb[1].abs() < 1e-6);
        // Splitting the segment composites to the same opacity.
        let m = 0.5;
        let a = t.segment(0.2, t.integral_at(0.2), m, t.integral_at(m), 1.0);
        let b = t.segment(m, t.integral_at(m), 0.8, t.integral_at(0.8), 1.0);
        let combined = 1.0 - (1.0 - a.alpha) * (1.0 - b.alpha);
        assert!((combined - s.alpha).abs() < 1e-4);
    }

    #[test]
    fn thin_peak_between_samples_is_not_missed() {
        let tf = TransferFunction::new(vec![
            ControlPoint {
                value: 0.0,
                rgb: [0.0; 3],
                extinction: 0.0,
            },
            ControlPoint {
                value: 0.49,
                rgb: [0.0; 3],
                extinction: 0.0,
            },
            ControlPoint {
                value: 0.5,
                rgb: [1.0; 3],
                extinction: 100.0,
            },
            ControlPoint {
                value: 0.51,
                rgb: [0.0; 3],
                extinction: 0.0,
            },
            ControlPoint {
                value: 1.0,
                rgb: [0.0; 3],
                extinction: 0.0,
            },
        ])
        .unwrap();
        let t = TfTables::new(&tf);
        // Both samples are transparent, but the value sweeps through the peak between them.
        let s = t.segment(0.3, t.integral_at(0.3), 0.7, t.integral_at(0.7), 1.0);
        assert!(s.alpha > 0.9, "{}", s.alpha);
        assert!(t.is_transparent(0.0, 0.45));
        assert!(!t.is_transparent(0.45, 0.55));
    }

    #[test]
    fn json_presets_and_errors() {
        let tf = TransferFunction::from_json(
            r#"{"points": [[1.0, 1,1,1, 0.05], [0.0, 0,0,0, 0.0]]}"#,
            "x",
        )
        .unwrap();
        assert_eq!(tf.points()[0].value, 0.0); // sorted
        assert!(TransferFunction::from_json("{", "x").is_err());
        assert!(TransferFunction::from_json(r#"{"points": []}"#, "x").is_err());
        assert!(TransferFunction::from_json(r#"{"points": [[0.5, 2,0,0, 1]]}"#, "x").is_err());
        assert!(TransferFunction::from_json(r#"{"points": [[0.5, 0,0,0, -1]]}"#, "x").is_err());
        for name in PRESETS {
            TransferFunction::preset(name, 1.0).unwrap();
        }
        assert!(TransferFunction::preset("nope", 1.0).is_err());
    }

    #[test]
    fn window_maps_data_units() {
        // i16 range; window 0..4000 → data 2000 at x = 0.5.
        let w = Window::new([-32768.0, 32767.0], 0.0, 4000.0).unwrap();
        let v = (2000.0 + 32768.0) / 65535.0;
        assert!((w.apply(v) - 0.5).abs() < 1e-4);
        assert!(Window::new([0.0, 1.0], 1.0, 1.0).is_err());
    }
}
