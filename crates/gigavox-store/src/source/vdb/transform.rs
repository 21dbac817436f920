//! A grid's transform: the map from index space (integer coordinates at voxel centres) to world space.
//!
//! gigavox places volumes on an axis-aligned grid, so only maps that are a per-axis scale and a
//! translation are read: `UniformScaleMap`, `ScaleMap`, `UniformScaleTranslateMap`,
//! `ScaleTranslateMap`, `TranslationMap`, and `AffineMap`/`UnitaryMap` whose linear part is diagonal.
//! Rotation, shear, mirroring (a negative scale) and frustum maps are refused with an
//! [`crate::Error::Unsupported`]. Invariant of a returned [`Placement`]: every `spacing` entry is finite
//! and > 0 and every `translation` entry finite.

use super::input::Input;
use crate::error::Result;

/// `world = index · spacing + translation`, per axis (x, y, z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub spacing: [f64; 3],
    pub translation: [f64; 3],
}

/// Off-diagonal entries of an affine map up to this fraction of the largest scale count as zero.
const DIAGONAL_TOLERANCE: f64 = 1e-9;

/// Reads a transform: `Ok(Err(reason))` when it was read whole but is one gigavox cannot place (the
/// input is then past it); `Err` when it cannot be read at all (an unknown map type, a short file).
pub fn read(input: &mut Input, grid: &str) -> Result<std::result::Result<Placement, String>> {
    let ty = input.string("transform type")?;
    let what = "transform";
    let placement = match ty.as_str() {
        "UniformScaleMap" | "ScaleMap" => {
            // scale, voxel size, inverse scale, inverse scale², inverse twice scale
            let scale = input.vec3d(what)?;
            input.skip(4 * 24, what)?;
            Placement {
                spacing: scale,
                translation: [0.0; 3],
            }
        }
        "UniformScaleTranslateMap" | "ScaleTranslateMap" => {
            let translation = input.vec3d(what)?;
            let scale = input.vec3d(what)?;
            input.skip(4 * 24, what)?;
            Placement {
                spacing: scale,
                translation,
            }
        }
        "TranslationMap" => Placement {
            spacing: [1.0; 3],
            translation: input.vec3d(what)?,
        },
        "AffineMap" | "UnitaryMap" => {
            // A 4×4 matrix of doubles, row-vector convention: world = [i j k 1] · M.
            let mut m = [0.0f64; 16];
            for v in &mut m {
                *v = input.f64(what)?;
            }
            let largest = (0..3).map(|r| m[r * 4 + r].abs()).fold(0.0, f64::max);
            let off_diagonal = (0..3)
                .flat_map(|r| (0..3).map(move |c| (r, c)))
                .filter(|(r, c)| r != c)
                .map(|(r, c)| m[r * 4 + c].abs())
                .fold(0.0, f64::max);
            let projective = m[3] != 0.0 || m[7] != 0.0 || m[11] != 0.0 || m[15] != 1.0;
            if off_diagonal > DIAGONAL_TOLERANCE * largest || projective {
                return Ok(Err(format!(
                    "grid {grid:?} has a transform with rotation or shear ({ty}); gigavox reads \
                     axis-aligned grids (a scale and a translation)"
                )));
            }
            Placement {
                spacing: [m[0], m[5], m[10]],
                translation: [m[12], m[13], m[14]],
            }
        }
        other => {
            return Err(input.unsupported(format!(
                "grid {grid:?} has a {other} transform; gigavox reads linear maps without rotation"
            )));
        }
    };
    if placement
        .spacing
        .iter()
        .any(|s| !s.is_finite() || *s <= 0.0)
        || placement.translation.iter().any(|t| !t.is_finite())
    {
        return Ok(Err(format!(
            "grid {grid:?} has voxel size {:?} and translation {:?}; gigavox needs finite, positive \
             voxel sizes (no mirroring)",
            placement.spacing, placement.translation
        )));
    }
    Ok(Ok(placement))
}
