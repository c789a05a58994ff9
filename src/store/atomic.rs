//! Crash-safe file replacement: temporary file in the same directory, write, fsync, rename,
//! fsync of the directory (the rename is only durable once the directory entry is on disk).

use super::StoreError;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// Distinguishes temporary files of concurrent writers in one process; the host and pid
/// separate processes, also those of other hosts sharing the store (a K8s volume).
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Prefix of temporary files; [`super::ModelStore::list`] skips names starting with a dot.
pub(crate) const TEMP_PREFIX: &str = ".";

/// Marks a temporary file: `.<file>.tmp-<host>-<pid>-<n>`.
pub(crate) const TEMP_MARK: &str = ".tmp-";

/// This host's name as it appears in temporary file names: lowercase `[a-z0-9]`, other
/// characters dropped, at most 32 of them (`host` if none is known).
pub(crate) fn temp_host() -> &'static str {
    static HOST: OnceLock<String> = OnceLock::new();
    HOST.get_or_init(|| {
        let raw = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .or_else(|| std::env::var("HOSTNAME").ok())
            .unwrap_or_default();
        let name: String = raw
            .trim()
            .to_ascii_lowercase()
            .chars()
            .filter(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
            .take(32)
            .collect();
        if name.is_empty() {
            "host".into()
        } else {
            name
        }
    })
}

/// Replaces `path` with `bytes` atomically: readers see the old content or the new content,
/// never a mixture, even if the process or machine dies mid-write. On error the old file is
/// left as it was and the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let file_name =
        path.file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| StoreError::BadPath {
                path: path.to_path_buf(),
                why: "has no UTF-8 file name".into(),
            })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let temp_path = dir.join(format!(
        "{TEMP_PREFIX}{file_name}{TEMP_MARK}{}-{}-{}",
        temp_host(),
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = write_and_rename(&temp_path, path, bytes);
    if result.is_err() {
        // Best effort: the temporary may not exist if its creation is what failed.
        let _ = std::fs::remove_file(&temp_path);
        return result;
    }
    sync_dir(&dir)
}

fn write_and_rename(temp_path: &Path, path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let io = |action: &'static str, p: &Path| {
        let p = p.to_path_buf();
        move |source| StoreError::Io {
            path: p,
            action,
            source,
        }
    };
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(temp_path)
        .map_err(io("create temporary file", temp_path))?;
    file.write_all(bytes)
        .map_err(io("write temporary file", temp_path))?;
    file.sync_all()
        .map_err(io("fsync temporary file", temp_path))?;
    drop(file);
    std::fs::rename(temp_path, path).map_err(io("rename temporary file over", path))
}

/// Fsyncs a directory so a rename or removal inside it survives a crash.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    let io = |action: &'static str| {
        let path = dir.to_path_buf();
        move |source| StoreError::Io {
            path,
            action,
            source,
        }
    };
    File::open(dir)
        .map_err(io("open directory"))?
        .sync_all()
        .map_err(io("fsync directory"))
}
