//! Offline tools that are not part of the running service: generating the shipped default
//! exemplars and task models from the simulator's training instances (`keygrasp
//! make-defaults`). The runtime modules never import the simulator; this one may.

pub mod defaults;

/// Why a tool failed.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// Building a procedural training object failed.
    #[error("simulation: {0}")]
    Sim(#[from] crate::sim::SimError),
    /// Training, storing or validating a model failed.
    #[error("{0}")]
    TaskModel(#[from] crate::task_model::TaskModelError),
    /// Reading or writing the model store failed.
    #[error("model store: {0}")]
    Store(#[from] crate::store::StoreError),
}
