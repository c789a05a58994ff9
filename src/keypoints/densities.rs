//! Part densities of a class (`"densities"` in `models/classes/<class>.json`), for the
//! planner's mass estimate (P4, see `grasp::mass`); not part of the paper.
//!
//! A surface or volume point belongs to the part of its nearest skeleton link, the rule by
//! which the task models assign points to links (`nearest_link`), so a hammer's head is steel
//! and its handle wood wherever the keypoints put them.

use super::{nearest_link, ClassDef, KeypointError, Keypoints3d};
use crate::geometry::Point3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Per-part material densities and the part each link's points belong to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartDensities {
    /// Density of each part, kg/m³.
    pub part_kg_m3: BTreeMap<String, f64>,
    /// The part of each link, in the order of the class's links.
    pub link_parts: Vec<String>,
    /// Parts made as shells (a spoon's bowl, a spatula's blade): how deep under the surface
    /// seen from above their material reaches, metres. A part not named here is solid.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub shell_m: BTreeMap<String, f64>,
}

impl ClassDef {
    /// Checks `densities` against the class: one part per link, every part named in the
    /// class's parts (when it lists any) and given a positive, finite density.
    pub(super) fn validate_densities(&self) -> Result<(), KeypointError> {
        let Some(d) = &self.densities else {
            return Ok(());
        };
        let bad = |why: String| KeypointError::BadDensities {
            class: self.name.clone(),
            why,
        };
        if d.link_parts.len() != self.links.len() {
            return Err(bad(format!(
                "link_parts names {} parts for {} links",
                d.link_parts.len(),
                self.links.len()
            )));
        }
        for (part, kg_m3) in &d.part_kg_m3 {
            if !(kg_m3.is_finite() && *kg_m3 > 0.0) {
                return Err(bad(format!("part {part:?} has density {kg_m3} kg/m³")));
            }
            if !self.parts.is_empty() && !self.parts.contains(part) {
                return Err(bad(format!("{part:?} is not one of the class's parts")));
            }
        }
        if let Some(part) = d.link_parts.iter().find(|p| !d.part_kg_m3.contains_key(*p)) {
            return Err(bad(format!("link part {part:?} has no density")));
        }
        for (part, shell_m) in &d.shell_m {
            if !(shell_m.is_finite() && *shell_m > 0.0) {
                return Err(bad(format!(
                    "part {part:?} has shell thickness {shell_m} m"
                )));
            }
            if !d.part_kg_m3.contains_key(part) {
                return Err(bad(format!("shell part {part:?} has no density")));
            }
        }
        Ok(())
    }

    /// Shell thickness at `point`, metres, when the part of the nearest link is made as a
    /// shell (`shell_m`); `None` for a solid part, unplaced keypoints or no densities.
    pub fn shell_at(&self, keypoints: &Keypoints3d, point: &Point3) -> Option<f64> {
        let d = self.densities.as_ref()?;
        if d.shell_m.is_empty() {
            return None;
        }
        nearest_link(self, keypoints, point)
            .and_then(|(link, _)| d.link_parts.get(link))
            .and_then(|part| d.shell_m.get(part))
            .copied()
    }

    /// Density at `point`, kg/m³: the part of the nearest link whose keypoints are known,
    /// or the mean over the parts when none is. `None` when the class gives no densities.
    pub fn density_at(&self, keypoints: &Keypoints3d, point: &Point3) -> Option<f64> {
        let d = self.densities.as_ref()?;
        let of_link = nearest_link(self, keypoints, point)
            .and_then(|(link, _)| d.link_parts.get(link))
            .and_then(|part| d.part_kg_m3.get(part));
        match of_link {
            Some(kg_m3) => Some(*kg_m3),
            None if d.part_kg_m3.is_empty() => None,
            None => Some(d.part_kg_m3.values().sum::<f64>() / d.part_kg_m3.len() as f64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hammer() -> ClassDef {
        serde_json::from_str(include_str!("../../models/classes/hammer.json")).unwrap()
    }

    #[test]
    fn the_hammer_head_is_steel_and_its_handle_wood() {
        let class = hammer();
        class.validate().unwrap();
        let keypoints: Keypoints3d = [
            ("handle_start", Point3::new(-0.15, 0.0, 0.01)),
            ("handle_end", Point3::new(0.1, 0.0, 0.01)),
            ("head", Point3::new(0.1, 0.05, 0.01)),
        ]
        .into_iter()
        .map(|(n, p)| (n.to_string(), p))
        .collect();
        let at = |x, y| class.density_at(&keypoints, &Point3::new(x, y, 0.01));
        assert_eq!(at(-0.1, 0.0), Some(700.0));
        assert_eq!(at(0.1, 0.04), Some(7850.0));
        // No keypoints: the mean of the parts.
        assert_eq!(
            class.density_at(&Keypoints3d::new(), &Point3::origin()),
            Some((700.0 + 7850.0) / 2.0)
        );
    }

    #[test]
    fn the_spoon_is_a_steel_shell_thinner_in_the_bowl_than_in_the_handle() {
        let class: ClassDef =
            serde_json::from_str(include_str!("../../models/classes/spoon.json")).unwrap();
        class.validate().unwrap();
        let keypoints: Keypoints3d = [
            ("handle_start", Point3::new(0.0, 0.0, 0.005)),
            ("handle_end", Point3::new(0.12, 0.0, 0.008)),
            ("bowl", Point3::new(0.18, 0.0, 0.01)),
        ]
        .into_iter()
        .map(|(n, p)| (n.to_string(), p))
        .collect();
        let handle = Point3::new(0.05, 0.0, 0.006);
        let bowl = Point3::new(0.16, 0.01, 0.01);
        assert_eq!(class.shell_at(&keypoints, &handle), Some(0.0025));
        assert_eq!(class.shell_at(&keypoints, &bowl), Some(0.0015));
        assert_eq!(class.density_at(&keypoints, &bowl), Some(7850.0));
        // A class without shells is solid everywhere.
        assert_eq!(hammer().shell_at(&keypoints, &bowl), None);
    }

    #[test]
    fn inconsistent_densities_are_rejected_with_reasons() {
        let mut class = hammer();
        let d = class.densities.as_mut().unwrap();
        d.link_parts.pop();
        assert!(class
            .validate()
            .unwrap_err()
            .to_string()
            .contains("2 links"));
        let mut class = hammer();
        let d = class.densities.as_mut().unwrap();
        d.part_kg_m3.insert("head".into(), -1.0);
        assert!(class
            .validate()
            .unwrap_err()
            .to_string()
            .contains("density -1"));
        let mut class = hammer();
        let d = class.densities.as_mut().unwrap();
        d.shell_m.insert("head".into(), 0.0);
        assert!(class
            .validate()
            .unwrap_err()
            .to_string()
            .contains("shell thickness 0"));
        let mut class = hammer();
        let d = class.densities.as_mut().unwrap();
        d.link_parts[0] = "claw".into();
        assert!(class
            .validate()
            .unwrap_err()
            .to_string()
            .contains("\"claw\""));
    }
}
