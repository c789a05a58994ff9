//! What the server loads from the model store at start — class definitions, every (class,
//! task) task model, the arm and the grippers — and the hot swap of task models.
//!
//! Readers take the current registry `Arc` (a pointer copy under a read lock held for
//! nanoseconds) and keep it for the whole request, so a plan in flight finishes with the
//! models it started with. Uploads are serialised by a writer lock: the registry is cloned
//! (cheap: models sit behind `Arc`s), the clone validates, stores and refits, and only then
//! replaces the current one. A failed upload changes nothing.

use super::errors::ServiceError;
use super::sessions::lock;
use crate::grasp::Gripper;
use crate::keypoints::ClassDef;
use crate::robot::{Robot, URDF_RELATIVE_PATH};
use crate::store::ModelStore;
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
    /// The store on disk.
    pub store: ModelStore,
    registry: RwLock<Arc<ModelRegistry>>,
    writer: Mutex<()>,
    /// The arm (`robots/panda.urdf`).
    pub robot: Arc<Robot>,
    /// Grippers by file stem (`grippers/<name>.json`).
    pub grippers: BTreeMap<String, Arc<Gripper>>,
}

impl Models {
    /// Opens the store and loads everything; errors name the file at fault.
    pub fn load(dir: &Path) -> Result<Models, ServiceError> {
        let store = ModelStore::open(dir)?;
        // A writer killed mid-upload leaves a temporary file and a model that does not list
        // the exemplar it stored: both are put right before anything is served.
        for path in store.remove_stale_temp_files()? {
            tracing::warn!(path = %path.display(), "removed a stale temporary file");
        }
        let mut registry = ModelRegistry::load(&store)?;
        for r in registry.reconcile(&store) {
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
                dir.display()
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
            store,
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
        let mut next = (*self.registry()).clone();
        let added = next.add_exemplar(&self.store, exemplar)?;
        self.swap(next);
        Ok(added)
    }

    /// Deletes an exemplar, refits its model and swaps it in (blocking).
    pub fn delete_exemplar(&self, id: &str) -> Result<Arc<TaskModel>, ServiceError> {
        crate::store::validate_name(id)?;
        let _writer = lock(&self.writer);
        let mut next = (*self.registry()).clone();
        let model = next.delete_exemplar(&self.store, id)?;
        self.swap(next);
        Ok(model)
    }

    /// A stored exemplar.
    pub fn exemplar(&self, id: &str) -> Result<Exemplar, ServiceError> {
        crate::store::validate_name(id)?;
        Ok(self.registry().get_exemplar(&self.store, id)?)
    }
}
