//! Grippers as data (`models/grippers/<name>.json`): a different hand is a new file, not new
//! code. All boxes are in the TCP frame (z = approach, y = closing axis); finger boxes are
//! given for the +y finger at zero opening and are mirrored for the −y finger.

use super::GraspError;
use crate::geometry::{Isometry3, PoseJson, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// An axis-aligned box in the TCP frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxSpec {
    /// Centre of the box, metres, TCP frame.
    pub centre_m: [f64; 3],
    /// Half extents along the TCP axes, metres (all positive).
    pub half_extents_m: [f64; 3],
}

/// The contact pad at the inner face of each finger.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PadSpec {
    /// Extent across the finger (TCP x), metres.
    pub width_m: f64,
    /// Extent along the finger (TCP z), metres; the pad is centred on the TCP's z = 0.
    pub height_m: f64,
    /// Coulomb friction coefficient of the pad on typical household objects. It also sets
    /// the planner's friction cone: half-angle atan(μ).
    pub friction_coefficient: f64,
    /// Radius of the patch a squeezed pad presses on a household object, metres: the
    /// torsional friction of a soft finger is (2/3)·μ·radius per newton of normal force.
    pub torsion_radius_m: f64,
}

/// A parallel-jaw gripper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    /// Name (the file stem by convention).
    pub name: String,
    /// Number of fingers; the planner handles 2 (parallel jaw).
    pub fingers: usize,
    /// Smallest distance between the pads, metres.
    pub opening_min_m: f64,
    /// Largest distance between the pads, metres.
    pub opening_max_m: f64,
    /// Finger pad size and friction.
    pub pad: PadSpec,
    /// Collision boxes of the palm and body, fixed in the TCP frame.
    pub palm_boxes: Vec<BoxSpec>,
    /// Collision box of the +y finger at zero opening (inner face, the pad, at y = 0); it moves by
    /// half the opening along +y, and is mirrored (y → −y) for the other finger.
    pub finger_box: BoxSpec,
    /// Further collision boxes of the +y finger, in the same convention as `finger_box`,
    /// that never touch first: the parts of the finger behind and above the pad (the Franka
    /// finger is cranked outward above its rubber tip). They move and mirror with the finger.
    #[serde(default)]
    pub finger_links: Vec<BoxSpec>,
    /// Pose of the TCP in the arm's flange frame.
    pub flange_from_tcp: PoseJson,
    /// Maximum continuous grip force, newtons.
    pub max_force_n: f64,
}

impl Gripper {
    /// Reads and validates a gripper file; errors name the file and what is wrong.
    pub fn load(path: &Path) -> Result<Gripper, GraspError> {
        let text = std::fs::read_to_string(path).map_err(|source| GraspError::GripperIo {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text).map_err(|e| match e {
            GraspError::GripperParse { message, .. } => GraspError::GripperParse {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    /// Parses and validates a gripper description from JSON text.
    pub fn from_json(text: &str) -> Result<Gripper, GraspError> {
        let gripper: Gripper =
            serde_json::from_str(text).map_err(|e| GraspError::GripperParse {
                path: "<json>".into(),
                message: e.to_string(),
            })?;
        gripper.validate()?;
        Ok(gripper)
    }

    /// The flange-to-TCP transform (validated by [`Gripper::validate`]).
    pub fn flange_from_tcp(&self) -> Result<Isometry3, GraspError> {
        self.flange_from_tcp
            .to_isometry()
            .map_err(|e| self.invalid(format!("flange_from_tcp: {e}")))
    }

    fn invalid(&self, reason: String) -> GraspError {
        GraspError::InvalidGripper {
            name: self.name.clone(),
            reason,
        }
    }

    /// Checks every value a planner relies on.
    pub fn validate(&self) -> Result<(), GraspError> {
        if self.fingers != 2 {
            return Err(self.invalid(format!(
                "{} fingers: the planner closes parallel two-finger grippers only",
                self.fingers
            )));
        }
        if !(self.opening_min_m.is_finite() && self.opening_max_m.is_finite()) {
            return Err(self.invalid("opening range is not finite".into()));
        }
        if self.opening_min_m < 0.0 {
            return Err(self.invalid(format!(
                "negative opening: opening_min_m = {} m",
                self.opening_min_m
            )));
        }
        if self.opening_max_m <= self.opening_min_m {
            return Err(self.invalid(format!(
                "inverted or empty opening range: opening_min_m = {} m, opening_max_m = {} m",
                self.opening_min_m, self.opening_max_m
            )));
        }
        let pad = &self.pad;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(pad.width_m) && positive(pad.height_m)) {
            return Err(self.invalid("pad width_m and height_m must be positive".into()));
        }
        if !(pad.friction_coefficient.is_finite() && pad.friction_coefficient > 0.0) {
            return Err(self.invalid("pad friction_coefficient must be positive".into()));
        }
        if !(positive(pad.torsion_radius_m)
            && pad.torsion_radius_m <= 0.5 * pad.width_m.max(pad.height_m))
        {
            return Err(self.invalid(format!(
                "pad torsion_radius_m = {} must be positive and fit on the pad",
                pad.torsion_radius_m
            )));
        }
        if !(self.max_force_n.is_finite() && self.max_force_n > 0.0) {
            return Err(self.invalid(format!(
                "non-positive grip force: max_force_n = {}",
                self.max_force_n
            )));
        }
        for (i, b) in self.palm_boxes.iter().enumerate() {
            check_box(b).map_err(|r| self.invalid(format!("palm box {i}: {r}")))?;
            if b.centre_m[2] + b.half_extents_m[2] > 0.0 {
                return Err(self.invalid(format!(
                    "palm box {i} reaches past the fingertips' plane (z > 0 in the TCP frame)"
                )));
            }
        }
        check_box(&self.finger_box).map_err(|r| self.invalid(format!("finger box: {r}")))?;
        if (self.finger_box.centre_m[1] - self.finger_box.half_extents_m[1]).abs() > 1e-6 {
            return Err(self.invalid(
                "finger box's inner face (the pad) must be at y = 0 at zero opening".into(),
            ));
        }
        for (i, b) in self.finger_links.iter().enumerate() {
            check_box(b).map_err(|r| self.invalid(format!("finger link {i}: {r}")))?;
            if b.centre_m[1] - b.half_extents_m[1] < -1e-6 {
                return Err(self.invalid(format!(
                    "finger link {i} reaches past the pad's plane towards the other finger"
                )));
            }
        }
        self.flange_from_tcp()?;
        Ok(())
    }

    /// Pad sample offsets (x, z) in the TCP frame used for the closing rays: the centre and
    /// four points at 80 % of the half extents, so an edge of the pad that meets the surface
    /// first is noticed.
    pub(crate) fn pad_ray_offsets(&self) -> [(f64, f64); 5] {
        let hx = 0.4 * self.pad.width_m;
        let hz = 0.4 * self.pad.height_m;
        [(0.0, 0.0), (hx, hz), (-hx, hz), (hx, -hz), (-hx, -hz)]
    }

    /// The pad's rays and one more on the fingertip's line ([`Gripper::fingertip_line_z_m`]):
    /// a part lower than the corner rays (a knife lying flat) is touched at all.
    pub(crate) fn fingertip_ray_offsets(&self) -> [(f64, f64); 6] {
        let [a, b, c, d, e] = self.pad_ray_offsets();
        [a, b, c, d, e, (0.0, self.fingertip_line_z_m())]
    }

    /// TCP z of the lowest line of the pad that can press on a surface: 0.5 mm inside the
    /// pad's edge at the fingertip, or the finger box's tip if that is nearer, metres.
    pub fn fingertip_line_z_m(&self) -> f64 {
        let pad_edge = 0.5 * self.pad.height_m;
        let tip = self.finger_box.centre_m[2] + self.finger_box.half_extents_m[2];
        (pad_edge.min(tip) - FINGERTIP_INSET_M).max(0.0)
    }

    /// TCP z of the fingertip (the finger box's end along the approach), metres.
    pub fn fingertip_z_m(&self) -> f64 {
        self.finger_box.centre_m[2] + self.finger_box.half_extents_m[2]
    }
}

/// How far inside the pad's fingertip edge the lowest closing ray runs, metres: the rubber's
/// rounded edge does not press.
const FINGERTIP_INSET_M: f64 = 0.0005;

fn check_box(b: &BoxSpec) -> Result<(), String> {
    if b.centre_m.iter().any(|v| !v.is_finite()) {
        return Err("centre is not finite".into());
    }
    if b.half_extents_m
        .iter()
        .any(|v| !(v.is_finite() && *v > 0.0))
    {
        return Err(format!(
            "half extents must be positive, got {:?}",
            b.half_extents_m
        ));
    }
    Ok(())
}

impl BoxSpec {
    /// Centre as a vector.
    pub fn centre(&self) -> Vector3 {
        Vector3::from(self.centre_m)
    }
    /// Half extents as a vector.
    pub fn half_extents(&self) -> Vector3 {
        Vector3::from(self.half_extents_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PANDA: &str = include_str!("../../models/grippers/panda_hand.json");
    const WIDE: &str = include_str!("../../models/grippers/wide_2f85.json");

    #[test]
    fn shipped_grippers_are_valid() {
        let panda = Gripper::from_json(PANDA).unwrap();
        assert_eq!(panda.opening_max_m, 0.08);
        assert_eq!(panda.max_force_n, 70.0);
        let tcp = panda.flange_from_tcp().unwrap();
        assert!((tcp.translation.vector.z - 0.1034).abs() < 1e-9);
        let (_, _, yaw) = tcp.rotation.euler_angles();
        assert!((yaw + std::f64::consts::FRAC_PI_4).abs() < 1e-6);
        let wide = Gripper::from_json(WIDE).unwrap();
        assert!((wide.opening_max_m - 0.085).abs() < 1e-12);
    }

    fn edited(field: &str, value: serde_json::Value) -> Result<Gripper, GraspError> {
        let mut v: serde_json::Value = serde_json::from_str(PANDA).unwrap();
        let mut target = &mut v;
        let parts: Vec<&str> = field.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            target = &mut target[*p];
        }
        target[parts[parts.len() - 1]] = value;
        Gripper::from_json(&v.to_string())
    }

    #[test]
    fn rejects_bad_grippers_with_reasons() {
        let msg = |r: Result<Gripper, GraspError>| r.unwrap_err().to_string();
        assert!(msg(edited("opening_min_m", (-0.01).into())).contains("negative opening"));
        assert!(msg(edited("opening_max_m", 0.0.into())).contains("inverted"));
        assert!(msg(edited("max_force_n", 0.0.into())).contains("non-positive grip force"));
        assert!(msg(edited("fingers", 3.into())).contains("two-finger"));
        assert!(msg(edited(
            "finger_box.half_extents_m",
            serde_json::json!([0.01, -0.01, 0.02])
        ))
        .contains("half extents must be positive"));
        assert!(msg(edited(
            "flange_from_tcp.rotation_xyzw",
            serde_json::json!([0.0, 0.0, 0.0, 2.0])
        ))
        .contains("flange_from_tcp"));
        assert!(Gripper::from_json("{\"name\": 3}")
            .unwrap_err()
            .to_string()
            .contains("not a valid gripper"));
    }

    #[test]
    fn load_names_the_file() {
        let err = Gripper::load(Path::new("/nonexistent/hand.json")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/hand.json"));
    }
}
