//! The directory backend: [`StateStore`] over the JSON files of a [`ModelStore`], with the
//! layout and atomic-write discipline the store has always had.

use super::backend::{parse_model, ExemplarChange, ModelVersions, StateStore};
use super::{validate_name, ModelStore, StoreError};
use crate::keypoints::ClassDef;
use crate::outcomes::OutcomeRecord;
use crate::task_model::{exemplar_dir, model_path, Exemplar, TaskModel};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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

    fn exemplar(&self, class: &str, task: &str, id: &str) -> Result<Exemplar, StoreError> {
        let rel = Self::exemplar_rel(class, task, id)?;
        let exemplar: Exemplar = self.read_json(&rel)?;
        if exemplar.class != class || exemplar.task != task {
            return Err(StoreError::Invalid {
                path: self.root().join(&rel),
                why: format!(
                    "stored under {class}/{task} but is an exemplar of {}/{}",
                    exemplar.class, exemplar.task
                ),
            });
        }
        Ok(exemplar)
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
        model: &TaskModel,
    ) -> Result<(), StoreError> {
        validate_name(&model.class)?;
        validate_name(&model.task)?;
        // Exemplar first, model second: a crash between them leaves a model that lags its
        // exemplar files, which the registry refits at the next start.
        match change {
            ExemplarChange::None => {}
            ExemplarChange::Add(exemplar) => {
                let rel = Self::exemplar_rel(&exemplar.class, &exemplar.task, &exemplar.id)?;
                self.write_json(&rel, exemplar)?;
            }
            ExemplarChange::Remove(id) => {
                self.remove(&Self::exemplar_rel(&model.class, &model.task, id)?)?;
            }
        }
        self.write_json(&model_path(&model.class, &model.task), model)
    }

    fn put_model_set(
        &self,
        model: &TaskModel,
        text: &[u8],
        exemplars: &[Exemplar],
    ) -> Result<bool, StoreError> {
        validate_name(&model.class)?;
        validate_name(&model.task)?;
        let stored = self.model_json(&model.class, &model.task)?;
        let mut wanted: Vec<&str> = exemplars.iter().map(|e| e.id.as_str()).collect();
        wanted.sort_unstable();
        let present = self.exemplar_ids(&model.class, &model.task)?;
        if stored.as_deref() == Some(text) && present == wanted {
            return Ok(false);
        }
        if let Some(stored) = &stored {
            let rel = model_path(&model.class, &model.task);
            let old = parse_model(&self.root().join(rel), &model.class, &model.task, stored)?;
            if old.version > model.version {
                return Err(StoreError::Conflict(format!(
                    "model {} is at version {} here, newer than the {} given",
                    old.id(),
                    old.version,
                    model.version
                )));
            }
        }
        for exemplar in exemplars {
            let rel = Self::exemplar_rel(&model.class, &model.task, &exemplar.id)?;
            self.write_json(&rel, exemplar)?;
        }
        for id in present.iter().filter(|id| !wanted.contains(&id.as_str())) {
            self.remove(&Self::exemplar_rel(&model.class, &model.task, id)?)?;
        }
        self.write_bytes(&model_path(&model.class, &model.task), text)?;
        Ok(true)
    }

    fn model_versions(&self) -> Result<ModelVersions, StoreError> {
        let mut versions = BTreeMap::new();
        for (name, class) in ModelStore::classes(self)? {
            for task in &class.tasks {
                let Some(text) = self.model_json(&name, task)? else {
                    continue;
                };
                let rel = model_path(&name, task);
                let model = parse_model(&self.root().join(rel), &name, task, &text)?;
                versions.insert((name.clone(), task.clone()), model.version);
            }
        }
        Ok(versions)
    }

    fn outcomes(&self) -> Result<Vec<OutcomeRecord>, StoreError> {
        let dir = self.records_dir()?;
        let mut records: Vec<OutcomeRecord> =
            crate::outcomes::read_json_dir(&dir).map_err(|e| match e {
                crate::outcomes::OutcomeError::Store(s) => s,
                other => StoreError::Invalid {
                    path: dir.clone(),
                    why: other.to_string(),
                },
            })?;
        records.sort_by(|a, b| a.reported_unix_s.total_cmp(&b.reported_unix_s));
        Ok(records)
    }

    fn append_outcome(&self, record: &OutcomeRecord) -> Result<(), StoreError> {
        validate_name(&record.id)?;
        let path = self.records_dir()?.join(format!("{}.json", record.id));
        if path.exists() {
            return Err(StoreError::Conflict(format!(
                "outcome {} is already stored",
                record.id
            )));
        }
        crate::outcomes::write_json(&path, record).map_err(|e| match e {
            crate::outcomes::OutcomeError::Store(s) => s,
            other => StoreError::Invalid {
                path: path.clone(),
                why: other.to_string(),
            },
        })
    }
}

/// Parses `dir:<path>` (or a bare path) into the directory it names.
pub fn dir_of(spec: &str) -> Option<&Path> {
    let rest = spec.strip_prefix("dir:").unwrap_or(spec);
    if rest.is_empty() || rest.starts_with("postgres://") || rest.starts_with("postgresql://") {
        None
    } else {
        Some(Path::new(rest))
    }
}
