//! Class definitions: the top level of the representation (sec. III-A) and the skeleton that
//! ties keypoints together (sec. III-C). Stored as `models/classes/<class>.json`.
//!
//! Beyond the paper, a class also says which shape priors predict the surface no camera saw
//! (`completion`: revolution about a skeleton axis, mirror about a link's plane, the table as
//! support plane). That is data about the class, like its links, so it lives here and is
//! validated against the class's keypoints and links; `crate::completion` applies it.

use super::KeypointError;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// One object class: its semantic keypoints, the links between them, the tasks it supports
/// and the task models it borrows from other classes (H2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassDef {
    /// Class name (also the file name).
    pub name: String,
    /// Human notes: where each keypoint sits and why the links were chosen.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Keypoint names, in a fixed order.
    pub keypoints: Vec<String>,
    /// Part labels of the class's surfaces (for evaluation and visualisation).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<String>,
    /// Skeleton links; each defines one keypoint frame. The order is the priority when a
    /// surface point is equally near two links (see `keypoints::nearest_link`).
    pub links: Vec<Link>,
    /// Tasks this class supports.
    pub tasks: Vec<String>,
    /// Tasks whose model is borrowed from another class, by task name.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub borrow: BTreeMap<String, Borrow>,
    /// Shape priors that predict the unseen surface (empty: nothing is completed).
    #[serde(default, skip_serializing_if = "CompletionPriors::is_empty")]
    pub completion: CompletionPriors,
    // --- part densities (the planner's P4); parsed and checked in `densities.rs` ---
    /// Material density of each part and which part each link's points belong to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub densities: Option<super::PartDensities>,
    // --- end of part densities ---
}

/// Which symmetries of the class predict the surface no camera saw, and whether the object
/// rests on the table (so nothing lies below it and its base is on it).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompletionPriors {
    /// The object rests on the support plane: completion never goes below it, and the
    /// footprint where the object touches it is closed by a base on the plane.
    #[serde(default)]
    pub support_plane: bool,
    /// Per-link symmetries, applied to the observed surface nearest that link.
    #[serde(default)]
    pub symmetries: Vec<Symmetry>,
}

impl CompletionPriors {
    /// True when the class declares no prior at all.
    pub fn is_empty(&self) -> bool {
        !self.support_plane && self.symmetries.is_empty()
    }
}

/// One symmetry, tied to one skeleton link `from -> to`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Symmetry {
    /// What kind of symmetry.
    pub kind: SymmetryKind,
    /// The link's reference keypoint.
    pub from: String,
    /// The link's other keypoint.
    pub to: String,
}

/// The symmetries a link can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SymmetryKind {
    /// A surface of revolution about the line `from -> to` (a cup's body, a handle).
    Revolution,
    /// Mirror symmetry about the x–y plane of the link's keypoint frame: the plane through
    /// the three keypoints, or through the link and the object's widest principal axis
    /// (a flat tool's mid-plane).
    Mirror,
}

/// A skeleton link: a segment between two keypoints that defines a frame at `from`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// The reference keypoint: origin of the link's frame.
    pub from: String,
    /// The keypoint the frame's x axis points at.
    pub to: String,
    /// The keypoint that fixes the frame's x-y plane (y toward it). `None`: the frame's y/z
    /// come from the principal axes of the object's points, because the class has no third
    /// keypoint off the link's line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub third: Option<String>,
}

impl Link {
    /// A link `from → to` with an optional third keypoint.
    pub fn new(from: &str, to: &str, third: Option<&str>) -> Self {
        Link {
            from: from.to_string(),
            to: to.to_string(),
            third: third.map(str::to_string),
        }
    }

    /// The keypoints whose positions the link's frame depends on (from, to, third).
    pub fn keypoint_names(&self) -> impl Iterator<Item = &str> {
        [
            Some(self.from.as_str()),
            Some(self.to.as_str()),
            self.third.as_deref(),
        ]
        .into_iter()
        .flatten()
    }
}

/// Use another class's model for one task, renaming its keypoints to ours (H2: brush and
/// dustpan use the screwdriver's tool_use model).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Borrow {
    /// The class whose model is used.
    pub class: String,
    /// Their keypoint name → our keypoint name.
    pub keypoint_map: BTreeMap<String, String>,
}

fn check_name(what: &'static str, name: &str) -> Result<(), KeypointError> {
    match crate::names::name_problem(name) {
        None => Ok(()),
        Some(why) => Err(KeypointError::BadName {
            what,
            name: name.to_string(),
            why,
        }),
    }
}

fn check_unique_names(
    class: &str,
    what: &'static str,
    kind: &'static str,
    names: &[String],
) -> Result<(), KeypointError> {
    let mut seen = BTreeSet::new();
    for name in names {
        check_name(kind, name)?;
        if !seen.insert(name.as_str()) {
            return Err(KeypointError::Duplicate {
                class: class.to_string(),
                what,
                name: name.clone(),
            });
        }
    }
    Ok(())
}

impl ClassDef {
    /// Index of a keypoint name.
    pub fn keypoint_index(&self, name: &str) -> Option<usize> {
        self.keypoints.iter().position(|k| k == name)
    }

    /// True if the class supports the task (itself or borrowed).
    pub fn has_task(&self, task: &str) -> bool {
        self.tasks.iter().any(|t| t == task)
    }

    /// Checks the definition on its own: valid unique names, at least one keypoint pair,
    /// links between known, distinct keypoints with no segment listed twice, at least one
    /// task, and borrow entries that name one of our tasks and map onto our keypoints.
    /// Cross-class checks (the lender exists and matches) are in [`validate_borrows`].
    pub fn validate(&self) -> Result<(), KeypointError> {
        check_name("class", &self.name)?;
        let empty = |what| KeypointError::Empty {
            class: self.name.clone(),
            what,
        };
        if self.keypoints.is_empty() {
            return Err(empty("keypoints"));
        }
        if self.links.is_empty() {
            return Err(empty("links"));
        }
        if self.tasks.is_empty() {
            return Err(empty("tasks"));
        }
        check_unique_names(&self.name, "keypoint", "keypoint", &self.keypoints)?;
        check_unique_names(&self.name, "part", "part", &self.parts)?;
        check_unique_names(&self.name, "task", "task", &self.tasks)?;
        let mut segments = BTreeSet::new();
        for link in &self.links {
            self.validate_link(link)?;
            let segment = if link.from < link.to {
                (link.from.as_str(), link.to.as_str())
            } else {
                (link.to.as_str(), link.from.as_str())
            };
            if !segments.insert(segment) {
                return Err(self.bad_link(link, "the same segment is listed twice".into()));
            }
        }
        for (task, borrow) in &self.borrow {
            self.validate_borrow_locally(task, borrow)?;
        }
        self.validate_densities()?;
        self.validate_completion()
    }

    /// The class link a symmetry is tied to.
    pub fn symmetry_link(&self, symmetry: &Symmetry) -> Option<&Link> {
        self.links
            .iter()
            .find(|l| l.from == symmetry.from && l.to == symmetry.to)
    }

    fn validate_completion(&self) -> Result<(), KeypointError> {
        let mut seen = BTreeSet::new();
        for symmetry in &self.completion.symmetries {
            for name in [&symmetry.from, &symmetry.to] {
                if self.keypoint_index(name).is_none() {
                    return Err(KeypointError::UnknownKeypoint {
                        context: format!(
                            "class {:?}, completion symmetry {:?} -> {:?}",
                            self.name, symmetry.from, symmetry.to
                        ),
                        name: name.clone(),
                    });
                }
            }
            let bad = |why: String| KeypointError::BadSymmetry {
                class: self.name.clone(),
                link: format!("{:?} -> {:?}", symmetry.from, symmetry.to),
                why,
            };
            if self.symmetry_link(symmetry).is_none() {
                return Err(bad(format!(
                    "is not one of the class's links {:?}",
                    self.links
                        .iter()
                        .map(|l| format!("{} -> {}", l.from, l.to))
                        .collect::<Vec<_>>()
                )));
            }
            if !seen.insert((symmetry.from.as_str(), symmetry.to.as_str())) {
                return Err(bad("the link has more than one symmetry".into()));
            }
        }
        Ok(())
    }

    fn bad_link(&self, link: &Link, why: String) -> KeypointError {
        KeypointError::BadLink {
            class: self.name.clone(),
            from: link.from.clone(),
            to: link.to.clone(),
            why,
        }
    }

    fn validate_link(&self, link: &Link) -> Result<(), KeypointError> {
        for name in link.keypoint_names() {
            if self.keypoint_index(name).is_none() {
                return Err(KeypointError::UnknownKeypoint {
                    context: format!(
                        "class {:?}, link {:?} -> {:?}",
                        self.name, link.from, link.to
                    ),
                    name: name.to_string(),
                });
            }
        }
        if link.from == link.to {
            return Err(self.bad_link(link, "joins a keypoint to itself".into()));
        }
        if let Some(third) = &link.third {
            if *third == link.from || *third == link.to {
                return Err(self.bad_link(
                    link,
                    format!("third keypoint {third:?} must differ from both ends"),
                ));
            }
        }
        Ok(())
    }

    fn validate_borrow_locally(&self, task: &str, borrow: &Borrow) -> Result<(), KeypointError> {
        let bad = |why: String| KeypointError::BadBorrow {
            class: self.name.clone(),
            task: task.to_string(),
            why,
        };
        check_name("task", task)?;
        check_name("class", &borrow.class)?;
        if !self.has_task(task) {
            return Err(bad("the task is not in this class's task list".into()));
        }
        if borrow.class == self.name {
            return Err(bad("a class cannot borrow from itself".into()));
        }
        if borrow.keypoint_map.is_empty() {
            return Err(bad("keypoint_map is empty".into()));
        }
        let mut ours = BTreeSet::new();
        for (theirs, our) in &borrow.keypoint_map {
            check_name("keypoint", theirs)?;
            if self.keypoint_index(our).is_none() {
                return Err(KeypointError::UnknownKeypoint {
                    context: format!("class {:?}, borrow {task:?} keypoint_map", self.name),
                    name: our.clone(),
                });
            }
            if !ours.insert(our.as_str()) {
                return Err(bad(format!("two keypoints map onto {our:?}")));
            }
        }
        Ok(())
    }
}

/// Cross-class checks of `borrow`: the lender exists, offers the task without borrowing it
/// itself (no chains), every lender keypoint is mapped, and every lender link maps onto one
/// of the borrower's links with the same third keypoint, so the borrowed per-link mixtures
/// land on the same skeleton. On failure, returns the borrowing class's name and the error.
pub fn validate_borrows(
    classes: &BTreeMap<String, ClassDef>,
) -> Result<(), (String, KeypointError)> {
    for class in classes.values() {
        for (task, borrow) in &class.borrow {
            let bad = |why: String| {
                (
                    class.name.clone(),
                    KeypointError::BadBorrow {
                        class: class.name.clone(),
                        task: task.clone(),
                        why,
                    },
                )
            };
            let Some(lender) = classes.get(&borrow.class) else {
                return Err(bad(format!("class {:?} is not defined", borrow.class)));
            };
            if !lender.has_task(task) {
                return Err(bad(format!("class {:?} has no task {task:?}", lender.name)));
            }
            if lender.borrow.contains_key(task) {
                return Err(bad(format!(
                    "class {:?} borrows {task:?} itself; chains are not allowed",
                    lender.name
                )));
            }
            let mapped: BTreeSet<&str> = borrow.keypoint_map.keys().map(String::as_str).collect();
            let theirs: BTreeSet<&str> = lender.keypoints.iter().map(String::as_str).collect();
            if mapped != theirs {
                return Err(bad(format!(
                    "keypoint_map covers {mapped:?} but {:?} has keypoints {theirs:?}",
                    lender.name
                )));
            }
            let map = |name: &str| borrow.keypoint_map.get(name).cloned().unwrap_or_default();
            for link in &lender.links {
                let expected = Link {
                    from: map(&link.from),
                    to: map(&link.to),
                    third: link.third.as_deref().map(map),
                };
                if !class.links.contains(&expected) {
                    return Err(bad(format!(
                        "{:?}'s link {:?} -> {:?} maps to {:?} -> {:?} (third {:?}), which is not one of our links",
                        lender.name, link.from, link.to, expected.from, expected.to, expected.third
                    )));
                }
            }
        }
    }
    Ok(())
}
