//! The directory backend: [`StateStore`] over the JSON files of a [`ModelStore`], with the
//! layout and atomic-write discipline the store has always had.

use super::backend::{
    exemplar_dir, model_path, model_version_of, ExemplarChange, ExemplarDoc, ModelDoc,
    ModelVersions, OutcomeDoc, StateStore,
};
use super::{validate_name, write_atomic, ModelStore, StoreError};
use crate::keypoints::ClassDef;
use std::collections::BTreeMap;
use std::path::PathBuf;

impl ModelStore {
    fn exemplar_rel(class: &str, task: &str, id: &str) -> Result<PathBuf, StoreError> {
        validate_name(class)?;
        validate_name(task)?;
        validate_name(id)?;
        Ok(exemplar_dir(class, task).join(format!("{id}.json")))
    }

    fn records_dir(&self) -> Result<PathBuf, StoreError> {
        match self.outcomes_dir() {
            Some(dir) => Ok(dir.join("records")),
            None => Err(StoreError::BadPath {
                path: self.root().to_path_buf(),
                why: "this directory store was opened without an outcome directory".into(),
            }),
        }
    }
}

impl StateStore for ModelStore {
    fn location(&self) -> String {
        format!("dir:{}", self.root().display())
    }

    fn classes(&self) -> Result<BTreeMap<String, ClassDef>, StoreError> {
        ModelStore::classes(self)
    }

    fn put_class(&self, class: &ClassDef) -> Result<(), StoreError> {
        self.write_class(class)
    }

    fn exemplar_ids(&self, class: &str, task: &str) -> Result<Vec<String>, StoreError> {
        validate_name(class)?;
        validate_name(task)?;
        let dir = exemplar_dir(class, task);
        let mut ids: Vec<String> = self
            .list(&dir)?
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .filter_map(|p| p.file_stem().and_then(|s| s.to_str()).map(str::to_string))
            .collect();
        ids.sort();
        Ok(ids)
    }

    fn exemplar_json(&self, class: &str, task: &str, id: &str) -> Result<Vec<u8>, StoreError> {
        let path = self.path(&Self::exemplar_rel(class, task, id)?)?;
        std::fs::read(&path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                StoreError::NotFound { path: path.clone() }
            } else {
                StoreError::Io {
                    path: path.clone(),
                    action: "read",
                    source,
                }
            }
        })
    }

    fn model_json(&self, class: &str, task: &str) -> Result<Option<Vec<u8>>, StoreError> {
        validate_name(class)?;
        validate_name(task)?;
        let path = self.path(&model_path(class, task))?;
        match std::fs::read(&path) {
            Ok(bytes) => Ok(Some(bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(StoreError::Io {
                path,
                action: "read",
                source,
            }),
        }
    }

    fn commit_model(
        &self,
        change: ExemplarChange<'_>,
        model: ModelDoc<'_>,
    ) -> Result<(), StoreError> {
        validate_name(model.class)?;
        validate_name(model.task)?;
        // Exemplar first, model second: a crash between them leaves a model that lags its
        // exemplar files, which the registry refits at the next start.
        match change {
            ExemplarChange::None => {}
            ExemplarChange::Add(exemplar) => {
                let rel = Self::exemplar_rel(model.class, model.task, exemplar.id)?;
                self.write_bytes(&rel, exemplar.text)?;
            }
            ExemplarChange::Remove(id) => {
                self.remove(&Self::exemplar_rel(model.class, model.task, id)?)?;
            }
        }
        self.write_bytes(&model_path(model.class, model.task), model.text)
    }

    fn put_model_set(
        &self,
        model: ModelDoc<'_>,
        exemplars: &[ExemplarDoc<'_>],
    ) -> Result<bool, StoreError> {
        validate_name(model.class)?;
        validate_name(model.task)?;
        let stored = self.model_json(model.class, model.task)?;
        let mut wanted: Vec<&str> = exemplars.iter().map(|e| e.id).collect();
        wanted.sort_unstable();
        let present = self.exemplar_ids(model.class, model.task)?;
        if stored.as_deref() == Some(model.text) && present == wanted {
            return Ok(false);
        }
        if let Some(stored) = &stored {
            let at = self.root().join(model_path(model.class, model.task));
            let old = model_version_of(&at, model.class, model.task, stored)?;
            if old > model.version {
                return Err(StoreError::Conflict(format!(
                    "model {}/{} is at version {old} here, newer than the {} given",
                    model.class, model.task, model.version
                )));
            }
        }
        for exemplar in exemplars {
            let rel = Self::exemplar_rel(model.class, model.task, exemplar.id)?;
            self.write_bytes(&rel, exemplar.text)?;
        }
        for id in present.iter().filter(|id| !wanted.contains(&id.as_str())) {
            self.remove(&Self::exemplar_rel(model.class, model.task, id)?)?;
        }
        self.write_bytes(&model_path(model.class, model.task), model.text)?;
        Ok(true)
    }

    fn model_versions(&self) -> Result<ModelVersions, StoreError> {
        let mut versions = BTreeMap::new();
        for (name, class) in ModelStore::classes(self)? {
            for task in &class.tasks {
                let Some(text) = self.model_json(&name, task)? else {
                    continue;
                };
                let at = self.root().join(model_path(&name, task));
                let version = model_version_of(&at, &name, task, &text)?;
                versions.insert((name.clone(), task.clone()), version);
            }
        }
        Ok(versions)
    }

    fn outcomes(&self) -> Result<Vec<OutcomeDoc>, StoreError> {
        let dir = self.records_dir()?;
        let entries = match std::fs::read_dir(&dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => {
                return Err(StoreError::Io {
                    path: dir,
                    action: "list",
                    source,
                })
            }
        };
        let mut docs = Vec::new();
        for entry in entries {
            let path = entry
                .map_err(|source| StoreError::Io {
                    path: dir.clone(),
                    action: "list",
                    source,
                })?
                .path();
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            // Hidden files are a writer's temporaries.
            if name.starts_with('.') || !name.ends_with(".json") {
                continue;
            }
            let text = std::fs::read(&path).map_err(|source| StoreError::Io {
                path: path.clone(),
                action: "read",
                source,
            })?;
            let header: OutcomeHeader = super::model_store::parse_json(&path, &text)?;
            docs.push(OutcomeDoc {
                id: header.id,
                reported_unix_s: header.reported_unix_s,
                text,
            });
        }
        docs.sort_by(|a, b| {
            a.reported_unix_s
                .total_cmp(&b.reported_unix_s)
                .then(a.id.cmp(&b.id))
        });
        Ok(docs)
    }

    fn append_outcome(&self, outcome: &OutcomeDoc) -> Result<(), StoreError> {
        validate_name(&outcome.id)?;
        let dir = self.records_dir()?;
        let path = dir.join(format!("{}.json", outcome.id));
        if path.exists() {
            return Err(StoreError::Conflict(format!(
                "outcome {} is already stored",
                outcome.id
            )));
        }
        std::fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
            path: dir.clone(),
            action: "create directory",
            source,
        })?;
        write_atomic(&path, &outcome.text)
    }
}

/// The fields of an outcome record the store reads.
#[derive(serde::Deserialize)]
struct OutcomeHeader {
    id: String,
    reported_unix_s: f64,
}
