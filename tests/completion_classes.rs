//! The completion priors in the class files: every shipped class declares its symmetries,
//! and a bad declaration is a clear error naming what is wrong.

use keygrasp::keypoints::{ClassDef, KeypointError, SymmetryKind};
use keygrasp::store::ModelStore;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

fn cup_with(completion: serde_json::Value) -> Result<ClassDef, String> {
    let class: ClassDef = serde_json::from_value(serde_json::json!({
        "name": "cup",
        "keypoints": ["top", "bottom", "handle"],
        "links": [
            {"from": "bottom", "to": "top", "third": "handle"},
            {"from": "handle", "to": "top", "third": "bottom"}
        ],
        "tasks": ["handover", "pour"],
        "completion": completion
    }))
    .map_err(|e| e.to_string())?;
    class.validate().map_err(|e| e.to_string())?;
    Ok(class)
}

#[test]
fn shipped_classes_declare_the_symmetry_of_their_unseen_surface() {
    let classes = ModelStore::open(std::path::Path::new(SHIPPED))
        .unwrap()
        .classes()
        .unwrap();
    let kind = |class: &str| {
        let c = &classes[class];
        assert!(c.completion.support_plane, "{class} rests on the table");
        c.completion
            .symmetries
            .iter()
            .map(|s| s.kind)
            .collect::<Vec<_>>()
    };
    // The body revolves about bottom -> top; the handle mirrors about the plane through
    // that axis and the handle.
    assert_eq!(
        kind("cup"),
        vec![SymmetryKind::Revolution, SymmetryKind::Mirror]
    );
    assert_eq!(kind("screwdriver"), vec![SymmetryKind::Revolution]);
    for flat in ["spoon", "hammer", "brush", "dustpan"] {
        assert_eq!(kind(flat), vec![SymmetryKind::Mirror; 2], "{flat}");
    }
    let cup = &classes["cup"];
    assert_eq!(
        (
            cup.completion.symmetries[0].from.as_str(),
            cup.completion.symmetries[0].to.as_str()
        ),
        ("bottom", "top")
    );
    assert_eq!(
        (
            cup.completion.symmetries[1].from.as_str(),
            cup.completion.symmetries[1].to.as_str()
        ),
        ("handle", "top")
    );
}

#[test]
fn bad_symmetries_are_rejected_with_what_is_wrong() {
    assert!(cup_with(serde_json::json!({
        "support_plane": true,
        "symmetries": [{"kind": "revolution", "from": "bottom", "to": "top"}]
    }))
    .is_ok());
    let unknown_kind = cup_with(serde_json::json!({
        "symmetries": [{"kind": "helix", "from": "bottom", "to": "top"}]
    }))
    .unwrap_err();
    assert!(
        unknown_kind.contains("helix") && unknown_kind.contains("revolution"),
        "{unknown_kind}"
    );
    let unknown_key = cup_with(serde_json::json!({"support": true})).unwrap_err();
    assert!(unknown_key.contains("support"), "{unknown_key}");
    let unknown_keypoint = cup_with(serde_json::json!({
        "symmetries": [{"kind": "mirror", "from": "bottom", "to": "lid"}]
    }))
    .unwrap_err();
    assert!(unknown_keypoint.contains("\"lid\""), "{unknown_keypoint}");
    let not_a_link = cup_with(serde_json::json!({
        "symmetries": [{"kind": "mirror", "from": "top", "to": "bottom"}]
    }))
    .unwrap_err();
    assert!(
        not_a_link.contains("is not one of the class's links"),
        "{not_a_link}"
    );
    let twice = cup_with(serde_json::json!({
        "symmetries": [
            {"kind": "mirror", "from": "bottom", "to": "top"},
            {"kind": "revolution", "from": "bottom", "to": "top"}
        ]
    }))
    .unwrap_err();
    assert!(twice.contains("more than one symmetry"), "{twice}");
    // The variant is the class-definition error enum's, like every other bad class.
    let class: ClassDef = serde_json::from_value(serde_json::json!({
        "name": "cup", "keypoints": ["top", "bottom"], "links": [{"from": "bottom", "to": "top"}],
        "tasks": ["pour"], "completion": {"symmetries": [{"kind": "mirror", "from": "top", "to": "bottom"}]}
    }))
    .unwrap();
    assert!(matches!(
        class.validate(),
        Err(KeypointError::BadSymmetry { .. })
    ));
}
