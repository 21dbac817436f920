//! A bounded, position-tracking reader over a `.vdb` file.
//!
//! Invariants: `pos ≤ len` always; every read first checks that the bytes it asks for lie before `len`
//! (the file's length at open), so a size read from the file can never make the reader allocate more
//! than the file still holds, and running past the end is a "truncated" [`Error::BadInput`] naming what
//! was being read and where, never a panic.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

#[derive(Debug)]
pub struct Input {
    path: PathBuf,
    file: BufReader<File>,
    pos: u64,
    len: u64,
}

impl Input {
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::open(path, e))?;
        let len = file.metadata().map_err(|e| Error::open(path, e))?.len();
        Ok(Self {
            path: path.to_owned(),
            file: BufReader::new(file),
            pos: 0,
            len,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn pos(&self) -> u64 {
        self.pos
    }

    /// The file's length in bytes.
    pub fn file_len(&self) -> u64 {
        self.len
    }

    pub fn remaining(&self) -> u64 {
        self.len - self.pos
    }

    /// An error about the input, naming the file.
    pub fn bad(&self, reason: impl Into<String>) -> Error {
        Error::bad(&self.path, reason)
    }

    pub fn unsupported(&self, reason: impl Into<String>) -> Error {
        Error::unsupported(&self.path, reason)
    }

    fn truncated(&self, what: &str, need: u64) -> Error {
        self.bad(format!(
            "truncated or corrupt OpenVDB file: {what} needs {need} bytes at byte {} but the file \
             has {} bytes",
            self.pos, self.len
        ))
    }

    /// Fails unless `n` more bytes lie within the file.
    pub fn need(&self, n: u64, what: &str) -> Result<()> {
        if n > self.remaining() {
            return Err(self.truncated(what, n));
        }
        Ok(())
    }

    pub fn seek(&mut self, pos: u64, what: &str) -> Result<()> {
        if pos > self.len {
            return Err(self.bad(format!(
                "truncated or corrupt OpenVDB file: {what} at byte {pos} lies past its end ({} bytes)",
                self.len
            )));
        }
        self.file
            .seek(SeekFrom::Start(pos))
            .map_err(|e| Error::io(&self.path, e))?;
        self.pos = pos;
        Ok(())
    }

    pub fn skip(&mut self, n: u64, what: &str) -> Result<()> {
        self.need(n, what)?;
        let delta = i64::try_from(n).map_err(|_| self.truncated(what, n))?;
        self.file
            .seek_relative(delta)
            .map_err(|e| Error::io(&self.path, e))?;
        self.pos += n;
        Ok(())
    }

    pub fn fill(&mut self, buf: &mut [u8], what: &str) -> Result<()> {
        self.need(buf.len() as u64, what)?;
        self.file.read_exact(buf).map_err(|e| match e.kind() {
            // The file shrank after it was opened.
            std::io::ErrorKind::UnexpectedEof => self.truncated(what, buf.len() as u64),
            _ => Error::io(&self.path, e),
        })?;
        self.pos += buf.len() as u64;
        Ok(())
    }

    /// `n` bytes, `n` checked against what the file still holds before anything is allocated.
    pub fn bytes(&mut self, n: u64, what: &str) -> Result<Vec<u8>> {
        self.need(n, what)?;
        let mut v = vec![0u8; n as usize];
        self.fill(&mut v, what)?;
        Ok(v)
    }

    pub fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        let mut a = [0u8; N];
        self.fill(&mut a, what)?;
        Ok(a)
    }

    pub fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.array::<1>(what)?[0])
    }

    pub fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    pub fn i32(&mut self, what: &str) -> Result<i32> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    pub fn i64(&mut self, what: &str) -> Result<i64> {
        Ok(i64::from_le_bytes(self.array(what)?))
    }

    pub fn f64(&mut self, what: &str) -> Result<f64> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    pub fn vec3d(&mut self, what: &str) -> Result<[f64; 3]> {
        Ok([self.f64(what)?, self.f64(what)?, self.f64(what)?])
    }

    pub fn vec3i(&mut self, what: &str) -> Result<[i32; 3]> {
        Ok([self.i32(what)?, self.i32(what)?, self.i32(what)?])
    }

    /// OpenVDB's string: a u32 length, then that many bytes (not NUL-terminated).
    pub fn string(&mut self, what: &str) -> Result<String> {
        let n = self.u32(what)?;
        let bytes = self.bytes(u64::from(n), what)?;
        String::from_utf8(bytes).map_err(|_| self.bad(format!("{what} is not UTF-8 text")))
    }
}
