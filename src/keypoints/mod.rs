//! The intermediate level of the paper's object representation (sec. III-A, III-C): a class's
//! semantic keypoints, the skeleton of links between them, 3-D keypoints triangulated from
//! 2-D detections in several calibrated views, and the Euclidean coordinate frame each link
//! defines at its reference keypoint.
//!
//! - [`ClassDef`] (`models/classes/<class>.json`): keypoint names, links, tasks, and which
//!   task models a class borrows from another (hypothesis H2).
//! - [`triangulate`]: confidence-weighted linear DLT, then Levenberg–Marquardt on the
//!   reprojection error, with robust rejection of outlier observations and a cheirality check.
//!   The paper only says "we triangulate"; the robust steps are ours (see [`triangulate`]).
//! - [`lift_single_view`]: with one RGB-D view, each 2-D keypoint takes the median depth
//!   under it (a departure: the paper always has several views).
//! - [`link_frame`]: origin at the link's reference keypoint, x along the link, y/z from the
//!   plane through a third keypoint, or (no usable third keypoint) from the principal axes of
//!   the object's points, with deterministic signs (see the [`frame`] module header).
//!
//! Departures from the paper: the paper picks the third keypoint implicitly; here each link
//! names it (`Link::third`) so a class designer decides, and a link whose third keypoint is
//! (nearly) collinear with it falls back to the eigenvector frame instead of using a plane
//! that noise would spin around the link.

mod class_def;
mod densities;
pub mod frame;
mod lift;
mod multiview;
mod triangulate;
mod view;

pub use class_def::{
    validate_borrows, Borrow, ClassDef, CompletionPriors, Link, Symmetry, SymmetryKind,
};
pub use densities::PartDensities;
pub use frame::{
    distance_to_segment_m, link_frame, nearest_link, FrameBasis, KeypointFrame, LINK_TIE_TOLERANCE,
};
pub use lift::{lift_single_view, LiftConfig};
pub use triangulate::{triangulate, Triangulation, TriangulationConfig};
pub use view::{KeypointSource, KeypointView};

use std::collections::BTreeMap;

use crate::geometry::Point3;

/// 3-D keypoints by name, world frame, metres.
pub type Keypoints3d = BTreeMap<String, Point3>;

/// Why a class definition, keypoint set or frame computation was rejected.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum KeypointError {
    /// A name (class, keypoint, task, part) breaks the file-name rule of `names::name_problem`.
    #[error("bad {what} name {name:?}: {why}")]
    BadName {
        /// Which kind of name.
        what: &'static str,
        /// The name.
        name: String,
        /// What is wrong.
        why: String,
    },
    /// A required list is empty.
    #[error("class {class:?} has no {what}")]
    Empty {
        /// The class.
        class: String,
        /// What is empty ("keypoints", "links", "tasks").
        what: &'static str,
    },
    /// A name appears twice where names must be unique.
    #[error("class {class:?} lists {what} {name:?} more than once")]
    Duplicate {
        /// The class.
        class: String,
        /// Which list.
        what: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A link or keypoint map refers to a keypoint the class does not define.
    #[error("{context}: unknown keypoint {name:?}")]
    UnknownKeypoint {
        /// Where the name was used.
        context: String,
        /// The unknown name.
        name: String,
    },
    /// A link is malformed (joins a keypoint to itself, its third is one of its ends, ...).
    #[error("class {class:?}: link {from:?} -> {to:?}: {why}")]
    BadLink {
        /// The class.
        class: String,
        /// Reference keypoint.
        from: String,
        /// Keypoint setting the x axis.
        to: String,
        /// What is wrong.
        why: String,
    },
    /// A `borrow` entry is inconsistent (task not offered, lender missing, map incomplete).
    #[error("class {class:?} borrows {task:?}: {why}")]
    BadBorrow {
        /// The borrowing class.
        class: String,
        /// The borrowed task.
        task: String,
        /// What is wrong.
        why: String,
    },
    /// A completion symmetry is inconsistent (not on a class link, listed twice).
    #[error("class {class:?}: completion symmetry {link}: {why}")]
    BadSymmetry {
        /// The class.
        class: String,
        /// The symmetry's link, `"from" -> "to"`.
        link: String,
        /// What is wrong.
        why: String,
    },
    /// A single view's keypoint has no valid depth under it, so it cannot be lifted to 3-D.
    #[error("keypoint {name:?} cannot be lifted from the single view: {why}")]
    NoDepth {
        /// The keypoint.
        name: String,
        /// What the depth window held.
        why: String,
    },
    /// A keypoint the computation needs is not in the keypoint set.
    #[error("keypoint {name:?} is missing (needed by link {from:?} -> {to:?})")]
    MissingKeypoint {
        /// The missing keypoint.
        name: String,
        /// Link reference keypoint.
        from: String,
        /// Link target keypoint.
        to: String,
    },
    /// A class's part densities (P4's mass estimate) are inconsistent.
    #[error("class {class:?}: densities: {why}")]
    BadDensities {
        /// The class.
        class: String,
        /// What is wrong.
        why: String,
    },
    /// A keypoint or object point is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// What was not finite.
        what: String,
    },
    /// The two keypoints of a link (nearly) coincide, so the link has no direction.
    #[error("link {from:?} -> {to:?} has length {length_m:.6} m: its keypoints coincide")]
    DegenerateLink {
        /// Reference keypoint.
        from: String,
        /// Target keypoint.
        to: String,
        /// The measured length.
        length_m: f64,
    },
    /// The eigenvector frame cannot be built (no object points, too few, or all on the link).
    #[error("link {from:?} -> {to:?}: cannot build a frame from the object's points: {why}")]
    NoPrincipalAxes {
        /// Reference keypoint.
        from: String,
        /// Target keypoint.
        to: String,
        /// What is wrong.
        why: String,
    },
}
