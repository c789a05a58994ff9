//! What the server loads from the model store at start — class definitions, every (class,
//! task) task model, the arm and the grippers — and the hot swap of task models.
//!
//! Readers take the current registry `Arc` (a pointer copy under a read lock held for
//! nanoseconds) and keep it for the whole request, so a plan in flight finishes with the
//! models it started with. Uploads are serialised by a writer lock: the registry is cloned
//! (cheap: models sit behind `Arc`s), the clone validates, stores and refits, and only then
//! replaces the current one. A failed upload changes nothing.
//!
//! The run-time state (classes, exemplars, models) lives in a [`StateStore`]: the `models/`
//! directory or a database shared by a fleet. With a shared store, [`Models::catch_up`]
//! takes in the versions other replicas committed (on their notification, or on
//! reconnecting after missing some), and an upload catches up first, so it refits on top of
//! the newest version; only the replica that received the upload trains.

use super::errors::ServiceError;
use super::sessions::lock;
use crate::grasp::Gripper;
use crate::keypoints::ClassDef;
use crate::robot::{Robot, URDF_RELATIVE_PATH};
use crate::store::{ModelStore, StateStore};
use crate::task_model::{AddedExemplar, Exemplar, ModelRegistry, TaskModel};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex, RwLock};

/// One row of the model listing.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModelRow {
    /// Object class.
    pub class: String,
    /// Task.
    pub task: String,
    /// `"<class>/<task>"` of the model that scores (another class's when borrowed).
    pub model_id: String,
    /// Its version (0 when no model is trained).
    pub version: u64,
    /// Exemplars it was trained on.
    pub exemplar_ids: Vec<String>,
    /// True when borrowed from another class (H2).
    pub borrowed: bool,
}

/// The loaded model store.
pub struct Models {
    /// The shipped files: the arm and the grippers (and, with the directory backend, the
    /// run-time state too).
    pub files: ModelStore,
    /// Where classes, exemplars and models are read and committed.
    pub state: Arc<dyn StateStore>,
    registry: RwLock<Arc<ModelRegistry>>,
    writer: Mutex<()>,
    /// The arm (`robots/panda.urdf`).
    pub robot: Arc<Robot>,
    /// Grippers by file stem (`grippers/<name>.json`).
    pub grippers: BTreeMap<String, Arc<Gripper>>,
}

impl Models {
    /// Opens the directory store and loads everything; errors name the file at fault.
    pub fn load(dir: &Path) -> Result<Models, ServiceError> {
        let store = ModelStore::open(dir)?;
        Self::load_with_state(dir, Arc::new(store))
    }

    /// Loads the arm and grippers from `dir` and the run-time state from `state`.
    pub fn load_with_state(dir: &Path, state: Arc<dyn StateStore>) -> Result<Models, ServiceError> {
        let store = ModelStore::open(dir)?;
        // A writer killed mid-upload leaves a temporary file and a model that does not list
        // the exemplar it stored: both are put right before anything is served.
        for path in store.remove_stale_temp_files()? {
            tracing::warn!(path = %path.display(), "removed a stale temporary file");
        }
        let mut registry = ModelRegistry::load(&*state)?;
        for r in registry.reconcile(&*state) {
            match &r.result {
                Ok(model) => {
                    tracing::warn!(model = %model.id(), version = model.version, "model refitted: it lagged its exemplar files")
                }
                Err(err) => {
                    tracing::error!(class = %r.class, task = %r.task, error = %err, "model lags its exemplar files and cannot be refitted")
                }
            }
        }
        if registry.classes().is_empty() {
            return Err(ServiceError::Unavailable(format!(
                "model store {} has no class definitions",
                state.location()
            )));
        }
        let robot = Robot::from_urdf(&store.path(Path::new(URDF_RELATIVE_PATH))?)?;
        let mut grippers = BTreeMap::new();
        for rel in store.list(Path::new("grippers"))? {
            if rel.extension().and_then(|e| e.to_str()) != Some("json") {
                continue;
            }
            let Some(stem) = rel.file_stem().and_then(|s| s.to_str()) else {
                continue;
            };
            let gripper = Gripper::load(&store.path(&rel)?)?;
            grippers.insert(stem.to_string(), Arc::new(gripper));
        }
        if grippers.is_empty() {
            return Err(ServiceError::Unavailable(format!(
                "model store {} has no gripper in grippers/",
                dir.display()
            )));
        }
        Ok(Models {
            files: store,
            state,
            registry: RwLock::new(Arc::new(registry)),
            writer: Mutex::new(()),
            robot: Arc::new(robot),
            grippers,
        })
    }

    /// The current registry; keep it for the whole request.
    pub fn registry(&self) -> Arc<ModelRegistry> {
        self.registry
            .read()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .clone()
    }

    fn swap(&self, next: ModelRegistry) {
        *self
            .registry
            .write()
            .unwrap_or_else(|poisoned| poisoned.into_inner()) = Arc::new(next);
    }

    /// A gripper by name; INVALID_ARGUMENT naming the known ones otherwise.
    pub fn gripper(&self, name: &str) -> Result<&Arc<Gripper>, ServiceError> {
        self.grippers.get(name).ok_or_else(|| {
            ServiceError::InvalidArgument(format!(
                "unknown gripper {name:?}; this server has {}",
                self.grippers.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })
    }

    /// The definition of a class; INVALID_ARGUMENT naming the known classes otherwise.
    pub fn class(&self, name: &str) -> Result<Arc<ClassDef>, ServiceError> {
        let registry = self.registry();
        registry.classes().get(name).cloned().ok_or_else(|| {
            ServiceError::InvalidArgument(format!(
                "unknown object class {name:?}; this server knows {}",
                registry
                    .classes()
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })
    }

    /// Every (class, task) and the model that serves it.
    pub fn rows(&self) -> Vec<ModelRow> {
        let registry = self.registry();
        let mut rows = Vec::new();
        for (name, class) in registry.classes() {
            for task in &class.tasks {
                let row = match registry.resolve(name, task) {
                    Ok(resolved) => ModelRow {
                        class: name.clone(),
                        task: task.clone(),
                        model_id: resolved.model_id(),
                        version: resolved.version(),
                        exemplar_ids: resolved.model.exemplar_ids.clone(),
                        borrowed: resolved.is_borrowed(),
                    },
                    Err(_) => ModelRow {
                        class: name.clone(),
                        task: task.clone(),
                        model_id: String::new(),
                        version: 0,
                        exemplar_ids: Vec::new(),
                        borrowed: class.borrow.contains_key(task),
                    },
                };
                rows.push(row);
            }
        }
        rows
    }

    /// Every trained model as (`class/task`, version), for the metric series registered at
    /// start.
    pub fn model_versions(&self) -> Vec<(String, u64)> {
        self.registry()
            .models()
            .values()
            .map(|m| (m.id(), m.version))
            .collect()
    }

    /// Stores an exemplar, refits its model and swaps it in (blocking: call off the runtime).
    pub fn add_exemplar(&self, exemplar: Exemplar) -> Result<AddedExemplar, ServiceError> {
        let _writer = lock(&self.writer);
        self.catch_up_locked_if_shared()?;
        let mut next = (*self.registry()).clone();
        let added = next.add_exemplar(&*self.state, exemplar)?;
        self.swap(next);
        Ok(added)
    }

    /// Deletes an exemplar, refits its model and swaps it in (blocking).
    pub fn delete_exemplar(&self, id: &str) -> Result<Arc<TaskModel>, ServiceError> {
        crate::store::validate_name(id)?;
        let _writer = lock(&self.writer);
        self.catch_up_locked_if_shared()?;
        let mut next = (*self.registry()).clone();
        let model = next.delete_exemplar(&*self.state, id)?;
        self.swap(next);
        Ok(model)
    }

    /// A stored exemplar.
    pub fn exemplar(&self, id: &str) -> Result<Exemplar, ServiceError> {
        crate::store::validate_name(id)?;
        Ok(self.registry().get_exemplar(&*self.state, id)?)
    }

    /// Takes in every model version the store holds that this replica does not serve yet
    /// (blocking). Returns the (`class/task`, version) pairs swapped in.
    pub fn catch_up(&self) -> Result<Vec<(String, u64)>, ServiceError> {
        let _writer = lock(&self.writer);
        self.catch_up_locked()
    }

    /// Reloads the whole registry when the stored class definitions differ from the ones
    /// served (a class added, changed or removed in the database): classes decide which
    /// models exist and which borrow, so every model is read again with them; nothing is
    /// retrained. Returns the names of the classes that changed (none: nothing swapped).
    pub fn reload_classes(&self) -> Result<Vec<String>, ServiceError> {
        let _writer = lock(&self.writer);
        let stored = self.state.classes()?;
        let current = self.registry();
        let mut changed: Vec<String> = stored
            .iter()
            .filter(|(name, def)| current.classes().get(*name).map(|c| &**c) != Some(*def))
            .map(|(name, _)| name.clone())
            .collect();
        changed.extend(
            current
                .classes()
                .keys()
                .filter(|name| !stored.contains_key(*name))
                .cloned(),
        );
        if changed.is_empty() {
            return Ok(changed);
        }
        if stored.is_empty() {
            return Err(ServiceError::Unavailable(format!(
                "model store {} has no class definitions left; keeping the served ones",
                self.state.location()
            )));
        }
        let next = ModelRegistry::load(&*self.state)?;
        self.swap(next);
        Ok(changed)
    }

    fn catch_up_locked_if_shared(&self) -> Result<(), ServiceError> {
        if self.state.is_shared() {
            self.catch_up_locked()?;
        }
        Ok(())
    }

    fn catch_up_locked(&self) -> Result<Vec<(String, u64)>, ServiceError> {
        let stored = self.state.model_versions()?;
        let current = self.registry();
        let mut next: Option<ModelRegistry> = None;
        let mut swapped = Vec::new();
        for ((class, task), version) in stored {
            let serving = current
                .models()
                .get(&(class.clone(), task.clone()))
                .map(|m| m.version);
            // A class this replica was not started with needs a restart to be served.
            if serving == Some(version) || !current.classes().contains_key(&class) {
                continue;
            }
            let registry = next.get_or_insert_with(|| (*current).clone());
            if let Some(model) = registry.load_stored(&*self.state, &class, &task)? {
                swapped.push((model.id(), model.version));
            }
        }
        if let Some(next) = next {
            self.swap(next);
        }
        Ok(swapped)
    }
}
