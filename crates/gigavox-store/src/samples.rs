//! Typed sample buffers and the bridge between gigavox's sample types and zarr's element types.

use gigavox::mip::{DType, Sample};

/// A run of samples of one of gigavox's types, x fastest then y then z.
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    U8(Vec<u8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    F32(Vec<f32>),
}

impl Samples {
    pub fn dtype(&self) -> DType {
        match self {
            Samples::U8(_) => DType::U8,
            Samples::U16(_) => DType::U16,
            Samples::I16(_) => DType::I16,
            Samples::F32(_) => DType::F32,
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Samples::U8(v) => v.len(),
            Samples::U16(v) => v.len(),
            Samples::I16(v) => v.len(),
            Samples::F32(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends `other`, which must hold the same type; `Err` with both types where it does not.
    pub fn append(&mut self, other: Samples) -> Result<(), (DType, DType)> {
        match (self, other) {
            (Samples::U8(a), Samples::U8(b)) => a.extend(b),
            (Samples::U16(a), Samples::U16(b)) => a.extend(b),
            (Samples::I16(a), Samples::I16(b)) => a.extend(b),
            (Samples::F32(a), Samples::F32(b)) => a.extend(b),
            (a, b) => return Err((a.dtype(), b.dtype())),
        }
        Ok(())
    }

    /// Every sample as `f64` (exact for all four types): for tests and small checks.
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Samples::U8(v) => v.iter().map(|&x| x.to_f64()).collect(),
            Samples::U16(v) => v.iter().map(|&x| x.to_f64()).collect(),
            Samples::I16(v) => v.iter().map(|&x| x.to_f64()).collect(),
            Samples::F32(v) => v.iter().map(|&x| x.to_f64()).collect(),
        }
    }
}

/// A gigavox sample type that zarr can store: the four [`DType`]s.
#[cfg(feature = "native")]
pub trait StoreSample: Sample + zarrs::array::ElementOwned {
    fn zarr_type() -> zarrs::array::DataType;
    /// Zero, the fill value of every gigavox array.
    fn zarr_fill() -> zarrs::array::FillValue;
    /// The samples of this type, if `samples` holds this type.
    fn unwrap(samples: Samples) -> Option<Vec<Self>>;
    fn wrap(values: Vec<Self>) -> Samples;
}

#[cfg(feature = "native")]
macro_rules! store_sample {
    ($t:ty, $variant:ident, $ctor:ident) => {
        impl StoreSample for $t {
            fn zarr_type() -> zarrs::array::DataType {
                zarrs::array::data_type::$ctor()
            }
            fn zarr_fill() -> zarrs::array::FillValue {
                zarrs::array::FillValue::from(<$t>::default())
            }
            fn unwrap(samples: Samples) -> Option<Vec<Self>> {
                match samples {
                    Samples::$variant(v) => Some(v),
                    _ => None,
                }
            }
            fn wrap(values: Vec<Self>) -> Samples {
                Samples::$variant(values)
            }
        }
    };
}

#[cfg(feature = "native")]
store_sample!(u8, U8, uint8);
#[cfg(feature = "native")]
store_sample!(u16, U16, uint16);
#[cfg(feature = "native")]
store_sample!(i16, I16, int16);
#[cfg(feature = "native")]
store_sample!(f32, F32, float32);

/// The zarr v3 data type name of `dtype`.
pub fn zarr_name(dtype: DType) -> &'static str {
    match dtype {
        DType::U8 => "uint8",
        DType::U16 => "uint16",
        DType::I16 => "int16",
        DType::F32 => "float32",
    }
}

/// The gigavox type of a zarr v3 data type name, if it is one of the four.
pub fn dtype_of_zarr(name: &str) -> Option<DType> {
    match name {
        "uint8" => Some(DType::U8),
        "uint16" => Some(DType::U16),
        "int16" => Some(DType::I16),
        "float32" => Some(DType::F32),
        _ => None,
    }
}

/// Calls `$body` with `$T` bound to the Rust type of `$dtype`.
#[macro_export]
#[doc(hidden)]
macro_rules! with_dtype {
    ($dtype:expr, $T:ident => $body:expr) => {
        match $dtype {
            gigavox::mip::DType::U8 => {
                type $T = u8;
                $body
            }
            gigavox::mip::DType::U16 => {
                type $T = u16;
                $body
            }
            gigavox::mip::DType::I16 => {
                type $T = i16;
                $body
            }
            gigavox::mip::DType::F32 => {
                type $T = f32;
                $body
            }
        }
    };
}
