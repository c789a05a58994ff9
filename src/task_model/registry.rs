//! Every task model of a model store, with borrowing between classes (hypothesis H2) and the
//! hot-retraining core the HTTP service wraps.
//!
//! The registry is a value: cloning it is cheap (class definitions and models sit behind
//! `Arc`s), so the service keeps the current registry in an `Arc`, clones it to apply an
//! upload (validation, storing and refitting happen on the clone, off the request path) and
//! swaps the new one in; plans in flight keep the models they resolved. Writers must be
//! serialised by the caller (one upload at a time), readers never wait.
//!
//! The registry reads and writes through a [`StateStore`] (the `models/` directory or
//! PostgreSQL). An upload trains first and stores afterwards, the exemplar and the new model
//! version in one [`StateStore::commit_model`], so a rejected upload stores nothing.

use super::exemplar::Exemplar;
use super::model::TaskModel;
use super::train::{train_with, TrainConfig};
use super::TaskModelError;
use crate::geometry::Point3;
use crate::keypoints::{ClassDef, Keypoints3d};
use crate::store::{validate_name, ExemplarChange, ExemplarDoc, ModelDoc, StateStore, StoreError};

pub use crate::store::{exemplar_dir, model_path};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// All class definitions and (class, task) models of a store.
#[derive(Debug, Clone)]
pub struct ModelRegistry {
    classes: Arc<BTreeMap<String, Arc<ClassDef>>>,
    models: BTreeMap<(String, String), Arc<TaskModel>>,
    exemplars: BTreeMap<String, (String, String)>,
    train_config: TrainConfig,
}

/// A model ready to score a class, after following a borrow.
#[derive(Debug, Clone)]
pub struct ResolvedModel {
    /// The class asked for.
    pub class: String,
    /// The task asked for.
    pub task: String,
    /// The model (possibly another class's).
    pub model: Arc<TaskModel>,
    /// The class definition the model was trained on.
    pub model_class: Arc<ClassDef>,
    /// For a borrowed model: our keypoint name → the model class's keypoint name.
    pub keypoint_map: Option<BTreeMap<String, String>>,
}

impl ResolvedModel {
    /// `"<class>/<task>"` of the model actually used (e.g. `screwdriver/tool_use` for a brush).
    pub fn model_id(&self) -> String {
        self.model.id()
    }

    /// Version of the model actually used.
    pub fn version(&self) -> u64 {
        self.model.version
    }

    /// True when the model belongs to another class (H2).
    pub fn is_borrowed(&self) -> bool {
        self.keypoint_map.is_some()
    }

    /// Keypoints needed, in the asking class's names.
    pub fn required_keypoints(&self) -> Vec<String> {
        let needed = self.model.required_keypoints();
        match &self.keypoint_map {
            None => needed,
            Some(map) => map
                .iter()
                .filter(|(_, theirs)| needed.contains(theirs))
                .map(|(ours, _)| ours.clone())
                .collect(),
        }
    }

    /// `T_i` for every surface point, with keypoints named as the asking class names them.
    pub fn score(
        &self,
        surface_points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError> {
        match &self.keypoint_map {
            None => self
                .model
                .score(&self.model_class, surface_points, keypoints),
            Some(map) => {
                let renamed: Keypoints3d = map
                    .iter()
                    .filter_map(|(ours, theirs)| keypoints.get(ours).map(|p| (theirs.clone(), *p)))
                    .collect();
                self.model
                    .score(&self.model_class, surface_points, &renamed)
                    .map_err(|e| match e {
                        TaskModelError::MissingKeypoints { missing, .. } => {
                            TaskModelError::MissingKeypoints {
                                class: self.class.clone(),
                                task: self.task.clone(),
                                missing: missing
                                    .iter()
                                    .map(|theirs| {
                                        map.iter()
                                            .find(|(_, t)| *t == theirs)
                                            .map_or(theirs.clone(), |(ours, _)| ours.clone())
                                    })
                                    .collect(),
                            }
                        }
                        other => other,
                    })
            }
        }
    }
}

/// What an upload produced.
#[derive(Debug, Clone)]
pub struct AddedExemplar {
    /// The stored exemplar's id.
    pub exemplar_id: String,
    /// The refitted model (version one higher than before).
    pub model: Arc<TaskModel>,
}

/// One (class, task) that [`ModelRegistry::reconcile`] found out of step with its files.
#[derive(Debug)]
pub struct Reconciled {
    /// Object class.
    pub class: String,
    /// Task.
    pub task: String,
    /// The refitted model, or why it could not be refitted.
    pub result: Result<Arc<TaskModel>, TaskModelError>,
}

/// The change of a (class, task)'s exemplars a refit goes with.
#[derive(Debug, Clone, Copy)]
enum Change<'a> {
    None,
    Add(&'a Exemplar),
    Remove(&'a str),
}

/// The text a model is stored as: pretty JSON and a newline, as the directory writes it.
pub fn model_text(model: &TaskModel) -> Result<Vec<u8>, StoreError> {
    json_text(&model_path(&model.class, &model.task), model)
}

fn json_text<T: serde::Serialize>(at: &Path, value: &T) -> Result<Vec<u8>, StoreError> {
    let mut text = serde_json::to_vec_pretty(value).map_err(|e| StoreError::Serialise {
        path: at.to_path_buf(),
        message: e.to_string(),
    })?;
    text.push(b'\n');
    Ok(text)
}

/// Parses a stored model and checks it is the (class, task) it is stored under.
pub fn parse_model(
    at: &Path,
    class: &str,
    task: &str,
    text: &[u8],
) -> Result<TaskModel, TaskModelError> {
    let model: TaskModel = serde_json::from_slice(text).map_err(|e| StoreError::BadField {
        path: at.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    if model.class != class || model.task != task {
        return Err(TaskModelError::Mismatch {
            what: format!("model {}", at.display()),
            expected: format!("{class}/{task}"),
            got: model.id(),
        });
    }
    Ok(model)
}

/// One stored exemplar, checked to be the (class, task) it is stored under.
pub fn read_exemplar(
    store: &dyn StateStore,
    class: &str,
    task: &str,
    id: &str,
) -> Result<Exemplar, TaskModelError> {
    let text = store.exemplar_json(class, task, id)?;
    let at =
        Path::new(&store.location()).join(exemplar_dir(class, task).join(format!("{id}.json")));
    let exemplar: Exemplar = serde_json::from_slice(&text).map_err(|e| StoreError::BadField {
        path: at.clone(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    if exemplar.class != class || exemplar.task != task {
        return Err(TaskModelError::Mismatch {
            what: format!("exemplar {}", at.display()),
            expected: format!("{class}/{task}"),
            got: format!("{}/{}", exemplar.class, exemplar.task),
        });
    }
    Ok(exemplar)
}

impl ModelRegistry {
    /// Loads every class definition, every stored model and the exemplar index.
    pub fn load(store: &dyn StateStore) -> Result<Self, TaskModelError> {
        Self::load_with(store, TrainConfig::default())
    }

    /// As [`ModelRegistry::load`], retraining with `train_config` from then on.
    pub fn load_with(
        store: &dyn StateStore,
        train_config: TrainConfig,
    ) -> Result<Self, TaskModelError> {
        let classes: BTreeMap<String, Arc<ClassDef>> = store
            .classes()?
            .into_iter()
            .map(|(name, def)| (name, Arc::new(def)))
            .collect();
        let mut models = BTreeMap::new();
        let mut exemplars = BTreeMap::new();
        for (name, class) in &classes {
            for task in &class.tasks {
                if class.borrow.contains_key(task) {
                    continue;
                }
                validate_name(name)?;
                validate_name(task)?;
                if let Some(text) = store.model_json(name, task)? {
                    let at = Path::new(&store.location()).join(model_path(name, task));
                    let model = parse_model(&at, name, task, &text)?;
                    models.insert((name.clone(), task.clone()), Arc::new(model));
                }
                for id in store.exemplar_ids(name, task)? {
                    exemplars.insert(id, (name.clone(), task.clone()));
                }
            }
        }
        Ok(ModelRegistry {
            classes: Arc::new(classes),
            models,
            exemplars,
            train_config,
        })
    }

    /// Class definitions by name.
    pub fn classes(&self) -> &BTreeMap<String, Arc<ClassDef>> {
        &self.classes
    }

    /// One class definition.
    pub fn class(&self, name: &str) -> Result<&Arc<ClassDef>, TaskModelError> {
        self.classes
            .get(name)
            .ok_or_else(|| TaskModelError::UnknownClass(name.to_string()))
    }

    /// Every trained model, by (class, task).
    pub fn models(&self) -> &BTreeMap<(String, String), Arc<TaskModel>> {
        &self.models
    }

    /// Ids of the stored exemplars of (class, task), sorted.
    pub fn exemplar_ids(&self, class: &str, task: &str) -> Vec<String> {
        self.exemplars
            .iter()
            .filter(|(_, (c, t))| c == class && t == task)
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// The model that scores `class` for `task`, following the class's `borrow` (H2).
    pub fn resolve(&self, class: &str, task: &str) -> Result<ResolvedModel, TaskModelError> {
        let def = self.class(class)?;
        if !def.tasks.iter().any(|t| t == task) {
            return Err(TaskModelError::UnknownTask {
                class: class.to_string(),
                task: task.to_string(),
                supported: def.tasks.join(", "),
            });
        }
        let (owner, keypoint_map) = match def.borrow.get(task) {
            None => (def.clone(), None),
            Some(borrow) => {
                let owner = self.class(&borrow.class)?.clone();
                let ours_to_theirs = borrow
                    .keypoint_map
                    .iter()
                    .map(|(theirs, ours)| (ours.clone(), theirs.clone()))
                    .collect();
                (owner, Some(ours_to_theirs))
            }
        };
        let model = self
            .models
            .get(&(owner.name.clone(), task.to_string()))
            .ok_or_else(|| TaskModelError::NoModel {
                class: owner.name.clone(),
                task: task.to_string(),
            })?
            .clone();
        Ok(ResolvedModel {
            class: class.to_string(),
            task: task.to_string(),
            model,
            model_class: owner,
            keypoint_map,
        })
    }

    /// Validates `exemplar`, stores it atomically, refits its (class, task) from all its
    /// stored exemplars and stores the model with the version increased. On any failure the
    /// store and the registry are left as they were.
    pub fn add_exemplar(
        &mut self,
        store: &dyn StateStore,
        exemplar: Exemplar,
    ) -> Result<AddedExemplar, TaskModelError> {
        let class = self.class(&exemplar.class)?.clone();
        exemplar.validate(&class)?;
        validate_name(&exemplar.class)?;
        validate_name(&exemplar.task)?;
        let exemplar = exemplar.with_id();
        if self.exemplars.contains_key(&exemplar.id) {
            return Err(TaskModelError::ExemplarExists(exemplar.id));
        }
        let (class_name, task) = (exemplar.class.clone(), exemplar.task.clone());
        let model = self.refit(store, &class, &task, Change::Add(&exemplar))?;
        self.exemplars
            .insert(exemplar.id.clone(), (class_name, task));
        Ok(AddedExemplar {
            exemplar_id: exemplar.id,
            model,
        })
    }

    /// Removes a stored exemplar and refits its model. The last exemplar of a model cannot
    /// be deleted (that would leave the task without a model).
    pub fn delete_exemplar(
        &mut self,
        store: &dyn StateStore,
        id: &str,
    ) -> Result<Arc<TaskModel>, TaskModelError> {
        let (class_name, task) = self
            .exemplars
            .get(id)
            .cloned()
            .ok_or_else(|| TaskModelError::ExemplarNotFound(id.to_string()))?;
        if self.exemplar_ids(&class_name, &task).len() <= 1 {
            return Err(TaskModelError::LastExemplar {
                id: id.to_string(),
                class: class_name,
                task,
            });
        }
        let class = self.class(&class_name)?.clone();
        let model = self.refit(store, &class, &task, Change::Remove(id))?;
        self.exemplars.remove(id);
        Ok(model)
    }

    /// Makes every model's `exemplar_ids` match the exemplar files on disk, refitting the
    /// (class, task)s where they differ. A writer killed between storing an exemplar (or
    /// removing one) and storing the refitted model leaves exactly that difference; the
    /// exemplar was validated before it was written, so refitting with it is what the
    /// interrupted upload would have done (a retried upload then finds it stored).
    ///
    /// Returns one entry per (class, task) looked at and changed: the refitted model, or
    /// the error that kept it stale (the old model keeps serving).
    pub fn reconcile(&mut self, store: &dyn StateStore) -> Vec<Reconciled> {
        let mut out = Vec::new();
        let classes: Vec<Arc<ClassDef>> = self.classes.values().cloned().collect();
        for class in classes {
            for task in &class.tasks {
                if class.borrow.contains_key(task) {
                    continue;
                }
                let on_disk = self.exemplar_ids(&class.name, task);
                let key = (class.name.clone(), task.clone());
                let indexed = self.models.get(&key).map(|m| m.exemplar_ids.clone());
                let consistent = match &indexed {
                    Some(ids) => *ids == on_disk,
                    None => on_disk.is_empty(),
                };
                // With no exemplar left there is nothing to refit from: keep the model.
                if consistent || on_disk.is_empty() {
                    continue;
                }
                let result = self.refit(store, &class, task, Change::None);
                out.push(Reconciled {
                    class: class.name.clone(),
                    task: task.clone(),
                    result,
                });
            }
        }
        out
    }

    /// Replaces (class, task)'s model and exemplar index with what `store` holds now: how a
    /// replica takes in a version another replica committed. Returns the model, `None` if
    /// the store has none.
    pub fn load_stored(
        &mut self,
        store: &dyn StateStore,
        class: &str,
        task: &str,
    ) -> Result<Option<Arc<TaskModel>>, TaskModelError> {
        let def = self.class(class)?.clone();
        if !def.tasks.iter().any(|t| t == task) {
            return Err(TaskModelError::UnknownTask {
                class: class.to_string(),
                task: task.to_string(),
                supported: def.tasks.join(", "),
            });
        }
        let Some(text) = store.model_json(class, task)? else {
            return Ok(None);
        };
        let at = Path::new(&store.location()).join(model_path(class, task));
        let model = Arc::new(parse_model(&at, class, task, &text)?);
        let ids = store.exemplar_ids(class, task)?;
        self.exemplars
            .retain(|_, (c, t)| !(c.as_str() == class && t.as_str() == task));
        for id in ids {
            self.exemplars
                .insert(id, (class.to_string(), task.to_string()));
        }
        self.models
            .insert((class.to_string(), task.to_string()), model.clone());
        Ok(Some(model))
    }

    /// A stored exemplar by id.
    pub fn get_exemplar(
        &self,
        store: &dyn StateStore,
        id: &str,
    ) -> Result<Exemplar, TaskModelError> {
        let (class, task) = self
            .exemplars
            .get(id)
            .ok_or_else(|| TaskModelError::ExemplarNotFound(id.to_string()))?;
        read_exemplar(store, class, task, id)
    }

    /// Refits (class, task) from its stored exemplars and stores the model if its content
    /// changed (version + 1); an unchanged refit keeps the stored file byte for byte.
    pub fn retrain(
        &mut self,
        store: &dyn StateStore,
        class: &str,
        task: &str,
    ) -> Result<Arc<TaskModel>, TaskModelError> {
        let def = self.class(class)?.clone();
        if let Some(borrow) = def.borrow.get(task) {
            return Err(TaskModelError::Borrowed {
                class: class.to_string(),
                task: task.to_string(),
                from: borrow.class.clone(),
            });
        }
        self.refit(store, &def, task, Change::None)
    }

    /// Trains (class, task) from its stored exemplars with `change` applied, and commits the
    /// model with the change. A refit that gives the stored model back unchanged (same text,
    /// same version) with no exemplar change stores nothing.
    fn refit(
        &mut self,
        store: &dyn StateStore,
        class: &ClassDef,
        task: &str,
        change: Change<'_>,
    ) -> Result<Arc<TaskModel>, TaskModelError> {
        let mut exemplars = read_exemplars(store, &class.name, task)?;
        match change {
            Change::None => {}
            Change::Add(exemplar) => {
                exemplars.push(exemplar.clone());
                exemplars.sort_by(|a, b| a.id.cmp(&b.id));
            }
            Change::Remove(id) => {
                let before = exemplars.len();
                exemplars.retain(|e| e.id != id);
                if exemplars.len() == before {
                    return Err(TaskModelError::ExemplarNotFound(id.to_string()));
                }
            }
        }
        let key = (class.name.clone(), task.to_string());
        let previous = self.models.get(&key).cloned();
        let previous_version = previous.as_ref().map_or(0, |m| m.version);
        let model = train_with(
            class,
            task,
            &exemplars,
            previous_version,
            &self.train_config,
        )?;
        if let (Some(old), Change::None) = (&previous, change) {
            let mut same = model.clone();
            same.version = old.version;
            // Compare as text with what is stored: a model read back from JSON need not give
            // back the last bit of every float (the mixture also renormalises its weights).
            let stored = store.model_json(&class.name, task)?;
            if stored.is_some() && stored == model_text(&same).ok() {
                return Ok(old.clone());
            }
        }
        let model_json = model_text(&model)?;
        let added_json = match change {
            Change::Add(e) => Some((
                e.id.as_str(),
                json_text(&exemplar_dir(&e.class, &e.task), e)?,
            )),
            _ => None,
        };
        let store_change = match (change, &added_json) {
            (Change::Add(_), Some((id, text))) => ExemplarChange::Add(ExemplarDoc { id, text }),
            (Change::Remove(id), _) => ExemplarChange::Remove(id),
            _ => ExemplarChange::None,
        };
        store.commit_model(
            store_change,
            ModelDoc {
                class: &model.class,
                task: &model.task,
                version: model.version,
                text: &model_json,
            },
        )?;
        let model = Arc::new(model);
        self.models.insert(key, model.clone());
        Ok(model)
    }
}

/// Every stored exemplar of (class, task), in id order.
pub fn read_exemplars(
    store: &dyn StateStore,
    class: &str,
    task: &str,
) -> Result<Vec<Exemplar>, TaskModelError> {
    validate_name(class)?;
    validate_name(task)?;
    store
        .exemplar_ids(class, task)?
        .iter()
        .map(|id| read_exemplar(store, class, task, id))
        .collect()
}
