//! The whole method as one call per step, shared by the CLI, the service and the evaluation.

pub mod perceive;
pub mod plan;
