//! The registry on a copy of the shipped models: borrowing (H2), uploads that retrain and
//! bump the version, rejected uploads that leave the store untouched, deletes, and
//! byte-identical retraining.

use keygrasp::geometry::Point3;
use keygrasp::store::ModelStore;
use keygrasp::task_model::{Exemplar, ModelRegistry, TaskModelError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Every file under `root` with its bytes.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                files.insert(
                    path.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&path).unwrap(),
                );
            }
        }
    }
    files
}

fn store_copy() -> (tempfile::TempDir, ModelStore) {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["classes", "exemplars", "task_models"] {
        copy_dir(&Path::new(SHIPPED).join(sub), &dir.path().join(sub));
    }
    let store = ModelStore::open(dir.path()).unwrap();
    (dir, store)
}

fn shipped_exemplar(
    registry: &ModelRegistry,
    store: &ModelStore,
    class: &str,
    task: &str,
) -> Exemplar {
    let id = registry
        .exemplar_ids(class, task)
        .into_iter()
        .next()
        .expect("a shipped exemplar");
    registry.get_exemplar(store, &id).unwrap()
}

#[test]
fn every_class_and_task_resolves_and_borrowing_follows_the_keypoint_map() {
    let (_dir, store) = store_copy();
    let registry = ModelRegistry::load(&store).unwrap();
    for (name, class) in registry.classes() {
        for task in &class.tasks {
            let resolved = registry.resolve(name, task).unwrap();
            assert!(resolved.version() >= 1);
            let borrowed = class.borrow.contains_key(task);
            assert_eq!(resolved.is_borrowed(), borrowed, "{name}/{task}");
        }
    }
    for class in ["brush", "dustpan"] {
        let resolved = registry.resolve(class, "tool_use").unwrap();
        assert_eq!(resolved.model_id(), "screwdriver/tool_use");
        let mut needed = resolved.required_keypoints();
        needed.sort();
        let own = &registry.classes()[class].keypoints;
        assert!(
            needed.iter().all(|k| own.contains(k)),
            "{class} needs {needed:?}"
        );
        // Score a brush-named skeleton: the borrowed model must accept our names.
        let keypoints: BTreeMap<String, Point3> = own
            .iter()
            .enumerate()
            .map(|(i, k)| {
                (
                    k.clone(),
                    Point3::new(0.09 * i as f64, 0.001 * i as f64, 0.02),
                )
            })
            .collect();
        let points: Vec<Point3> = (0..200)
            .map(|i| Point3::new(i as f64 * 0.001, 0.01, 0.02))
            .collect();
        let scores = resolved.score(&points, &keypoints).unwrap();
        assert!(scores.iter().all(|s| (0.0..=1.0).contains(s)));
        let mut partial = keypoints.clone();
        partial.remove(&own[0]);
        match resolved.score(&points, &partial) {
            Err(TaskModelError::MissingKeypoints {
                missing, class: c, ..
            }) => {
                assert_eq!(c, class);
                assert_eq!(
                    missing,
                    vec![own[0].clone()],
                    "reported in the brush's names"
                );
            }
            other => panic!("expected a missing keypoint, got {other:?}"),
        }
    }
    assert!(matches!(
        registry.resolve("cup", "tool_use"),
        Err(TaskModelError::UnknownTask { .. })
    ));
    assert!(matches!(
        registry.resolve("teapot", "pour"),
        Err(TaskModelError::UnknownClass(_))
    ));
}

#[test]
fn upload_retrains_with_a_higher_version_and_delete_refits() {
    let (dir, store) = store_copy();
    let mut registry = ModelRegistry::load(&store).unwrap();
    let before = registry.resolve("cup", "pour").unwrap().version();
    let mut exemplar = shipped_exemplar(&registry, &store, "cup", "pour");
    // A second demonstration: the same object shifted 10 cm along x.
    let shift = nalgebra::Vector3::new(0.1, 0.0, 0.0);
    exemplar.id.clear();
    exemplar.keypoints.values_mut().for_each(|p| *p += shift);
    exemplar.grasp_points.iter_mut().for_each(|p| *p += shift);
    if let Some(s) = exemplar.surface_points.as_mut() {
        s.iter_mut().for_each(|p| *p += shift);
    }
    let added = registry.add_exemplar(&store, exemplar.clone()).unwrap();
    assert_eq!(added.model.version, before + 1);
    assert_eq!(added.model.exemplar_ids.len(), 2);
    assert!(dir
        .path()
        .join(format!("exemplars/cup/pour/{}.json", added.exemplar_id))
        .is_file());
    assert_eq!(
        registry.resolve("cup", "pour").unwrap().version(),
        before + 1
    );
    // A fresh registry sees the same (the files are the state).
    let reloaded = ModelRegistry::load(&store).unwrap();
    assert_eq!(
        reloaded.resolve("cup", "pour").unwrap().version(),
        before + 1
    );
    let stored = registry.get_exemplar(&store, &added.exemplar_id).unwrap();
    assert_eq!(stored.grasp_points.len(), exemplar.grasp_points.len());
    let worst = stored
        .grasp_points
        .iter()
        .zip(&exemplar.grasp_points)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "stored grasp points moved by {worst} m");
    assert!(matches!(
        registry.add_exemplar(&store, exemplar),
        Err(TaskModelError::ExemplarExists(_))
    ));
    let refit = registry
        .delete_exemplar(&store, &added.exemplar_id)
        .unwrap();
    assert_eq!(refit.version, before + 2);
    assert_eq!(refit.exemplar_ids.len(), 1);
    assert!(matches!(
        registry.get_exemplar(&store, &added.exemplar_id),
        Err(TaskModelError::ExemplarNotFound(_))
    ));
    let last = registry.exemplar_ids("cup", "pour")[0].clone();
    assert!(matches!(
        registry.delete_exemplar(&store, &last),
        Err(TaskModelError::LastExemplar { .. })
    ));
}

#[test]
fn bad_exemplars_are_rejected_and_the_store_is_unchanged() {
    let (dir, store) = store_copy();
    let mut registry = ModelRegistry::load(&store).unwrap();
    let good = shipped_exemplar(&registry, &store, "screwdriver", "handover");
    let before = snapshot(dir.path());
    let mut cases: Vec<(&str, Exemplar)> = Vec::new();
    let mut e = good.clone();
    e.class = "teapot".into();
    cases.push(("unknown class", e));
    let mut e = good.clone();
    e.task = "juggle".into();
    cases.push(("unknown task", e));
    let mut e = good.clone();
    let p = e.keypoints["tip"];
    e.keypoints.insert("blade".into(), p);
    cases.push(("unknown keypoint", e));
    let mut e = good.clone();
    e.grasp_points[0].z = f64::NAN;
    cases.push(("NaN", e));
    let mut e = good.clone();
    e.grasp_points.clear();
    cases.push(("no grasp points", e));
    let mut e = good.clone();
    let p = e.keypoints["handle_start"];
    e.keypoints.insert("handle_end".into(), p);
    cases.push(("coinciding keypoints", e));
    let mut e = good.clone();
    e.class = "brush".into();
    e.task = "tool_use".into();
    cases.push(("borrowed task", e));
    for (what, exemplar) in cases {
        let err = registry.add_exemplar(&store, exemplar).expect_err(what);
        assert!(!err.to_string().is_empty(), "{what}");
        assert_eq!(
            snapshot(dir.path()),
            before,
            "store changed after rejecting {what}: {err}"
        );
    }
    assert_eq!(
        registry
            .resolve("screwdriver", "handover")
            .unwrap()
            .version(),
        1
    );
}

#[test]
fn retraining_the_same_exemplars_gives_byte_identical_files() {
    let (dir, store) = store_copy();
    let before = snapshot(dir.path());
    let mut registry = ModelRegistry::load(&store).unwrap();
    for (class, task) in [("cup", "handover"), ("hammer", "tool_use")] {
        let model = registry.retrain(&store, class, task).unwrap();
        assert_eq!(model.version, 1, "an unchanged refit keeps its version");
    }
    assert_eq!(snapshot(dir.path()), before);
    let shipped = std::fs::read(Path::new(SHIPPED).join("task_models/cup/handover.json")).unwrap();
    // Refit from scratch elsewhere: same bytes as the shipped file.
    let fresh = tempfile::tempdir().unwrap();
    copy_dir(
        &Path::new(SHIPPED).join("classes"),
        &fresh.path().join("classes"),
    );
    copy_dir(
        &Path::new(SHIPPED).join("exemplars"),
        &fresh.path().join("exemplars"),
    );
    let fresh_store = ModelStore::open(fresh.path()).unwrap();
    let mut fresh_registry = ModelRegistry::load(&fresh_store).unwrap();
    fresh_registry
        .retrain(&fresh_store, "cup", "handover")
        .unwrap();
    let refit = std::fs::read(fresh.path().join("task_models/cup/handover.json")).unwrap();
    assert_eq!(refit, shipped);
}
