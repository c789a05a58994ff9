//! Real scanned objects (YCB google_16k scans) as sim objects, so the renderer, the judge
//! and the evaluation run on real shapes as well as on the procedural ones (sec. IV-A used
//! real objects; this is the nearest the simulation gets).
//!
//! What a scan lacks is data in `models/ycb/objects.json`, one entry per object:
//! - its class (the knife counts as a screwdriver, the spatula as a spoon) and its true
//!   keypoints in the class file's vocabulary, in the scan frame (metres);
//! - part labels as rules over each triangle's centroid and normal, relative to an axis
//!   between two keypoints (coordinate along it, distance from it, normal components);
//!   the first rule that matches names the triangle;
//! - materials: which parts each is made of and its nominal density. The object's real
//!   (YCB) mass is split between materials in proportion to nominal density × volume, so a
//!   hammer's steel head outweighs its wooden handle and the total is the real one.
//!
//! Where a material boundary runs, the scan is cut into closed solids (`cut.rs`), so the
//! divergence-theorem mass properties of `sim` stay exact. The scan is then tilted to the
//! pose in which it rests on a table (the scans lie as scanned, a knife's blade dips below
//! z = 0), put on z = 0 and centred on x = y = 0 like the procedural objects.
//!
//! Departures: densities are effective ones (the real mass over the scanned volume; a
//! scan's shell is thicker than a spoon's steel, and the mug's scan is partly filled
//! inside); a scan that is not watertight (mug, spoon) gets no cuts and one material, and
//! its volume by the divergence theorem is only as good as its holes are small.

mod cut;

use super::{MassProperties, Part, SimError, SimObject};
use crate::geometry::stl::read_stl;
use crate::geometry::{Isometry3, Point3, TriMesh, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The data file, relative to the model directory.
pub const YCB_CATALOG_FILE: &str = "ycb/objects.json";

/// Instance number of the first catalogue object: YCB objects are numbered apart from the
/// procedural instances (0–99) so a trial's instance never mistakes one for the other.
pub const YCB_INSTANCE_BASE: u32 = 1000;

/// Corners closer than this weld into one vertex (the scans repeat corners exactly; this
/// only absorbs float noise), metres.
const WELD_TOLERANCE_M: f64 = 1e-7;

/// The catalogue of scanned objects.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YcbCatalog {
    /// Where the scans come from and their licence.
    pub source: String,
    /// The objects, in table order.
    pub objects: Vec<YcbEntry>,
}

/// One scanned object's data.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YcbEntry {
    /// YCB id, also the scan's file stem (`025_mug`).
    pub id: String,
    /// Object class whose models plan for it.
    pub class: String,
    /// Real mass, grams (the YCB object set's figure).
    pub mass_g: f64,
    /// True keypoints in the scan frame, metres.
    pub keypoints: BTreeMap<String, [f64; 3]>,
    /// The axis the part rules and material cuts are measured along.
    pub axis: AxisSpec,
    /// Labelling rules, first match wins; the last should match everything.
    pub parts: Vec<PartRule>,
    /// Materials and the parts made of each.
    pub materials: Vec<Material>,
    /// Coordinates along the axis (fractions of its length) of planes across it where the
    /// scan is cut into closed solids; each connected solid then takes the material of its
    /// parts (all of them must be of one material).
    #[serde(default)]
    pub cuts: Vec<f64>,
    /// Why the data is as it is.
    #[serde(default)]
    pub note: String,
}

/// An axis from one keypoint to another.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Keypoint at coordinate 0.
    pub from: String,
    /// Keypoint at coordinate 1.
    pub to: String,
}

/// One labelling rule: every given range must hold (ranges are inclusive).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartRule {
    /// Part label.
    pub name: String,
    /// Coordinate along the axis, fractions of its length.
    #[serde(default)]
    pub t: Option<[f64; 2]>,
    /// Distance from the axis line, metres.
    #[serde(default)]
    pub radial_m: Option<[f64; 2]>,
    /// Component of the triangle's normal along the outward radial direction.
    #[serde(default)]
    pub normal_radial: Option<[f64; 2]>,
    /// Component of the triangle's normal along the axis.
    #[serde(default)]
    pub normal_axial: Option<[f64; 2]>,
}

/// A material and the parts made of it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Name (`steel`).
    pub name: String,
    /// Nominal density, kg/m³ (only ratios between materials matter).
    pub nominal_density_kg_m3: f64,
    /// Part labels made of it.
    pub parts: Vec<String>,
}

/// A scanned object ready for the sim, with what the data file derived.
#[derive(Debug, Clone)]
pub struct YcbObject {
    /// YCB id.
    pub id: String,
    /// The object in its frame (resting on z = 0, bounding box centred on x = y = 0).
    pub object: SimObject,
    /// The object frame from the scan frame.
    pub object_from_scan: Isometry3,
    /// True for the triangles of the internal caps between materials (not scan surface).
    pub cap_triangle: Vec<bool>,
    /// Mass of each material (with the parts it makes), kg: the real mass split by
    /// nominal density × volume.
    pub material_mass_kg: BTreeMap<String, f64>,
}

impl YcbObject {
    /// The scan's own surface, without the internal caps, in the object frame.
    pub fn surface_mesh(&self) -> TriMesh {
        TriMesh {
            vertices: self.object.mesh.vertices.clone(),
            triangles: (0..self.object.mesh.triangles.len())
                .filter(|&t| !self.cap_triangle[t])
                .map(|t| self.object.mesh.triangles[t])
                .collect(),
        }
    }
}

fn bad(id: &str, why: impl std::fmt::Display) -> SimError {
    SimError::BadParameter(format!("YCB object {id}: {why}"))
}

impl YcbCatalog {
    /// Reads and checks the catalogue file.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::BadParameter(format!("{}: {e}", path.display())))?;
        let catalog: YcbCatalog = serde_json::from_str(&text)
            .map_err(|e| SimError::BadParameter(format!("{}: {e}", path.display())))?;
        for entry in &catalog.objects {
            entry.validate()?;
        }
        Ok(catalog)
    }

    /// The entry of `id` and its position in the catalogue.
    pub fn entry(&self, id: &str) -> Result<(usize, &YcbEntry), SimError> {
        self.objects
            .iter()
            .enumerate()
            .find(|(_, e)| e.id == id)
            .ok_or_else(|| {
                let known: Vec<&str> = self.objects.iter().map(|e| e.id.as_str()).collect();
                SimError::BadParameter(format!("no YCB object {id:?} (known: {known:?})"))
            })
    }

    /// Builds object `id` from its scan `<scan_dir>/<id>.stl`.
    pub fn build(&self, id: &str, scan_dir: &Path) -> Result<YcbObject, SimError> {
        let (index, entry) = self.entry(id)?;
        entry.build(scan_dir, YCB_INSTANCE_BASE + index as u32)
    }
}

impl YcbEntry {
    fn validate(&self) -> Result<(), SimError> {
        let id = &self.id;
        if !(self.mass_g.is_finite() && self.mass_g > 0.0) {
            return Err(bad(id, format!("mass {} g must be positive", self.mass_g)));
        }
        for name in [&self.axis.from, &self.axis.to] {
            if !self.keypoints.contains_key(name) {
                return Err(bad(id, format!("axis keypoint {name:?} is not a keypoint")));
            }
        }
        if let Some((name, _)) = self
            .keypoints
            .iter()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            return Err(bad(id, format!("keypoint {name:?} is not finite")));
        }
        if self.materials.is_empty() {
            return Err(bad(id, "at least one material is needed"));
        }
        if self.cuts.windows(2).any(|w| w[0] >= w[1]) || self.cuts.iter().any(|c| !c.is_finite()) {
            return Err(bad(id, "cuts must be finite and increasing"));
        }
        for m in &self.materials {
            if !(m.nominal_density_kg_m3.is_finite() && m.nominal_density_kg_m3 > 0.0) {
                return Err(bad(
                    id,
                    format!("material {} needs a positive density", m.name),
                ));
            }
        }
        for rule in &self.parts {
            let owners = self
                .materials
                .iter()
                .filter(|m| m.parts.contains(&rule.name));
            if owners.count() != 1 {
                return Err(bad(
                    id,
                    format!("part {:?} must belong to exactly one material", rule.name),
                ));
            }
        }
        Ok(())
    }

    fn keypoint(&self, name: &str) -> Point3 {
        let p = self.keypoints.get(name).copied().unwrap_or_default();
        Point3::new(p[0], p[1], p[2])
    }

    /// Builds the sim object from the scan in `scan_dir`.
    pub fn build(&self, scan_dir: &Path, instance: u32) -> Result<YcbObject, SimError> {
        self.validate()?;
        let id = &self.id;
        let path: PathBuf = scan_dir.join(format!("{id}.stl"));
        let scan = read_stl(&path, WELD_TOLERANCE_M).map_err(|e| bad(id, e))?;
        let origin = self.keypoint(&self.axis.from);
        let span = self.keypoint(&self.axis.to) - origin;
        let length_m = span.norm();
        if length_m < 1e-3 {
            return Err(bad(id, "the axis keypoints are less than 1 mm apart"));
        }
        let axis = span / length_m;

        // Closed solids: the pieces between cuts, split into connected components.
        let mut pieces = vec![scan];
        if !self.cuts.is_empty() && !pieces[0].is_closed() {
            return Err(bad(
                id,
                "the scan is not watertight, so it cannot be cut into materials",
            ));
        }
        for &t in &self.cuts {
            let mut next = Vec::new();
            for piece in pieces {
                let plane_point = origin + span * t;
                let straddles = piece
                    .vertices
                    .iter()
                    .any(|v| (v - plane_point).dot(&axis) > 0.0)
                    && piece
                        .vertices
                        .iter()
                        .any(|v| (v - plane_point).dot(&axis) < 0.0);
                if !straddles {
                    next.push(piece);
                    continue;
                }
                let halves = cut::cut(&piece, &plane_point, &axis)
                    .map_err(|why| bad(id, format!("cut at t = {t}: {why}")))?;
                next.extend(halves.meshes);
            }
            pieces = next;
        }
        let solids: Vec<TriMesh> = pieces.iter().flat_map(cut::components).collect();
        let on_a_cut = |p: &Point3| {
            let t = (p - origin).dot(&axis) / length_m;
            self.cuts.iter().any(|c| ((t - c) * length_m).abs() < 1e-9)
        };

        // Labels; each solid takes the material of its parts.
        let mut part_index: BTreeMap<String, u16> = BTreeMap::new();
        let mut parts: Vec<Part> = Vec::new();
        let mut mesh = TriMesh::default();
        let mut triangle_part = Vec::new();
        let mut cap_triangle = Vec::new();
        let mut material_volume_m3 = vec![0.0; self.materials.len()];
        for solid in &solids {
            let volume = solid.signed_volume_m3();
            let mut labels = Vec::with_capacity(solid.triangles.len());
            for t in 0..solid.triangles.len() {
                let corners = solid.corners(t);
                let cap = corners.iter().all(on_a_cut);
                let mut normal = solid.triangle_normal(t);
                let mut centroid =
                    Point3::from((corners[0].coords + corners[1].coords + corners[2].coords) / 3.0);
                if cap {
                    // a cap is labelled as the solid just behind it
                    centroid -= normal * 1e-3;
                    normal = -normal;
                }
                let name = self
                    .label(&centroid, &normal, &origin, &axis, length_m)
                    .ok_or_else(|| {
                        bad(
                            id,
                            format!("no part rule matches the triangle at {centroid:?}"),
                        )
                    })?;
                labels.push((name, cap));
            }
            let owner = |name: &str| {
                self.materials
                    .iter()
                    .position(|m| m.parts.iter().any(|p| p == name))
            };
            let first = labels
                .first()
                .and_then(|(n, _)| owner(n))
                .ok_or_else(|| bad(id, "an empty solid"))?;
            if let Some((stray, _)) = labels.iter().find(|(n, _)| owner(n) != Some(first)) {
                return Err(bad(
                    id,
                    format!(
                        "a solid of {volume:.3e} m³ has {} parts and {stray} parts (materials {} and another): add or move a cut",
                        labels[0].0, self.materials[first].name
                    ),
                ));
            }
            material_volume_m3[first] += volume;
            for (name, cap) in labels {
                let next = parts.len() as u16;
                let index = *part_index.entry(name.to_string()).or_insert_with(|| {
                    parts.push(Part {
                        name: name.to_string(),
                        density_kg_m3: self.materials[first].nominal_density_kg_m3,
                    });
                    next
                });
                triangle_part.push(index);
                cap_triangle.push(cap);
            }
            mesh.append(solid);
        }
        if let Some((m, v)) = self
            .materials
            .iter()
            .zip(&material_volume_m3)
            .find(|(_, v)| !v.is_finite() || **v <= 0.0)
        {
            return Err(bad(
                id,
                format!(
                    "material {} has volume {v} m³ (no part of it, or an inside-out scan)",
                    m.name
                ),
            ));
        }
        // The real mass, split in proportion to nominal density × volume.
        let nominal_kg: f64 = self
            .materials
            .iter()
            .zip(&material_volume_m3)
            .map(|(m, v)| m.nominal_density_kg_m3 * v)
            .sum();
        let scale = self.mass_g * 1e-3 / nominal_kg;
        parts.iter_mut().for_each(|p| p.density_kg_m3 *= scale);

        let in_scan = SimObject {
            class: self.class.clone(),
            instance,
            mesh,
            triangle_part,
            parts,
            keypoints: self
                .keypoints
                .keys()
                .map(|n| (n.clone(), self.keypoint(n)))
                .collect(),
        };
        let MassProperties { centre_of_mass, .. } = in_scan.mass_properties();
        let (roll, pitch) = cut::resting_tilt(&in_scan.mesh.vertices, &centre_of_mass);
        let tilt = Isometry3::rotation(
            nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0).scaled_axis(),
        );
        let tilted = in_scan.mesh.transformed(&tilt);
        let (lo, hi) = tilted.bounds().ok_or(crate::geometry::MeshError::Empty)?;
        let shift = Vector3::new(-0.5 * (lo.x + hi.x), -0.5 * (lo.y + hi.y), -lo.z);
        let object_from_scan = Isometry3::from_parts(shift.into(), tilt.rotation);
        let object = in_scan.placed(&object_from_scan, 1.0);
        let material_mass_kg = self
            .materials
            .iter()
            .zip(&material_volume_m3)
            .map(|(m, v)| (m.name.clone(), m.nominal_density_kg_m3 * scale * v))
            .collect();
        Ok(YcbObject {
            id: id.clone(),
            object,
            object_from_scan,
            cap_triangle,
            material_mass_kg,
        })
    }

    /// The first rule that holds for a triangle with this centroid and normal.
    fn label(
        &self,
        centroid: &Point3,
        normal: &Vector3,
        origin: &Point3,
        axis: &Vector3,
        length_m: f64,
    ) -> Option<&str> {
        let offset = centroid - origin;
        let along = offset.dot(axis);
        let radial = offset - axis * along;
        let radial_m = radial.norm();
        let outward = radial.try_normalize(1e-12).unwrap_or_default();
        let within = |range: &Option<[f64; 2]>, v: f64| range.is_none_or(|[a, b]| v >= a && v <= b);
        self.parts
            .iter()
            .find(|r| {
                within(&r.t, along / length_m)
                    && within(&r.radial_m, radial_m)
                    && within(&r.normal_radial, normal.dot(&outward))
                    && within(&r.normal_axial, normal.dot(axis))
            })
            .map(|r| r.name.as_str())
    }
}
