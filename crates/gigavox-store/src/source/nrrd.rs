//! NRRD (`.nrrd` with attached data, `.nhdr` with a detached `data file`): encodings `raw` and `gzip`,
//! 3 dimensions, spacing from `spacings` or the lengths of the `space directions` vectors.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use super::decode::{Decoder, Endian, StoredType};
use super::stream::{self, Compression};
use super::{Header, SlabReader};
use crate::error::{Error, Result};

/// Longest header accepted, a guard against reading a binary file as text.
const MAX_HEADER_BYTES: u64 = 1 << 20;

pub fn open(path: &Path) -> Result<Box<dyn SlabReader>> {
    let file = File::open(path).map_err(|e| Error::open(path, e))?;
    let mut text = BufReader::new(file);
    let mut offset = 0u64;
    let mut first = String::new();
    let mut fields = Vec::new();
    let mut line = String::new();
    loop {
        line.clear();
        let n = text
            .read_line(&mut line)
            .map_err(|e| Error::bad(path, format!("header is not text: {e}")))?;
        offset += n as u64;
        if n == 0 || offset > MAX_HEADER_BYTES {
            return Err(Error::bad(
                path,
                "NRRD header does not end with a blank line",
            ));
        }
        let l = line.trim_end_matches(['\n', '\r']);
        if first.is_empty() {
            if !l.starts_with("NRRD000") {
                return Err(Error::bad(
                    path,
                    format!("not a NRRD file (first line {l:?})"),
                ));
            }
            first = l.to_owned();
            continue;
        }
        if l.is_empty() {
            break;
        }
        if l.starts_with('#') || l.contains(":=") {
            continue;
        }
        let Some((k, v)) = l.split_once(": ") else {
            return Err(Error::bad(path, format!("malformed header line {l:?}")));
        };
        fields.push((k.trim().to_ascii_lowercase(), v.trim().to_owned()));
    }
    let get = |k: &str| fields.iter().find(|(f, _)| f == k).map(|(_, v)| v.as_str());
    let need = |k: &str| get(k).ok_or_else(|| Error::bad(path, format!("NRRD header lacks {k:?}")));

    let ty = need("type")?;
    let stored = StoredType::parse(ty)
        .ok_or_else(|| Error::unsupported(path, format!("NRRD type {ty:?}")))?;
    let dimension = need("dimension")?;
    if dimension != "3" {
        return Err(Error::unsupported(
            path,
            format!("dimension {dimension}; gigavox reads 3-D volumes"),
        ));
    }
    let sizes = parse_numbers::<usize>(path, "sizes", need("sizes")?)?;
    let dims: [usize; 3] = sizes
        .try_into()
        .map_err(|s: Vec<usize>| Error::bad(path, format!("sizes {s:?} must have 3 entries")))?;
    let encoding = need("encoding")?.to_ascii_lowercase();
    let compression = match encoding.as_str() {
        "raw" => Compression::None,
        "gzip" | "gz" => Compression::Gzip,
        other => {
            return Err(Error::unsupported(
                path,
                format!("NRRD encoding {other:?} (raw and gzip are read)"),
            ));
        }
    };
    let endian = match get("endian") {
        Some(e) => Endian::parse(e).ok_or_else(|| Error::bad(path, format!("endian {e:?}")))?,
        None if stored.size_bytes() == 1 => Endian::Little,
        None => return Err(Error::bad(path, "NRRD header lacks \"endian\"")),
    };
    for skip in ["byte skip", "line skip"] {
        if let Some(v) = get(skip)
            && v != "0"
        {
            return Err(Error::unsupported(path, format!("{skip} {v}")));
        }
    }
    let spacing = match (get("spacings"), get("space directions")) {
        (Some(s), _) => {
            let v = parse_numbers::<f64>(path, "spacings", s)?;
            <[f64; 3]>::try_from(v)
                .map_err(|v| Error::bad(path, format!("spacings {v:?} must have 3 entries")))?
        }
        (None, Some(d)) => space_directions(path, d)?,
        (None, None) => [1.0; 3],
    };
    let unit = get("space units").and_then(|u| {
        let first = u.split('"').nth(1)?;
        match first {
            "mm" => Some("millimeter".to_owned()),
            "um" | "µm" => Some("micrometer".to_owned()),
            "m" => Some("meter".to_owned()),
            _ => None,
        }
    });
    let decoder = Decoder::new(path, stored, endian, None, None)?;
    let header = Header {
        dims,
        dtype: decoder.output,
        spacing,
        unit,
        origin: [0.0; 3],
    };
    header.validate(path)?;
    match get("data file").or_else(|| get("datafile")) {
        Some(name) => {
            let data = path.parent().unwrap_or(Path::new(".")).join(name);
            stream::open(&data, header, decoder, compression, 0, 0)
        }
        None => stream::open(path, header, decoder, compression, offset, 0),
    }
}

fn parse_numbers<T: std::str::FromStr>(path: &Path, field: &str, v: &str) -> Result<Vec<T>> {
    v.split_whitespace()
        .map(|s| {
            s.parse::<T>()
                .map_err(|_| Error::bad(path, format!("{field} entry {s:?} is not a number")))
        })
        .collect()
}

/// `(a,b,c) (d,e,f) (g,h,i)`: the spacing per axis is each vector's length.
fn space_directions(path: &Path, v: &str) -> Result<[f64; 3]> {
    let vectors: Vec<&str> = v.split_whitespace().collect();
    if vectors.len() != 3 {
        return Err(Error::bad(
            path,
            format!("space directions {v:?} must have 3 vectors"),
        ));
    }
    let mut spacing = [0.0; 3];
    for (a, vec) in vectors.iter().enumerate() {
        let inner = vec.trim_start_matches('(').trim_end_matches(')');
        let comps = parse_numbers::<f64>(path, "space directions", &inner.replace(',', " "))?;
        spacing[a] = comps.iter().map(|c| c * c).sum::<f64>().sqrt();
    }
    Ok(spacing)
}
