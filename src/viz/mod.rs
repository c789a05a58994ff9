//! Pictures a person can look at: surface heatmaps (like the paper's Fig. 3 and 4) and the
//! chosen grasp drawn as the gripper, rendered to PNG without any GUI dependency.

pub mod grasp;
pub mod heatmap;
