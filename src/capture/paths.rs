//! Where the files a capture names may be: inside its directory, after every symlink is
//! followed. Checking the text of a path (no `..`, not absolute) is not enough: a symlink
//! `frames/000-depth.png -> /etc/shadow` passes that check, so every path is canonicalised
//! and must still lie under the canonical capture directory.

use super::CaptureError;
use std::path::{Component, Path, PathBuf};

/// A capture directory, canonicalised once.
#[derive(Debug, Clone)]
pub(super) struct CaptureDir {
    /// As the caller gave it (for error messages).
    given: PathBuf,
    /// After `canonicalize`.
    canonical: PathBuf,
}

impl CaptureDir {
    /// Canonicalises `dir`; an error if it does not exist or cannot be resolved.
    pub(super) fn open(dir: &Path) -> Result<CaptureDir, CaptureError> {
        let canonical = dir.canonicalize().map_err(|source| CaptureError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        Ok(CaptureDir {
            given: dir.to_path_buf(),
            canonical,
        })
    }

    /// `rel` joined to the directory as the caller named it (for messages).
    pub(super) fn shown(&self, rel: &str) -> PathBuf {
        self.given.join(rel)
    }

    /// The canonical path of a capture-relative file, refusing absolute paths, `..`, and
    /// anything that resolves (through symlinks) outside the directory. A file that does
    /// not exist is an I/O error naming it; a path that leaves the directory is an error on
    /// `field` of `json_path`.
    pub(super) fn resolve(
        &self,
        rel: &str,
        json_path: &Path,
        field: &str,
    ) -> Result<PathBuf, CaptureError> {
        let refuse = |why: String| CaptureError::Field {
            path: json_path.to_path_buf(),
            field: field.to_string(),
            why,
        };
        if rel.is_empty() {
            return Err(refuse("path is empty".into()));
        }
        let path = Path::new(rel);
        if path
            .components()
            .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir))
        {
            return Err(refuse(format!(
                "path {rel:?} must be relative to the capture directory and stay inside it"
            )));
        }
        let resolved =
            self.canonical
                .join(path)
                .canonicalize()
                .map_err(|source| CaptureError::Io {
                    path: self.given.join(path),
                    source,
                })?;
        if !resolved.starts_with(&self.canonical) {
            return Err(refuse(format!(
                "path {rel:?} resolves to {} outside the capture directory {} (a symlink?)",
                resolved.display(),
                self.canonical.display()
            )));
        }
        Ok(resolved)
    }
}
