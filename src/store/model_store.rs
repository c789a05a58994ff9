//! [`ModelStore`]: typed JSON files under one root directory.

use super::atomic::{sync_dir, write_atomic, TEMP_PREFIX};
use super::{validate_name, StoreError};
use crate::keypoints::{validate_borrows, ClassDef};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// Directory of class definitions, relative to the root.
pub const CLASSES_DIR: &str = "classes";

/// A `models/` directory. Cheap to clone; holds no open files and no cache, so several
/// stores (or processes) on one root see each other's atomic writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelStore {
    root: PathBuf,
    outcomes_dir: Option<PathBuf>,
}

impl ModelStore {
    /// Opens an existing store root (a directory).
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        match std::fs::metadata(root) {
            Ok(meta) if meta.is_dir() => Ok(ModelStore {
                root: root.to_path_buf(),
                outcomes_dir: None,
            }),
            Ok(_) => Err(StoreError::BadPath {
                path: root.to_path_buf(),
                why: "store root is not a directory".into(),
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(StoreError::NotFound {
                path: root.to_path_buf(),
            }),
            Err(source) => Err(StoreError::Io {
                path: root.to_path_buf(),
                action: "open store root",
                source,
            }),
        }
    }

    /// Creates the root directory (and parents) if needed, then opens it.
    pub fn create(root: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(root).map_err(|source| StoreError::Io {
            path: root.to_path_buf(),
            action: "create store root",
            source,
        })?;
        Self::open(root)
    }

    /// The same store with its outcome records in `dir` (`<dir>/records/<id>.json`, the
    /// layout of `outcomes::OutcomeStore`); without one the store keeps no outcomes.
    pub fn with_outcomes_dir(mut self, dir: &Path) -> Self {
        self.outcomes_dir = Some(dir.to_path_buf());
        self
    }

    /// The outcome directory, if one was given.
    pub fn outcomes_dir(&self) -> Option<&Path> {
        self.outcomes_dir.as_deref()
    }

    /// The root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The absolute (root-joined) path of a relative store path, after checking that it
    /// cannot leave the root: plain components only, each a valid name, the last one with an
    /// optional short lowercase extension (`panda.urdf`, `cup.json`).
    pub fn path(&self, rel: &Path) -> Result<PathBuf, StoreError> {
        check_rel(rel)?;
        Ok(self.root.join(rel))
    }

    /// True if the file exists.
    pub fn exists(&self, rel: &Path) -> Result<bool, StoreError> {
        Ok(self.path(rel)?.is_file())
    }

    /// Reads and deserialises a JSON file. Errors name the file and say what is wrong:
    /// missing, bad JSON (line and column) or a bad field.
    pub fn read_json<T: DeserializeOwned>(&self, rel: &Path) -> Result<T, StoreError> {
        let path = self.path(rel)?;
        let bytes = std::fs::read(&path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                StoreError::NotFound { path: path.clone() }
            } else {
                StoreError::Io {
                    path: path.clone(),
                    action: "read",
                    source,
                }
            }
        })?;
        parse_json(&path, &bytes)
    }

    /// Serialises `value` as pretty JSON and writes it atomically, creating parent
    /// directories as needed.
    pub fn write_json<T: Serialize>(&self, rel: &Path, value: &T) -> Result<(), StoreError> {
        let path = self.path(rel)?;
        let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| StoreError::Serialise {
            path: path.clone(),
            message: e.to_string(),
        })?;
        bytes.push(b'\n');
        if let Some(parent) = path.parent() {
            create_dirs_durably(parent)?;
        }
        write_atomic(&path, &bytes)
    }

    /// Writes `bytes` atomically to `rel`, creating parent directories as needed.
    pub fn write_bytes(&self, rel: &Path, bytes: &[u8]) -> Result<(), StoreError> {
        let path = self.path(rel)?;
        if let Some(parent) = path.parent() {
            create_dirs_durably(parent)?;
        }
        write_atomic(&path, bytes)
    }

    /// The files directly inside `rel_dir` (relative store paths, sorted by name), skipping
    /// hidden and temporary files. A directory that does not exist has no files: an empty
    /// list, not an error, because "no exemplars yet" is normal.
    pub fn list(&self, rel_dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
        let dir = if rel_dir.as_os_str().is_empty() {
            self.root.clone()
        } else {
            check_rel_dir(rel_dir)?;
            self.root.join(rel_dir)
        };
        let entries = match std::fs::read_dir(&dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => {
                return Err(StoreError::Io {
                    path: dir,
                    action: "list directory",
                    source,
                })
            }
        };
        let mut files = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|source| StoreError::Io {
                path: dir.clone(),
                action: "list directory",
                source,
            })?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if name.starts_with(TEMP_PREFIX) || !entry.path().is_file() {
                continue;
            }
            files.push(rel_dir.join(name));
        }
        files.sort();
        Ok(files)
    }

    /// Deletes a file (and makes the deletion durable). Missing file → [`StoreError::NotFound`].
    pub fn remove(&self, rel: &Path) -> Result<(), StoreError> {
        let path = self.path(rel)?;
        std::fs::remove_file(&path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                StoreError::NotFound { path: path.clone() }
            } else {
                StoreError::Io {
                    path: path.clone(),
                    action: "remove",
                    source,
                }
            }
        })?;
        match path.parent() {
            Some(parent) => sync_dir(parent),
            None => Ok(()),
        }
    }

    /// Removes the temporary files that writers killed mid-write left behind (see
    /// [`STALE_AFTER`](super::STALE_AFTER) for which are stale) and returns their paths.
    pub fn remove_stale_temp_files(&self) -> Result<Vec<PathBuf>, StoreError> {
        super::stale::remove_stale_temp_files(&self.root)
    }

    /// Loads every `classes/<name>.json`, checks that the file name matches the class name,
    /// validates each definition and the borrowing between them.
    pub fn classes(&self) -> Result<BTreeMap<String, ClassDef>, StoreError> {
        let mut classes = BTreeMap::new();
        for rel in self.list(Path::new(CLASSES_DIR))? {
            if rel.extension().and_then(|e| e.to_str()) != Some("json") {
                continue;
            }
            let path = self.root.join(&rel);
            let class: ClassDef = self.read_json(&rel)?;
            let stem = rel.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
            if stem != class.name {
                return Err(StoreError::Invalid {
                    path,
                    why: format!("file is named {stem:?} but defines class {:?}", class.name),
                });
            }
            class.validate().map_err(|e| StoreError::Invalid {
                path: path.clone(),
                why: e.to_string(),
            })?;
            classes.insert(class.name.clone(), class);
        }
        validate_borrows(&classes).map_err(|(name, e)| StoreError::Invalid {
            path: self.root.join(CLASSES_DIR).join(format!("{name}.json")),
            why: e.to_string(),
        })?;
        Ok(classes)
    }

    /// Writes a class definition to `classes/<name>.json` after validating it.
    pub fn write_class(&self, class: &ClassDef) -> Result<(), StoreError> {
        let rel = class_path(&class.name)?;
        class.validate().map_err(|e| StoreError::Invalid {
            path: self.root.join(&rel),
            why: e.to_string(),
        })?;
        self.write_json(&rel, class)
    }
}

/// Creates `dir` and any missing ancestors, fsyncing the parent of each new directory so
/// the entries survive a crash before the file written inside them does.
fn create_dirs_durably(dir: &Path) -> Result<(), StoreError> {
    let mut missing = Vec::new();
    let mut cursor = Some(dir);
    while let Some(d) = cursor {
        if d.as_os_str().is_empty() || d.is_dir() {
            break;
        }
        missing.push(d);
        cursor = d.parent();
    }
    for d in missing.iter().rev() {
        match std::fs::create_dir(d) {
            Ok(()) => {}
            // Another writer made it meanwhile: that is the state we want.
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && d.is_dir() => {}
            Err(source) => {
                return Err(StoreError::Io {
                    path: d.to_path_buf(),
                    action: "create directory",
                    source,
                })
            }
        }
        if let Some(parent) = d.parent().filter(|p| !p.as_os_str().is_empty()) {
            sync_dir(parent)?;
        }
    }
    Ok(())
}

/// `classes/<name>.json`, with the name checked.
pub fn class_path(name: &str) -> Result<PathBuf, StoreError> {
    validate_name(name)?;
    Ok(Path::new(CLASSES_DIR).join(format!("{name}.json")))
}

pub(crate) fn parse_json<T: DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<T, StoreError> {
    serde_json::from_slice(bytes).map_err(|e| {
        let (line, column, message) = (e.line(), e.column(), e.to_string());
        match e.classify() {
            serde_json::error::Category::Data => StoreError::BadField {
                path: path.to_path_buf(),
                line,
                column,
                message,
            },
            _ => StoreError::BadJson {
                path: path.to_path_buf(),
                line,
                column,
                message,
            },
        }
    })
}

fn check_rel_dir(rel: &Path) -> Result<(), StoreError> {
    for component in rel.components() {
        let name = plain_component(rel, component)?;
        validate_name(name).map_err(|e| bad_path(rel, e.to_string()))?;
    }
    Ok(())
}

fn check_rel(rel: &Path) -> Result<(), StoreError> {
    let components: Vec<Component> = rel.components().collect();
    let Some((last, dirs)) = components.split_last() else {
        return Err(bad_path(rel, "path is empty".into()));
    };
    for &component in dirs {
        let name = plain_component(rel, component)?;
        validate_name(name).map_err(|e| bad_path(rel, e.to_string()))?;
    }
    let file = plain_component(rel, *last)?;
    let (stem, ext) = match file.rsplit_once('.') {
        Some((stem, ext)) => (stem, Some(ext)),
        None => (file, None),
    };
    validate_name(stem).map_err(|e| bad_path(rel, e.to_string()))?;
    if let Some(ext) = ext {
        let ok = (1..=8).contains(&ext.len())
            && ext
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit());
        if !ok {
            return Err(bad_path(
                rel,
                format!("extension {ext:?} must be 1-8 characters from a-z, 0-9"),
            ));
        }
    }
    Ok(())
}

fn plain_component<'a>(rel: &'a Path, component: Component<'a>) -> Result<&'a str, StoreError> {
    match component {
        Component::Normal(name) => name
            .to_str()
            .ok_or_else(|| bad_path(rel, "component is not UTF-8".into())),
        Component::ParentDir => Err(bad_path(rel, "'..' is not allowed".into())),
        Component::CurDir => Err(bad_path(rel, "'.' is not allowed".into())),
        Component::RootDir | Component::Prefix(_) => {
            Err(bad_path(rel, "absolute paths are not allowed".into()))
        }
    }
}

fn bad_path(rel: &Path, why: String) -> StoreError {
    StoreError::BadPath {
        path: rel.to_path_buf(),
        why,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_cannot_escape() {
        for good in [
            "classes/cup.json",
            "robots/panda.urdf",
            "exemplars/cup/pour/ab12.json",
        ] {
            assert!(check_rel(Path::new(good)).is_ok(), "{good}");
        }
        for bad in [
            "",
            "../x.json",
            "classes/../../etc/passwd",
            "/etc/passwd",
            "classes/Cup.json",
            "classes/.hidden.json",
            "./classes/cup.json",
            "classes/cup.JSON",
            "a b/c.json",
        ] {
            assert!(
                matches!(check_rel(Path::new(bad)), Err(StoreError::BadPath { .. })),
                "{bad:?} should be refused"
            );
        }
    }
}
