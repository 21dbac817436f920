//! Where a store lives: a local folder or an `http(s)://` URL (read with range requests through
//! `zarrs_http`), opened as one readable zarr storage.

use std::path::Path;
use std::sync::Arc;

use zarrs::storage::{ReadableStorage, StoreKey};

use crate::error::{Error, Result};

/// True for locations gigavox reads over HTTP.
pub fn is_url(location: &str) -> bool {
    location.starts_with("http://") || location.starts_with("https://")
}

/// The scheme of a location written as a URL (`s3` of `s3://bucket/key`), if it is one: letters, digits,
/// `+`, `-` or `.` after a letter, then `://`. A Windows path (`C:\\x`) or a relative path holding `:`
/// is none.
pub fn url_scheme(location: &str) -> Option<&str> {
    let (scheme, _) = location.split_once("://")?;
    let mut chars = scheme.chars();
    let first = chars.next()?;
    (first.is_ascii_alphabetic() && chars.all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c)))
        .then_some(scheme)
}

/// Refuses a location that names a URL scheme gigavox does not serve (everything but `http` and
/// `https`), so `s3://bucket/x.zarr` is an error rather than a local folder named `s3:`.
pub fn check_scheme(location: &str) -> Result<()> {
    match url_scheme(location) {
        Some(scheme)
            if !scheme.eq_ignore_ascii_case("http") && !scheme.eq_ignore_ascii_case("https") =>
        {
            Err(Error::unsupported(
                location,
                format!(
                    "gigavox reads and writes stores in folders and reads them from http(s):// URLs; \
                     {scheme}:// is not one of them"
                ),
            ))
        }
        _ => Ok(()),
    }
}

/// Opens `location` and reads its root `zarr.json`, so an unreachable URL or a folder that is not a
/// Zarr v3 store fails here, with one clear error, rather than at the first brick.
pub fn open(location: &str) -> Result<(ReadableStorage, serde_json::Value)> {
    check_scheme(location)?;
    let storage: ReadableStorage = if is_url(location) {
        let store = zarrs_http::HTTPStore::new(location).map_err(|e| Error::Unreachable {
            url: location.to_owned(),
            reason: e.to_string(),
        })?;
        Arc::new(store)
    } else {
        let path = Path::new(location);
        let meta = std::fs::metadata(path).map_err(|e| Error::open(path, e))?;
        if !meta.is_dir() {
            return Err(Error::bad_store(
                location,
                "is not a folder (a Zarr store is a folder)",
            ));
        }
        let store = zarrs::filesystem::FilesystemStore::new(path)
            .map_err(|e| Error::bad_store(location, e))?;
        Arc::new(store)
    };
    let root = read_json(&storage, location, "zarr.json")?.ok_or_else(|| {
        Error::bad_store(
            location,
            "has no zarr.json: not a Zarr v3 (OME-Zarr 0.5) store",
        )
    })?;
    Ok((storage, root))
}

/// Reads and parses the JSON document at `key`; `None` when it does not exist.
pub fn read_json(
    storage: &ReadableStorage,
    location: &str,
    key: &str,
) -> Result<Option<serde_json::Value>> {
    let store_key = StoreKey::new(key).map_err(|e| Error::bad_store(location, e))?;
    let bytes = storage.get(&store_key).map_err(|e| {
        if is_url(location) {
            Error::Unreachable {
                url: location.to_owned(),
                reason: e.to_string(),
            }
        } else {
            Error::bad_store(location, format!("{key}: {e}"))
        }
    })?;
    bytes
        .map(|b| {
            serde_json::from_slice(&b)
                .map_err(|e| Error::bad_store(location, format!("{key} is not valid JSON: {e}")))
        })
        .transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemes_other_than_http_are_refused_and_paths_are_not_urls() {
        for bad in [
            "s3://bucket/x.zarr",
            "gs://b/x",
            "az://c/x",
            "file:///tmp/x",
            "S3://b/x",
        ] {
            let e = check_scheme(bad).expect_err(bad).to_string();
            assert!(e.starts_with(bad) && e.contains("not one of them"), "{e}");
        }
        for ok in [
            "http://h/x.zarr",
            "HTTPS://h/x",
            "x.zarr",
            "/tmp/a:b/x.zarr",
            "C:\\data\\x",
            "./a://b",
        ] {
            assert!(check_scheme(ok).is_ok(), "{ok}");
        }
    }
}
