//! A [`SlabReader`] over a byte stream (plain, gzip or zstd): the shared back end of the raw, NRRD, NIfTI
//! and `.npy` readers, which differ only in their headers.

use std::fs::File;
use std::io::{BufReader, ErrorKind, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::decode::Decoder;
use super::{Header, SlabReader};
use crate::error::{Error, Result};
use crate::samples::Samples;

/// How the sample bytes are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    None,
    Gzip,
    Zstd,
}

impl Compression {
    /// From the file name: `.gz` is gzip, `.zst` is zstd, anything else plain.
    pub fn from_name(path: &Path) -> Self {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if name.ends_with(".gz") {
            Compression::Gzip
        } else if name.ends_with(".zst") || name.ends_with(".zstd") {
            Compression::Zstd
        } else {
            Compression::None
        }
    }
}

/// Reads samples from `path` starting at byte `offset` (of the uncompressed file for `Compression::None`,
/// of the decompressed stream otherwise).
#[derive(Debug)]
pub struct StreamReader<R> {
    path: PathBuf,
    header: Header,
    decoder: Decoder,
    stream: R,
    planes_read: usize,
    bytes: Vec<u8>,
}

/// Opens `path` as a stream of samples of `decoder.stored`: the (possibly compressed) data starts
/// `file_offset` bytes into the file, and the samples `stream_offset` bytes into the decompressed data
/// (NRRD puts a plain header before gzip data; `.nii.gz` compresses header and samples together). For a
/// plain file the size is checked up front, so a short or long file fails at once.
pub fn open(
    path: &Path,
    header: Header,
    decoder: Decoder,
    compression: Compression,
    file_offset: u64,
    stream_offset: u64,
) -> Result<Box<dyn SlabReader>> {
    let mut file = File::open(path).map_err(|e| Error::open(path, e))?;
    file.seek(SeekFrom::Start(file_offset))
        .map_err(|e| Error::io(path, e))?;
    let offset = stream_offset;
    let expected =
        header.dims.iter().product::<usize>() as u64 * decoder.stored.size_bytes() as u64;
    match compression {
        Compression::None => {
            let len = file.metadata().map_err(|e| Error::open(path, e))?.len();
            let have = len.saturating_sub(file_offset + offset);
            if have != expected {
                return Err(Error::SizeMismatch {
                    path: path.to_path_buf(),
                    have,
                    expected,
                    dims: header.dims,
                    dtype: format!("{:?}", decoder.stored),
                    ended: false,
                });
            }
            file.seek(SeekFrom::Current(offset as i64))
                .map_err(|e| Error::io(path, e))?;
            Ok(Box::new(StreamReader::new(
                path,
                header,
                decoder,
                BufReader::new(file),
            )))
        }
        Compression::Gzip => {
            let mut stream = flate2::read::MultiGzDecoder::new(BufReader::new(file));
            skip(path, &mut stream, offset)?;
            Ok(Box::new(StreamReader::new(path, header, decoder, stream)))
        }
        Compression::Zstd => {
            let mut stream = zstd::stream::read::Decoder::new(file)
                .map_err(|e| Error::bad(path, format!("not a zstd stream: {e}")))?;
            skip(path, &mut stream, offset)?;
            Ok(Box::new(StreamReader::new(path, header, decoder, stream)))
        }
    }
}

fn skip(path: &Path, stream: &mut impl Read, offset: u64) -> Result<()> {
    let skipped = std::io::copy(&mut stream.take(offset), &mut std::io::sink())
        .map_err(|e| stream_error(path, e))?;
    if skipped != offset {
        return Err(Error::bad(
            path,
            format!("ends after {skipped} bytes, inside its {offset}-byte header"),
        ));
    }
    Ok(())
}

/// A decompression failure is a property of the input (corrupt or truncated data), not of the machine.
fn stream_error(path: &Path, e: std::io::Error) -> Error {
    match e.kind() {
        ErrorKind::InvalidData
        | ErrorKind::InvalidInput
        | ErrorKind::UnexpectedEof
        | ErrorKind::Other => Error::bad(
            path,
            format!("compressed data is corrupt or truncated: {e}"),
        ),
        _ => Error::io(path, e),
    }
}

impl<R: Read> StreamReader<R> {
    fn new(path: &Path, header: Header, decoder: Decoder, stream: R) -> Self {
        Self {
            path: path.to_owned(),
            header,
            decoder,
            stream,
            planes_read: 0,
            bytes: Vec::new(),
        }
    }

    fn check_end(&mut self) -> Result<()> {
        let mut probe = [0u8; 1];
        loop {
            match self.stream.read(&mut probe) {
                Ok(0) => return Ok(()),
                Ok(_) => {
                    return Err(Error::bad(
                        &self.path,
                        format!(
                            "holds more samples than dims {:?} of {:?} describe",
                            self.header.dims, self.decoder.stored
                        ),
                    ));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(stream_error(&self.path, e)),
            }
        }
    }
}

impl<R: Read + Send> SlabReader for StreamReader<R> {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        let plane_bytes = self.header.plane_len() * self.decoder.stored.size_bytes();
        self.bytes.resize(planes * plane_bytes, 0);
        let mut filled = 0;
        while filled < self.bytes.len() {
            match self.stream.read(&mut self.bytes[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(stream_error(&self.path, e)),
            }
        }
        if filled < self.bytes.len() {
            let total =
                self.header.dims.iter().product::<usize>() * self.decoder.stored.size_bytes();
            let got = self.planes_read * plane_bytes + filled;
            return Err(Error::SizeMismatch {
                path: self.path.clone(),
                have: got as u64,
                expected: total as u64,
                dims: self.header.dims,
                dtype: format!("{:?}", self.decoder.stored),
                ended: true,
            });
        }
        self.planes_read += planes;
        if self.planes_read == self.header.dims[2] {
            self.check_end()?;
        }
        Ok(self.decoder.decode(&self.bytes))
    }
}
