//! What the server loads from the model store at start: class definitions (and, with the
//! task-model registry, every (class, task) model), behind an `Arc` that uploads swap.

use super::errors::ServiceError;
use crate::keypoints::ClassDef;
use crate::store::ModelStore;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// The loaded model store.
pub struct Models {
    /// The store on disk.
    pub store: ModelStore,
    /// Class definitions by name.
    pub classes: Arc<BTreeMap<String, ClassDef>>,
}

impl Models {
    /// Opens the store and loads everything; errors name the file at fault.
    pub fn load(dir: &Path) -> Result<Models, ServiceError> {
        let store = ModelStore::open(dir)?;
        let classes = store.classes()?;
        if classes.is_empty() {
            return Err(ServiceError::Unavailable(format!(
                "model store {} has no class definitions",
                dir.display()
            )));
        }
        Ok(Models {
            store,
            classes: Arc::new(classes),
        })
    }

    /// Checks a gripper file exists under `grippers/` (it is loaded when planning).
    pub fn check_gripper(&self, name: &str) -> Result<(), ServiceError> {
        crate::store::validate_name(name)?;
        let rel = Path::new("grippers").join(format!("{name}.json"));
        if self.store.exists(&rel)? {
            Ok(())
        } else {
            Err(ServiceError::InvalidArgument(format!(
                "unknown gripper {name:?}: no models/grippers/{name}.json"
            )))
        }
    }

    /// The definition of a class; INVALID_ARGUMENT naming the known classes otherwise.
    pub fn class(&self, name: &str) -> Result<&ClassDef, ServiceError> {
        self.classes.get(name).ok_or_else(|| {
            ServiceError::InvalidArgument(format!(
                "unknown object class {name:?}; this server knows {}",
                self.classes.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })
    }
}
