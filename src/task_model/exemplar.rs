//! Exemplars: one expert demonstration of where to grasp an object for a task (the blue
//! points of the paper's Fig. 3 and 4), with the object's 3-D keypoints.
//!
//! The paper trains from a single exemplar per class; one is enough here too and more refine
//! the model. An exemplar's id is derived from its content (FNV-1a over its canonical JSON),
//! so re-uploading the same demonstration gives the same id on every machine.

use super::TaskModelError;
use crate::geometry::Point3;
use crate::keypoints::{ClassDef, Keypoints3d};
use serde::{Deserialize, Serialize};

/// Keypoints closer than this are taken to coincide: a link that short has no direction.
pub const MIN_KEYPOINT_SEPARATION_M: f64 = 1e-3;

/// One demonstration of good grasp points for (class, task).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Exemplar {
    /// Content-derived id (`ex-` + 16 hex digits); empty on upload, filled by [`Exemplar::with_id`].
    #[serde(default)]
    pub id: String,
    /// Object class.
    pub class: String,
    /// Task the grasp points are good for.
    pub task: String,
    /// The object's semantic keypoints, world frame, metres.
    pub keypoints: Keypoints3d,
    /// Good fingertip locations on the object's surface, world frame, metres.
    pub grasp_points: Vec<Point3>,
    /// Points of the whole object surface (needed where a link frame falls back to the
    /// eigenvectors of the object's points, sec. III-C).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_points: Option<Vec<Point3>>,
}

/// The fields the id is computed from (everything but the id itself).
#[derive(Serialize)]
struct Content<'a> {
    class: &'a str,
    task: &'a str,
    keypoints: &'a Keypoints3d,
    grasp_points: &'a [Point3],
    surface_points: &'a Option<Vec<Point3>>,
}

impl Exemplar {
    /// The id this exemplar's content hashes to.
    pub fn content_id(&self) -> String {
        let content = Content {
            class: &self.class,
            task: &self.task,
            keypoints: &self.keypoints,
            grasp_points: &self.grasp_points,
            surface_points: &self.surface_points,
        };
        // Serialising plain numbers and strings into a Vec cannot fail; an empty buffer
        // would still give a (constant) id rather than a panic.
        let bytes = serde_json::to_vec(&content).unwrap_or_default();
        format!("ex-{:016x}", fnv1a64(&bytes))
    }

    /// The exemplar with its id set from its content.
    pub fn with_id(mut self) -> Self {
        self.id = self.content_id();
        self
    }

    /// Checks the exemplar against its class definition: the class and task exist and the
    /// class owns the task (not borrowed), every keypoint of the class is given and no other,
    /// nothing is NaN, there is at least one grasp point and no two keypoints coincide.
    pub fn validate(&self, class: &ClassDef) -> Result<(), TaskModelError> {
        if self.class != class.name {
            return Err(TaskModelError::Mismatch {
                what: "exemplar class".into(),
                expected: class.name.clone(),
                got: self.class.clone(),
            });
        }
        if !class.tasks.iter().any(|t| t == &self.task) {
            return Err(TaskModelError::UnknownTask {
                class: class.name.clone(),
                task: self.task.clone(),
                supported: class.tasks.join(", "),
            });
        }
        if let Some(borrow) = class.borrow.get(&self.task) {
            return Err(TaskModelError::Borrowed {
                class: class.name.clone(),
                task: self.task.clone(),
                from: borrow.class.clone(),
            });
        }
        for name in self.keypoints.keys() {
            if !class.keypoints.iter().any(|k| k == name) {
                return Err(TaskModelError::UnknownKeypoint {
                    class: class.name.clone(),
                    name: name.clone(),
                });
            }
        }
        let missing: Vec<String> = class
            .keypoints
            .iter()
            .filter(|k| !self.keypoints.contains_key(*k))
            .cloned()
            .collect();
        if !missing.is_empty() {
            return Err(TaskModelError::MissingKeypoints {
                class: class.name.clone(),
                task: self.task.clone(),
                missing,
            });
        }
        for (name, p) in &self.keypoints {
            check_finite(p, || format!("keypoint {name:?}"))?;
        }
        if self.grasp_points.is_empty() {
            return Err(TaskModelError::NoGraspPoints);
        }
        for (i, p) in self.grasp_points.iter().enumerate() {
            check_finite(p, || format!("grasp point {i}"))?;
        }
        for (i, p) in self.surface_points.iter().flatten().enumerate() {
            check_finite(p, || format!("surface point {i}"))?;
        }
        let named: Vec<(&String, &Point3)> = self.keypoints.iter().collect();
        for (i, (a, pa)) in named.iter().enumerate() {
            for (b, pb) in &named[i + 1..] {
                let distance_m = (*pa - *pb).norm();
                if distance_m < MIN_KEYPOINT_SEPARATION_M {
                    return Err(TaskModelError::CoincidingKeypoints {
                        a: (*a).clone(),
                        b: (*b).clone(),
                        distance_mm: distance_m * 1e3,
                    });
                }
            }
        }
        Ok(())
    }
}

fn check_finite(p: &Point3, what: impl FnOnce() -> String) -> Result<(), TaskModelError> {
    if p.coords.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(TaskModelError::NotFinite(what()))
    }
}

/// 64-bit FNV-1a: tiny, stable across platforms and releases (unlike `DefaultHasher`).
fn fnv1a64(bytes: &[u8]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ b as u64).wrapping_mul(PRIME))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_matches_reference_values() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn id_depends_on_content_only() {
        let mut keypoints = Keypoints3d::new();
        keypoints.insert("top".into(), Point3::new(0.0, 0.0, 0.1));
        let a = Exemplar {
            id: String::new(),
            class: "cup".into(),
            task: "pour".into(),
            keypoints,
            grasp_points: vec![Point3::new(0.04, 0.0, 0.05)],
            surface_points: None,
        };
        let mut b = a.clone();
        b.id = "whatever".into();
        assert_eq!(a.content_id(), b.content_id());
        assert!(a.content_id().starts_with("ex-") && a.content_id().len() == 19);
        b.grasp_points[0].x += 1e-6;
        assert_ne!(a.content_id(), b.content_id());
    }
}
