//! Class definitions: validation of names, links and borrowing.

use keygrasp::keypoints::{validate_borrows, Borrow, ClassDef, KeypointError, Link};
use std::collections::BTreeMap;

fn tool(name: &str, tip: &str) -> ClassDef {
    ClassDef {
        name: name.into(),
        description: String::new(),
        keypoints: vec!["handle_start".into(), "handle_end".into(), tip.into()],
        parts: vec!["handle".into()],
        links: vec![
            Link::new("handle_start", "handle_end", None),
            Link::new("handle_end", tip, None),
        ],
        tasks: vec!["handover".into(), "tool_use".into()],
        borrow: BTreeMap::new(),
        completion: Default::default(),
        densities: None,
    }
}

fn brush_borrowing() -> ClassDef {
    let mut brush = tool("brush", "head");
    brush.borrow.insert(
        "tool_use".into(),
        Borrow {
            class: "screwdriver".into(),
            keypoint_map: [
                ("handle_start", "handle_start"),
                ("handle_end", "handle_end"),
                ("tip", "head"),
            ]
            .into_iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
        },
    );
    brush
}

#[test]
fn a_good_definition_validates_and_round_trips() {
    let brush = brush_borrowing();
    brush.validate().unwrap();
    let json = serde_json::to_string(&brush).unwrap();
    let back: ClassDef = serde_json::from_str(&json).unwrap();
    assert_eq!(back, brush);
}

#[test]
fn broken_definitions_say_what_is_wrong() {
    let mut c = tool("screwdriver", "tip");
    c.links.push(Link::new("handle_end", "blade", None));
    assert!(
        matches!(c.validate(), Err(KeypointError::UnknownKeypoint { ref name, .. }) if name == "blade")
    );

    let mut c = tool("screwdriver", "tip");
    c.keypoints.push("tip".into());
    assert!(matches!(c.validate(), Err(KeypointError::Duplicate { .. })));

    let mut c = tool("screwdriver", "tip");
    c.links.push(Link::new("tip", "handle_end", None));
    assert!(
        matches!(c.validate(), Err(KeypointError::BadLink { .. })),
        "reversed duplicate segment"
    );

    let mut c = tool("screwdriver", "tip");
    c.links.push(Link::new("tip", "tip", None));
    assert!(matches!(c.validate(), Err(KeypointError::BadLink { .. })));

    let mut c = tool("screwdriver", "tip");
    c.links[0].third = Some("handle_end".into());
    assert!(matches!(c.validate(), Err(KeypointError::BadLink { .. })));

    let mut c = tool("screwdriver", "tip");
    c.keypoints.clear();
    assert!(matches!(
        c.validate(),
        Err(KeypointError::Empty {
            what: "keypoints",
            ..
        })
    ));

    let mut c = tool("screwdriver", "tip");
    c.tasks.clear();
    assert!(matches!(
        c.validate(),
        Err(KeypointError::Empty { what: "tasks", .. })
    ));

    for bad in ["", "../x", "a/b", "Tip"] {
        let mut c = tool("screwdriver", "tip");
        c.keypoints[2] = bad.into();
        c.links[1].to = bad.into();
        assert!(
            matches!(c.validate(), Err(KeypointError::BadName { .. })),
            "{bad:?}"
        );
    }
    let c = tool("../screwdriver", "tip");
    assert!(matches!(
        c.validate(),
        Err(KeypointError::BadName { what: "class", .. })
    ));

    let mut c = brush_borrowing();
    c.tasks.retain(|t| t != "tool_use");
    assert!(matches!(c.validate(), Err(KeypointError::BadBorrow { .. })));
    let mut c = brush_borrowing();
    c.borrow
        .get_mut("tool_use")
        .unwrap()
        .keypoint_map
        .insert("tip".into(), "bristles".into());
    assert!(matches!(
        c.validate(),
        Err(KeypointError::UnknownKeypoint { .. })
    ));
}

#[test]
fn borrowing_is_checked_against_the_lender() {
    let mut classes = BTreeMap::new();
    classes.insert("brush".to_string(), brush_borrowing());
    let err = validate_borrows(&classes).unwrap_err();
    assert_eq!(err.0, "brush");
    assert!(err.1.to_string().contains("not defined"));

    classes.insert("screwdriver".to_string(), tool("screwdriver", "tip"));
    validate_borrows(&classes).unwrap();

    // A lender link that does not map onto ours.
    let mut bad = brush_borrowing();
    bad.links[1] = Link::new("handle_start", "head", None);
    classes.insert("brush".to_string(), bad);
    assert!(validate_borrows(&classes)
        .unwrap_err()
        .1
        .to_string()
        .contains("not one of our links"));

    // An incomplete keypoint map.
    let mut bad = brush_borrowing();
    bad.borrow
        .get_mut("tool_use")
        .unwrap()
        .keypoint_map
        .remove("tip");
    classes.insert("brush".to_string(), bad);
    assert!(validate_borrows(&classes)
        .unwrap_err()
        .1
        .to_string()
        .contains("keypoint_map covers"));

    // The lender lacks the task.
    let mut lender = tool("screwdriver", "tip");
    lender.tasks = vec!["handover".into()];
    classes.insert("brush".to_string(), brush_borrowing());
    classes.insert("screwdriver".to_string(), lender);
    assert!(validate_borrows(&classes)
        .unwrap_err()
        .1
        .to_string()
        .contains("has no task"));
}
