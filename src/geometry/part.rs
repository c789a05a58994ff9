//! A labelled part of an object's mesh. It lives here, below both the capture format (whose
//! ground truth stores part labels) and the simulator (which makes them), so neither of
//! those modules has to import the other.

/// A named part of an object and the density of its material.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// Part label, e.g. `handle`.
    pub name: String,
    /// Density of the part's material, kg/m³.
    pub density_kg_m3: f64,
}
