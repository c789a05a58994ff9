//! Synthetic world: procedural objects of the paper's six classes (sec. IV-A b), Fig. 1
//! and 2(a)), their part densities and ground-truth keypoints.

/// The paper's six object classes.
pub const CLASSES: [&str; 6] = ["cup", "hammer", "screwdriver", "brush", "dustpan", "spoon"];

/// The instance whose exemplars train the shipped task models; evaluation uses 1, 2, 3.
pub const TRAINING_INSTANCE: u32 = 0;

/// A named part of an object and the density of its material.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// Part label, e.g. `handle`.
    pub name: String,
    /// Density of the part's material, kg/m³.
    pub density_kg_m3: f64,
}
