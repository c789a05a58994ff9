//! The model store: atomic writes, name and path checks, errors that name the file, and the
//! shipped class definitions.

use keygrasp::store::{validate_name, write_atomic, ModelStore, StoreError};
use serde::{Deserialize, Serialize};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct Record {
    name: String,
    version: u64,
    values_m: Vec<f64>,
}

fn record(version: u64) -> Record {
    Record {
        name: "cup".into(),
        version,
        values_m: vec![0.01, 0.02, 0.03],
    }
}

fn dir_entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn atomic_write_replaces_the_file_and_leaves_no_temporary() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("model.json");
    write_atomic(&path, b"first").unwrap();
    write_atomic(&path, b"second, longer content").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"second, longer content");
    assert_eq!(dir_entries(tmp.path()), vec!["model.json".to_string()]);
}

#[test]
fn failed_write_to_a_read_only_directory_keeps_the_old_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ro");
    std::fs::create_dir(&dir).unwrap();
    let path = dir.join("model.json");
    write_atomic(&path, b"{\"version\": 1}").unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root ignores directory permissions; the test is only meaningful for other users.
    let probe = dir.join("probe");
    let writable_anyway = std::fs::write(&probe, b"x").is_ok();
    let _ = std::fs::remove_file(&probe);
    if writable_anyway {
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        eprintln!("skipping: running as a user that can write to read-only directories");
        return;
    }
    let err = write_atomic(&path, b"{\"version\": 2}").unwrap_err();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    match &err {
        StoreError::Io { action, .. } => assert_eq!(*action, "create temporary file"),
        other => panic!("expected an I/O error, got {other:?}"),
    }
    assert!(
        err.to_string().contains("ro"),
        "error names the path: {err}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), b"{\"version\": 1}");
    assert_eq!(dir_entries(&dir), vec!["model.json".to_string()]);
}

#[test]
fn failed_rename_removes_the_temporary_and_keeps_the_target() {
    // Renaming a file over a non-empty directory fails: the write must clean up after itself.
    let tmp = tempfile::tempdir().unwrap();
    let target = tmp.path().join("occupied");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("inside.json"), b"keep").unwrap();
    let err = write_atomic(&target, b"new").unwrap_err();
    assert!(matches!(err, StoreError::Io { .. }), "{err:?}");
    assert_eq!(dir_entries(tmp.path()), vec!["occupied".to_string()]);
    assert_eq!(std::fs::read(target.join("inside.json")).unwrap(), b"keep");
}

#[test]
fn json_round_trip_list_and_remove() {
    let tmp = tempfile::tempdir().unwrap();
    let store = ModelStore::open(tmp.path()).unwrap();
    let rel = Path::new("task_models/cup/pour.json");
    store.write_json(rel, &record(3)).unwrap();
    store
        .write_json(Path::new("task_models/cup/handover.json"), &record(1))
        .unwrap();
    let back: Record = store.read_json(rel).unwrap();
    assert_eq!(back, record(3));
    assert_eq!(
        store.list(Path::new("task_models/cup")).unwrap(),
        vec![
            Path::new("task_models/cup/handover.json").to_path_buf(),
            rel.to_path_buf()
        ]
    );
    assert!(store.list(Path::new("exemplars/cup")).unwrap().is_empty());
    store.remove(rel).unwrap();
    assert!(!store.exists(rel).unwrap());
    assert!(matches!(
        store.remove(rel),
        Err(StoreError::NotFound { .. })
    ));
    assert!(matches!(
        store.read_json::<Record>(rel),
        Err(StoreError::NotFound { .. })
    ));
}

#[test]
fn bad_json_and_bad_fields_name_the_file_and_position() {
    let tmp = tempfile::tempdir().unwrap();
    let store = ModelStore::open(tmp.path()).unwrap();
    std::fs::create_dir_all(tmp.path().join("task_models/cup")).unwrap();
    std::fs::write(
        tmp.path().join("task_models/cup/pour.json"),
        "{\n  \"name\": \"cup\",\n  \"version\": 1,,\n}",
    )
    .unwrap();
    let err = store
        .read_json::<Record>(Path::new("task_models/cup/pour.json"))
        .unwrap_err();
    match &err {
        StoreError::BadJson { path, line, .. } => {
            assert!(path.ends_with("task_models/cup/pour.json"));
            assert_eq!(*line, 3);
        }
        other => panic!("expected BadJson, got {other:?}"),
    }
    assert!(err.to_string().contains("pour.json:3:"), "{err}");

    std::fs::write(
        tmp.path().join("task_models/cup/handover.json"),
        "{\"name\": \"cup\", \"version\": \"one\", \"values_m\": []}",
    )
    .unwrap();
    let err = store
        .read_json::<Record>(Path::new("task_models/cup/handover.json"))
        .unwrap_err();
    assert!(matches!(err, StoreError::BadField { .. }), "{err:?}");
    assert!(err.to_string().contains("handover.json"), "{err}");
}

#[test]
fn names_and_paths_that_escape_are_refused() {
    for bad in ["../x", "a/b", "", "Cup", ".."] {
        assert!(validate_name(bad).is_err(), "{bad:?}");
    }
    let tmp = tempfile::tempdir().unwrap();
    let store = ModelStore::open(tmp.path()).unwrap();
    for bad in [
        "../escape.json",
        "/tmp/abs.json",
        "classes/../../x.json",
        "a/B.json",
    ] {
        let err = store.write_json(Path::new(bad), &record(1)).unwrap_err();
        assert!(matches!(err, StoreError::BadPath { .. }), "{bad}: {err:?}");
    }
    assert!(!tmp.path().parent().unwrap().join("escape.json").exists());
    assert!(matches!(
        ModelStore::open(&tmp.path().join("missing")),
        Err(StoreError::NotFound { .. })
    ));
}

#[test]
fn shipped_class_definitions_load_and_validate() {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models"));
    let store = ModelStore::open(root).unwrap();
    let classes = store.classes().unwrap();
    let names: Vec<&str> = classes.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        ["brush", "cup", "dustpan", "hammer", "screwdriver", "spoon"]
    );
    assert_eq!(classes["cup"].tasks, ["handover", "pour"]);
    assert_eq!(classes["cup"].keypoints, ["top", "bottom", "handle"]);
    for class in ["hammer", "screwdriver", "brush", "dustpan", "spoon"] {
        assert_eq!(classes[class].tasks, ["handover", "tool_use"], "{class}");
    }
    let brush = &classes["brush"].borrow["tool_use"];
    assert_eq!(brush.class, "screwdriver");
    assert_eq!(brush.keypoint_map["tip"], "head");
    assert_eq!(
        classes["dustpan"].borrow["tool_use"].keypoint_map["tip"],
        "pan"
    );
    // Every cup handle link touches the handle keypoint.
    assert!(
        classes["cup"]
            .links
            .iter()
            .filter(|l| l.from == "handle" || l.to == "handle")
            .count()
            >= 1
    );
}

#[test]
fn a_bad_class_file_is_reported_with_its_path() {
    let tmp = tempfile::tempdir().unwrap();
    let store = ModelStore::open(tmp.path()).unwrap();
    std::fs::create_dir_all(tmp.path().join("classes")).unwrap();
    std::fs::write(
        tmp.path().join("classes/cup.json"),
        r#"{"name": "cup", "keypoints": ["top", "bottom"], "links": [{"from": "top", "to": "rim"}], "tasks": ["pour"]}"#,
    )
    .unwrap();
    let err = store.classes().unwrap_err();
    assert!(matches!(err, StoreError::Invalid { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains("classes/cup.json") && text.contains("rim"),
        "{text}"
    );

    // A typo in a field name is caught, not silently ignored.
    std::fs::write(
        tmp.path().join("classes/cup.json"),
        r#"{"name": "cup", "keypoints": ["top", "bottom"], "links": [{"from": "top", "to": "bottom"}], "taskz": ["pour"]}"#,
    )
    .unwrap();
    let err = store.classes().unwrap_err();
    assert!(matches!(err, StoreError::BadField { .. }), "{err:?}");

    // A borrow from a class that is not there.
    std::fs::write(
        tmp.path().join("classes/cup.json"),
        r#"{"name": "cup", "keypoints": ["top", "bottom"], "links": [{"from": "top", "to": "bottom"}], "tasks": ["pour"],
            "borrow": {"pour": {"class": "jug", "keypoint_map": {"a": "top"}}}}"#,
    )
    .unwrap();
    let err = store.classes().unwrap_err();
    assert!(err.to_string().contains("jug"), "{err}");
}

#[test]
fn write_under_a_file_instead_of_a_directory_fails_cleanly() {
    // Fails for every user (root included): the parent of the target is a regular file.
    let tmp = tempfile::tempdir().unwrap();
    let not_a_dir = tmp.path().join("plain");
    std::fs::write(&not_a_dir, b"keep").unwrap();
    let err = write_atomic(&not_a_dir.join("model.json"), b"new").unwrap_err();
    assert!(matches!(err, StoreError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("plain"), "{err}");
    assert_eq!(std::fs::read(&not_a_dir).unwrap(), b"keep");
    assert_eq!(dir_entries(tmp.path()), vec!["plain".to_string()]);
}

#[test]
fn concurrent_writers_never_show_a_reader_a_torn_file() {
    let tmp = tempfile::tempdir().unwrap();
    let store = ModelStore::open(tmp.path()).unwrap();
    let rel = Path::new("task_models/cup/pour.json");
    // Large values so a non-atomic write would be observable half-done.
    let value = |writer: u64| Record {
        name: format!("writer-{writer}"),
        version: writer,
        values_m: vec![writer as f64 * 0.001; 20_000],
    };
    store.write_json(rel, &value(0)).unwrap();
    std::thread::scope(|scope| {
        for writer in 1..=3u64 {
            let store = &store;
            scope.spawn(move || {
                for _ in 0..15 {
                    store.write_json(rel, &value(writer)).unwrap();
                }
            });
        }
        scope.spawn(|| {
            for _ in 0..60 {
                let read: Record = store.read_json(rel).unwrap();
                assert_eq!(read, value(read.version), "a reader saw a mixed file");
            }
        });
    });
    let entries = dir_entries(&tmp.path().join("task_models/cup"));
    assert_eq!(
        entries,
        vec!["pour.json".to_string()],
        "temporary files left behind"
    );
}
