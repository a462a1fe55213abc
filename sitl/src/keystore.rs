//! The SITL board's key store: the `plumb-hal` [`KeyStore`] over a file, as a board keeps the
//! MAVLink signing key in a flash page (PX4 keeps it on the SD card).
//!
//! The file holds 40 bytes: the 32-byte key, then the signing timestamp as a little-endian u64
//! (10 µs since 2015). It is written whole to `FILE.tmp` and renamed over `FILE`, so a crash
//! leaves the old record or the new one, never half of each; on Unix it is created mode 0600.
//! Erasing the key removes the file. Default path: `plumb-sitl-<i>.signing` in the working
//! directory (PX4's SITL keeps each instance's files in its own working directory).

use std::io::Write;
use std::path::{Path, PathBuf};

use plumb_hal::{ErrorKind, KeyRecord, KeyStore};

/// Bytes of a stored record: key, then timestamp.
pub const RECORD_LEN: usize = 40;

/// The default key store of instance `i`, relative to the working directory.
pub fn default_path(instance: u16) -> PathBuf {
    PathBuf::from(format!("plumb-sitl-{instance}.signing"))
}

/// A key store in one file.
#[derive(Debug, Clone)]
pub struct FileKeyStore {
    path: PathBuf,
    /// Writes that failed (the vehicle flies on; the next period retries).
    pub errors: u32,
}

impl FileKeyStore {
    /// The store at `path` (nothing is read or written yet).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into(), errors: 0 }
    }

    /// Where it lives.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write_file(&self, bytes: &[u8]) -> std::io::Result<()> {
        let tmp = self.path.with_extension("signing.tmp");
        let mut opts = std::fs::OpenOptions::new();
        opts.write(true).create(true).truncate(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut opts, 0o600);
        let mut f = opts.open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, &self.path)
    }
}

/// The record in a file's bytes (`None` unless exactly [`RECORD_LEN`] bytes).
pub fn decode(bytes: &[u8]) -> Option<KeyRecord> {
    let (key, ts) = bytes.split_first_chunk::<32>()?;
    let ts: [u8; 8] = ts.try_into().ok()?;
    Some(KeyRecord { key: *key, timestamp: u64::from_le_bytes(ts) })
}

/// A record's file bytes.
pub fn encode(r: &KeyRecord) -> [u8; RECORD_LEN] {
    let mut b = [0u8; RECORD_LEN];
    b[..32].copy_from_slice(&r.key);
    b[32..].copy_from_slice(&r.timestamp.to_le_bytes());
    b
}

impl KeyStore for FileKeyStore {
    type Error = ErrorKind;

    fn load(&mut self) -> Result<Option<KeyRecord>, ErrorKind> {
        match std::fs::read(&self.path) {
            Ok(bytes) => decode(&bytes).map(Some).ok_or(ErrorKind::OutOfRange),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(_) => Err(ErrorKind::Bus),
        }
    }

    fn store(&mut self, record: Option<&KeyRecord>) -> Result<(), ErrorKind> {
        let r = match record {
            Some(r) => self.write_file(&encode(r)),
            None => match std::fs::remove_file(&self.path) {
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
                other => other,
            },
        };
        r.map_err(|_| {
            self.errors = self.errors.saturating_add(1);
            ErrorKind::Bus
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_survives_the_file_and_erasing_removes_it() {
        let dir = std::env::temp_dir().join(format!("plumb-keystore-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = FileKeyStore::new(dir.join("k.signing"));
        assert_eq!(s.load(), Ok(None));
        let r = KeyRecord { key: [0xA5; 32], timestamp: 0x0102_0304_0506 };
        s.store(Some(&r)).unwrap();
        let bytes = std::fs::read(s.path()).unwrap();
        assert_eq!(bytes.len(), RECORD_LEN);
        assert_eq!(&bytes[32..], &0x0102_0304_0506u64.to_le_bytes());
        assert_eq!(FileKeyStore::new(s.path()).load(), Ok(Some(r)));
        s.store(None).unwrap();
        assert!(!s.path().exists());
        assert_eq!(s.load(), Ok(None));
        std::fs::write(s.path(), [1u8; 39]).unwrap();
        assert_eq!(s.load(), Err(ErrorKind::OutOfRange), "a truncated file is not a key");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
