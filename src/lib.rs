//! keygrasp: task-specific grasp planning for a robot arm, after Robson and Sridharan,
//! "A Keypoint-based Object Representation for Generating Task-specific Grasps".
//!
//! The crate is a core library plus thin transports. Data flows through the core as
//! values, one stage at a time:
//!
//! ```text
//! camera::Frame ─▶ fusion (pSDF, eq. 1) ─▶ geometry::Surface ─┐
//!        └─ 2-D keypoints ─▶ keypoints (triangulation) ───────┼─▶ task_model (T_i, eq. 5–6)
//!                                                             └─▶ grasp (P1–P3, eq. 2–4) ─▶ grasps
//! ```
//!
//! `pipeline` chains the stages; `service` (gRPC and HTTP) and the CLI only convert and
//! call it. No module outside `service` knows about the network. `tools` holds what runs
//! offline only (generating the shipped models from the simulator); `tests/module_graph.rs`
//! keeps the module graph acyclic and the simulator out of the runtime.

#![warn(missing_docs)]

pub mod camera;
pub mod capture;
pub mod completion;
pub mod eval;
pub mod fusion;
pub mod geometry;
pub mod grasp;
pub mod keypoints;
pub mod names;
pub mod outcomes;
pub mod pipeline;
pub mod robot;
pub mod segment;
pub mod service;
pub mod sim;
pub mod store;
pub mod task_model;
pub mod tools;
pub mod viz;
