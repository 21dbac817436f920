//! # gigavox-py
//!
//! The native half of the `gigavox` Python package (`gigavox._gigavox`, built with maturin as an abi3
//! wheel). It converts between Python objects and the library crates and does nothing else: volumes are
//! `gigavox` producers (dense from numpy, [`lazy::ArrayProducer`] over any sliceable array-like, a
//! `gigavox_store::StoreProducer` for stores, the procedural scenes), renders are `gigavox::session`
//! stills and frames on the CPU or GPU backend, conversion is `gigavox_store::convert`. The Python half
//! (`python/gigavox/__init__.py`) holds the user-facing classes, argument normalisation and the
//! notebook niceties; `_gigavox.pyi` types this module.
//!
//! Long calls (render, convert, building a pyramid) run with the GIL released, on a worker thread,
//! while the calling thread wakes every few milliseconds to run Python's signal handlers: Ctrl-C raises
//! `KeyboardInterrupt` after the current pass, and the interrupted work is abandoned cleanly
//! ([`interrupt`]). Panics never reach Python: they become `gigavox.Error`.

mod convert;
mod errors;
mod interrupt;
mod lazy;
mod render;
mod session_slot;
mod volume;

use pyo3::prelude::*;

#[pymodule]
fn _gigavox(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    errors::register(py, m)?;
    m.add_class::<volume::Volume>()?;
    m.add_class::<render::Renderer>()?;
    m.add_function(wrap_pyfunction!(volume::from_numpy, m)?)?;
    m.add_function(wrap_pyfunction!(volume::from_array, m)?)?;
    m.add_function(wrap_pyfunction!(volume::open_store, m)?)?;
    m.add_function(wrap_pyfunction!(volume::open_vdb, m)?)?;
    m.add_function(wrap_pyfunction!(volume::scene, m)?)?;
    m.add_function(wrap_pyfunction!(convert::convert, m)?)?;
    m.add_function(wrap_pyfunction!(convert::convert_array, m)?)?;
    m.add_function(wrap_pyfunction!(render::encode_png, m)?)?;
    m.add_function(wrap_pyfunction!(render::framing, m)?)?;
    m.add_function(wrap_pyfunction!(render::parse_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(render::preset_points, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PRESETS", gigavox::render::transfer::PRESETS.to_vec())?;
    // `shading="scatter"`'s defaults, `gigavox render`'s (the wrapper's keyword defaults).
    use gigavox::render::light;
    m.add("DEFAULT_PHASE", light::DEFAULT_PHASE_G)?;
    m.add("DEFAULT_AMBIENT", light::DEFAULT_AMBIENT)?;
    m.add("DEFAULT_SHADOW_CONE", light::DEFAULT_SHADOW_CONE_DEGREES)?;
    m.add(
        "SCENES",
        volume::SCENES.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
    )?;
    Ok(())
}
