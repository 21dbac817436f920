//! TIFF stacks: a folder of single-page grayscale slices (z order = file names in natural order, so
//! `slice2` precedes `slice10`), or one multipage file (z order = page order). Every slice must have the
//! first slice's size and sample type.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use gigavox::mip::DType;
use tiff::decoder::{Decoder, DecodingResult};

use super::{Header, SlabReader};
use crate::error::{Error, Result};
use crate::samples::Samples;

fn is_tiff(p: &Path) -> bool {
    p.extension()
        .map(|e| {
            let e = e.to_string_lossy().to_ascii_lowercase();
            e == "tif" || e == "tiff"
        })
        .unwrap_or(false)
}

/// True when `dir` directly holds at least one `.tif`/`.tiff` file.
pub fn folder_has_tiffs(dir: &Path) -> Result<bool> {
    Ok(list(dir)?.iter().any(|p| is_tiff(p)))
}

fn list(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::open(dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
    Ok(files)
}

/// Compares names treating runs of digits as numbers.
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn runs(s: &str) -> Vec<(bool, &str)> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[start].is_ascii_digit() {
                out.push((bytes[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        out
    }
    let (ra, rb) = (runs(a), runs(b));
    for (x, y) in ra.iter().zip(&rb) {
        let o = match (x, y) {
            ((true, p), (true, q)) => {
                let (p, q) = (p.trim_start_matches('0'), q.trim_start_matches('0'));
                p.len().cmp(&q.len()).then(p.cmp(q))
            }
            ((_, p), (_, q)) => p.cmp(q),
        };
        if o.is_ne() {
            return o;
        }
    }
    ra.len().cmp(&rb.len())
}

enum Pages {
    Files(Vec<PathBuf>),
    Multipage(Box<Decoder<BufReader<File>>>),
}

pub struct TiffReader {
    origin: PathBuf,
    header: Header,
    pages: Pages,
    next: usize,
}

impl std::fmt::Debug for TiffReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TiffReader")
            .field("origin", &self.origin)
            .field("header", &self.header)
            .finish_non_exhaustive()
    }
}

fn decoder(path: &Path) -> Result<Decoder<BufReader<File>>> {
    let file = File::open(path).map_err(|e| Error::open(path, e))?;
    Decoder::new(BufReader::new(file))
        .map_err(|e| Error::bad(path, format!("not a readable TIFF: {e}")))
}

/// Decodes the decoder's current page; `what` names it in errors.
fn page(
    dec: &mut Decoder<BufReader<File>>,
    path: &Path,
    what: &str,
) -> Result<([usize; 2], Samples)> {
    let (w, h) = dec
        .dimensions()
        .map_err(|e| Error::bad(path, format!("{what}: {e}")))?;
    let color = dec
        .colortype()
        .map_err(|e| Error::bad(path, format!("{what}: {e}")))?;
    if !matches!(color, tiff::ColorType::Gray(_)) {
        return Err(Error::unsupported(
            path,
            format!("{what} is {color:?}; gigavox reads grayscale slices"),
        ));
    }
    let data = dec
        .read_image()
        .map_err(|e| Error::bad(path, format!("{what}: {e}")))?;
    let samples = match data {
        DecodingResult::U8(v) => Samples::U8(v),
        DecodingResult::U16(v) => Samples::U16(v),
        DecodingResult::I16(v) => Samples::I16(v),
        DecodingResult::I8(v) => Samples::I16(v.into_iter().map(i16::from).collect()),
        DecodingResult::F32(v) => Samples::F32(v),
        _ => {
            return Err(Error::unsupported(
                path,
                format!("{what}: sample type without a lossless gigavox type (u8, u16, i16, f32)"),
            ));
        }
    };
    Ok(([w as usize, h as usize], samples))
}

fn append(out: &mut Option<Samples>, s: Samples) {
    let Some(acc) = out else {
        *out = Some(s);
        return;
    };
    if acc.append(s).is_err() {
        unreachable!("page types are checked against the first page");
    }
}

impl TiffReader {
    pub fn open_folder(dir: &Path) -> Result<Self> {
        let files: Vec<PathBuf> = list(dir)?.into_iter().filter(|p| is_tiff(p)).collect();
        let first = files
            .first()
            .ok_or_else(|| Error::bad(dir, "holds no .tif files"))?;
        let (size, samples) = page(&mut decoder(first)?, first, "slice")?;
        // Sizes are in each file's first directory: check them all before converting anything.
        for f in &files[1..] {
            let (w, h) = decoder(f)?
                .dimensions()
                .map_err(|e| Error::bad(f, format!("slice: {e}")))?;
            if [w as usize, h as usize] != size {
                return Err(Error::bad(
                    f,
                    format!(
                        "slice is {w}x{h}, but the first slice ({}) is {}x{}",
                        first.display(),
                        size[0],
                        size[1]
                    ),
                ));
            }
        }
        Ok(Self {
            origin: dir.to_owned(),
            header: header(size, files.len(), samples.dtype()),
            pages: Pages::Files(files),
            next: 0,
        })
    }

    pub fn open_multipage(path: &Path) -> Result<Self> {
        let mut dec = decoder(path)?;
        let (size, samples) = page(&mut dec, path, "page 0")?;
        let mut count = 1;
        while dec.more_images() {
            dec.next_image()
                .map_err(|e| Error::bad(path, format!("page {count}: {e}")))?;
            count += 1;
        }
        Ok(Self {
            origin: path.to_owned(),
            header: header(size, count, samples.dtype()),
            pages: Pages::Multipage(Box::new(decoder(path)?)),
            next: 0,
        })
    }

    fn check(&self, path: &Path, what: &str, size: [usize; 2], s: &Samples) -> Result<()> {
        let want = [self.header.dims[0], self.header.dims[1]];
        if size != want || s.dtype() != self.header.dtype {
            return Err(Error::bad(
                path,
                format!(
                    "{what} is {}x{} {}, but the first slice is {}x{} {}",
                    size[0],
                    size[1],
                    s.dtype(),
                    want[0],
                    want[1],
                    self.header.dtype
                ),
            ));
        }
        Ok(())
    }
}

fn header(size: [usize; 2], slices: usize, dtype: DType) -> Header {
    Header {
        dims: [size[0], size[1], slices],
        dtype,
        spacing: [1.0; 3],
        unit: None,
        origin: [0.0; 3],
    }
}

impl SlabReader for TiffReader {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        let mut out = None;
        for _ in 0..planes {
            let z = self.next;
            let (path, what, (size, s)) = match &mut self.pages {
                Pages::Files(files) => {
                    let path = files[z].clone();
                    let got = page(&mut decoder(&path)?, &path, "slice")?;
                    (path, "slice".to_owned(), got)
                }
                Pages::Multipage(dec) => {
                    if z > 0 {
                        dec.next_image()
                            .map_err(|e| Error::bad(&self.origin, format!("page {z}: {e}")))?;
                    }
                    let what = format!("page {z}");
                    let got = page(dec, &self.origin, &what)?;
                    (self.origin.clone(), what, got)
                }
            };
            self.check(&path, &what, size, &s)?;
            append(&mut out, s);
            self.next += 1;
        }
        Ok(out.unwrap_or(Samples::U8(Vec::new())))
    }
}
