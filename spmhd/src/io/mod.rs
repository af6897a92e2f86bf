//! Files: restartable dumps ([`dump`]), the per-step log ([`log`], CSV) and Phantom's binary dump
//! format ([`phantom`], read by splash and sarracen).
pub mod dump;
pub mod log;
pub mod phantom;
pub mod phantom_state;

use crate::error::{Result, SpmhdError};
use std::io::{Read, Write};
use std::path::Path;

/// Writes `bytes` to `<path>.tmp`, syncs, then renames it to `path`, so an interrupted write never
/// leaves a truncated file under the dump's name.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |e| SpmhdError::Io {
        path: path.display().to_string(),
        source: e,
    };
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
}

/// The whole file at `path`, with its display name for error messages.
pub(crate) fn read_all(path: &Path) -> Result<(Vec<u8>, String)> {
    let name = path.display().to_string();
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| SpmhdError::Io {
            path: name.clone(),
            source: e,
        })?;
    Ok((bytes, name))
}
