//! # gigavox-store
//!
//! Out-of-core data for gigavox: readers for the common volume formats, `convert` to a sharded
//! OME-Zarr 0.5 multiscale store with per-brick statistics, and [`StoreProducer`], which streams bricks
//! from such a store (local or over HTTP) into the renderer.
//!
//! Why a separate crate: the store and its converters pull heavy dependencies — zarrs and its codecs,
//! compression libraries, DICOM, TIFF, an HTTP client — that the core renderer (`gigavox`) should not
//! have to compile. The core crate defines the `Producer` contract and the shared box filter
//! (`gigavox::mip::reduce`); this crate implements both ends of the store on top of them.
//!
//! - [`source`]: format readers, each a [`source::SlabReader`] yielding z-slabs, never the whole volume.
//! - [`writer::convert`]: the streaming pyramid writer.
//! - [`layout`]: what is on disk (levels, statistics, attributes, the coordinate convention).
//! - [`producer::StoreProducer`]: the store as a `gigavox::producer::Producer`, read with zarrs.
//! - [`remote::RemoteStore`]: the same store read through asynchronous fetches (the web viewer), on the
//!   same [`geometry`]: the crate without its default `native` feature builds for wasm32 with only this.
//!
//! Errors are one [`Error`] type; [`Error::is_user_error`] tells the CLI which are the user's to fix
//! (exit code 2).

pub mod chunk_cache;
pub mod error;
pub mod geometry;
pub mod layout;
pub mod metadata;
#[cfg(feature = "native")]
pub mod producer;
pub mod remote;
pub mod samples;
#[cfg(feature = "native")]
pub mod source;
#[cfg(feature = "native")]
pub mod writer;

pub use error::{Error, Result};
#[cfg(feature = "native")]
pub use producer::{StoreOptions, StoreProducer};
pub use samples::Samples;
#[cfg(feature = "native")]
pub use writer::{ConvertOptions, ConvertSummary, NoProgress, Progress, convert};
