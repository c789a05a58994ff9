//! What the server loads from the model store at start: class definitions (and, with the
//! task-model registry, every (class, task) model), behind an `Arc` that uploads swap.

use super::errors::ServiceError;
use crate::grasp::Gripper;
use crate::keypoints::ClassDef;
use crate::robot::{Robot, URDF_RELATIVE_PATH};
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
    /// The arm (`robots/panda.urdf`).
    pub robot: Arc<Robot>,
    /// Grippers by file stem (`grippers/<name>.json`).
    pub grippers: BTreeMap<String, Arc<Gripper>>,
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
            classes: Arc::new(classes),
            robot: Arc::new(robot),
            grippers,
        })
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
    pub fn class(&self, name: &str) -> Result<&ClassDef, ServiceError> {
        self.classes.get(name).ok_or_else(|| {
            ServiceError::InvalidArgument(format!(
                "unknown object class {name:?}; this server knows {}",
                self.classes.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })
    }
}
