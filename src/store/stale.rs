//! Temporary files left by a writer that died between creating its temporary file and
//! renaming it (kill -9, power loss). They are invisible to readers ([`super::ModelStore::list`]
//! skips dot files) but would pile up, so the server removes them at start.
//!
//! A temporary file is stale when it belongs to this host and its process is gone (or is
//! this very process, which has written nothing yet), or when it is older than
//! [`STALE_AFTER`] whatever its host: another replica sharing the store may be writing it
//! right now, and a write takes milliseconds, never an hour.

use super::atomic::{temp_host, TEMP_MARK, TEMP_PREFIX};
use super::StoreError;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Age past which a temporary file of another host is stale.
pub const STALE_AFTER: Duration = Duration::from_secs(3600);

/// Removes the stale temporary files under `root` (recursively, not following symlinks)
/// and returns their paths.
pub(super) fn remove_stale_temp_files(root: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let mut removed = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(dir) = dirs.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|source| StoreError::Io {
            path: dir.clone(),
            action: "list directory",
            source,
        })?;
        for entry in entries {
            let entry = entry.map_err(|source| StoreError::Io {
                path: dir.clone(),
                action: "list directory",
                source,
            })?;
            let path = entry.path();
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if kind.is_dir() {
                dirs.push(path);
                continue;
            }
            let Some(name) = entry.file_name().to_str().map(str::to_string) else {
                continue;
            };
            if !kind.is_file() || !is_stale(&name, &path) {
                continue;
            }
            match std::fs::remove_file(&path) {
                Ok(()) => removed.push(path),
                // Its writer renamed it meanwhile: not ours to remove any more.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => {
                    return Err(StoreError::Io {
                        path,
                        action: "remove stale temporary file",
                        source,
                    })
                }
            }
        }
        if removed.iter().any(|p| p.parent() == Some(dir.as_path())) {
            super::atomic::sync_dir(&dir)?;
        }
    }
    Ok(removed)
}

/// `(host, pid)` of a temporary file name, `None` if it is not one.
fn temp_owner(name: &str) -> Option<(&str, u32)> {
    if !name.starts_with(TEMP_PREFIX) {
        return None;
    }
    let (_, owner) = name.rsplit_once(TEMP_MARK)?;
    let mut parts = owner.rsplitn(3, '-');
    let _counter: u64 = parts.next()?.parse().ok()?;
    let pid: u32 = parts.next()?.parse().ok()?;
    let host = parts.next().unwrap_or("");
    Some((host, pid))
}

fn is_stale(name: &str, path: &Path) -> bool {
    let Some((host, pid)) = temp_owner(name) else {
        return false;
    };
    if host == temp_host() && (pid == std::process::id() || !process_alive(pid)) {
        return true;
    }
    let age = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok());
    age.is_some_and(|a| a > STALE_AFTER)
}

/// Whether a process of this host is alive. Without `/proc` nothing can be told, so every
/// process counts as alive and only the age rule removes files.
fn process_alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.join("self").exists() || proc.join(pid.to_string()).exists()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owners_are_read_from_temp_names() {
        assert_eq!(
            temp_owner(".x.json.tmp-node1-4242-7"),
            Some(("node1", 4242))
        );
        assert_eq!(temp_owner(".x.json.tmp-4242-7"), Some(("", 4242)));
        assert_eq!(temp_owner("x.json"), None);
        assert_eq!(temp_owner(".x.json.tmp-a-b-c"), None);
    }

    #[test]
    fn only_dead_writers_of_this_host_and_old_files_are_stale() {
        let dir = tempfile::tempdir().unwrap();
        let host = temp_host();
        // A pid above the kernel's pid_max (2^22) can never be alive.
        let dead = format!(".a.json{TEMP_MARK}{host}-4194305-0");
        let alive = format!(".b.json{TEMP_MARK}{host}-1-0");
        let other_host = format!(".c.json{TEMP_MARK}{host}x-4194305-0");
        let sub = dir.path().join("exemplars/cup");
        std::fs::create_dir_all(&sub).unwrap();
        for name in [&dead, &alive, &other_host] {
            std::fs::write(sub.join(name), b"partial").unwrap();
        }
        std::fs::write(sub.join("keep.json"), b"{}").unwrap();
        let removed = remove_stale_temp_files(dir.path()).unwrap();
        assert_eq!(removed, vec![sub.join(&dead)]);
        assert!(sub.join(&alive).exists() && sub.join(&other_host).exists());
        assert!(sub.join("keep.json").exists());
    }
}
