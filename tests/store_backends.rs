//! One store test suite, run against both backends of `StateStore`: the `models/`
//! directory and PostgreSQL (a throwaway cluster, see `pg_common`). Each case gets a fresh
//! store seeded (where it needs one) by `copy_state` from the shipped models.

mod pg_common;

use keygrasp::outcomes::{OutcomeKey, OutcomeRecord};
use keygrasp::store::{copy_state, ExemplarChange, ModelDoc, ModelStore, StateStore, StoreError};
use keygrasp::task_model::{model_text, read_exemplar, Exemplar, ModelRegistry};
use std::path::PathBuf;
use std::sync::Arc;

type MakeStore<'a> = dyn FnMut() -> Arc<dyn StateStore> + 'a;

fn shipped() -> ModelStore {
    ModelStore::open(&PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models"
    )))
    .unwrap()
}

fn seeded(make: &mut MakeStore) -> Arc<dyn StateStore> {
    let store = make();
    let report = copy_state(&shipped(), &*store, false).unwrap();
    assert!(report.classes >= 6 && report.models >= 9, "{report:?}");
    store
}

/// A distinct valid exemplar of screwdriver/tool_use: a shipped one moved by `k` × 0.1 mm.
fn variant(store: &dyn StateStore, k: usize) -> Exemplar {
    let id = store.exemplar_ids("screwdriver", "tool_use").unwrap()[0].clone();
    let mut exemplar = read_exemplar(store, "screwdriver", "tool_use", &id).unwrap();
    for p in &mut exemplar.grasp_points {
        p.x += k as f64 * 1e-4;
    }
    exemplar.id = String::new();
    exemplar.with_id()
}

fn outcome(id: &str, at: f64) -> OutcomeRecord {
    OutcomeRecord {
        id: id.into(),
        key: OutcomeKey {
            class: "cup".into(),
            task: "pour".into(),
            model_id: "cup/pour".into(),
            model_version: 3,
        },
        plan_id: "p1".into(),
        grasp_rank: 1,
        score: 0.7,
        stability: Some(0.8),
        predicted_success: 0.6,
        held: true,
        task_met: false,
        synthetic: false,
        note: "suite".into(),
        reported_unix_s: at,
        contacts_m: vec![[0.1, 0.2, 0.3]],
        keypoints_m: Default::default(),
    }
}

fn empty_store_has_nothing(make: &mut MakeStore) {
    let store = make();
    assert!(store.classes().unwrap().is_empty());
    assert!(store.exemplar_ids("cup", "pour").unwrap().is_empty());
    assert_eq!(store.model_json("cup", "pour").unwrap(), None);
    assert!(store.model_versions().unwrap().is_empty());
    assert!(matches!(
        store.exemplar_json("cup", "pour", "ex-0000000000000000"),
        Err(StoreError::NotFound { .. })
    ));
}

fn seeding_copies_everything_and_is_idempotent(make: &mut MakeStore) {
    let store = seeded(make);
    let from = shipped();
    assert_eq!(store.classes().unwrap(), from.classes().unwrap());
    assert_eq!(
        store.model_versions().unwrap(),
        StateStore::model_versions(&from).unwrap()
    );
    for (class, task) in store.model_versions().unwrap().keys() {
        assert_eq!(
            store.model_json(class, task).unwrap(),
            from.model_json(class, task).unwrap(),
            "{class}/{task}: the model text is kept byte for byte"
        );
        assert_eq!(
            store.exemplar_ids(class, task).unwrap(),
            StateStore::exemplar_ids(&from, class, task).unwrap()
        );
    }
    let again = copy_state(&from, &*store, false).unwrap();
    assert_eq!((again.classes, again.models), (0, 0), "{again:?}");
    assert!(again.models_unchanged >= 9);
}

fn an_upload_commits_exemplar_and_version_together(make: &mut MakeStore) {
    let store = seeded(make);
    let mut registry = ModelRegistry::load(&*store).unwrap();
    let before = registry.models()[&("screwdriver".into(), "tool_use".into())].version;
    let exemplar = variant(&*store, 3);
    let added = registry.add_exemplar(&*store, exemplar.clone()).unwrap();
    assert_eq!(added.model.version, before + 1);
    let ids = store.exemplar_ids("screwdriver", "tool_use").unwrap();
    assert!(ids.contains(&added.exemplar_id));
    assert_eq!(added.model.exemplar_ids, ids);
    let back = read_exemplar(&*store, "screwdriver", "tool_use", &added.exemplar_id).unwrap();
    // JSON keeps every float to the last bit or one ulp off: compare to 1 nm.
    assert_eq!(back.grasp_points.len(), exemplar.grasp_points.len());
    let worst_m = back
        .grasp_points
        .iter()
        .zip(&exemplar.grasp_points)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(worst_m < 1e-9, "stored exemplar moved by {worst_m} m");
    assert_eq!(
        back.keypoints.keys().collect::<Vec<_>>(),
        exemplar.keypoints.keys().collect::<Vec<_>>()
    );
    assert_eq!(
        store.model_json("screwdriver", "tool_use").unwrap(),
        Some(model_text(&added.model).unwrap())
    );
    assert_eq!(
        store.model_versions().unwrap()[&("screwdriver".into(), "tool_use".into())],
        before + 1
    );
    // Another reader of the same store sees the same state.
    let reloaded = ModelRegistry::load(&*store).unwrap();
    assert_eq!(
        reloaded.models()[&("screwdriver".into(), "tool_use".into())].version,
        before + 1
    );
    let model = registry
        .delete_exemplar(&*store, &added.exemplar_id)
        .unwrap();
    assert_eq!(model.version, before + 2);
    assert!(!store
        .exemplar_ids("screwdriver", "tool_use")
        .unwrap()
        .contains(&added.exemplar_id));
}

fn a_stale_writer_is_refused_by_a_shared_store(make: &mut MakeStore) {
    let store = seeded(make);
    let mut first = ModelRegistry::load(&*store).unwrap();
    let mut second = ModelRegistry::load(&*store).unwrap();
    first.add_exemplar(&*store, variant(&*store, 5)).unwrap();
    let late = second.add_exemplar(&*store, variant(&*store, 6));
    if store.is_shared() {
        assert!(
            matches!(
                late,
                Err(keygrasp::task_model::TaskModelError::Store(
                    StoreError::Conflict(_)
                ))
            ),
            "{late:?}"
        );
        // Nothing of the refused upload was stored.
        assert!(!store
            .exemplar_ids("screwdriver", "tool_use")
            .unwrap()
            .contains(&variant(&*store, 6).id));
    } else {
        // One writer per directory: the last write wins, as it always has.
        assert!(late.is_ok(), "{late:?}");
    }
}

fn a_refused_commit_changes_nothing(make: &mut MakeStore) {
    let store = seeded(make);
    let key = ("cup".to_string(), "pour".to_string());
    let text = store.model_json("cup", "pour").unwrap();
    // Removing an exemplar that is not stored fails, and the model stays as it was.
    let mut model: keygrasp::task_model::TaskModel =
        serde_json::from_slice(text.as_deref().unwrap()).unwrap();
    model.version += 1;
    let text_next = model_text(&model).unwrap();
    let doc = ModelDoc {
        class: "cup",
        task: "pour",
        version: model.version,
        text: &text_next,
    };
    let refused = store.commit_model(ExemplarChange::Remove("ex-00000000deadbeef"), doc);
    assert!(
        matches!(refused, Err(StoreError::NotFound { .. })),
        "{refused:?}"
    );
    if store.is_shared() {
        assert_eq!(store.model_json("cup", "pour").unwrap(), text);
        assert_eq!(
            store.model_versions().unwrap()[&key],
            model.version - 1,
            "a failed transaction leaves the version"
        );
    }
}

fn names_that_escape_are_refused(make: &mut MakeStore) {
    let store = make();
    for bad in ["../etc", "Cup", "a/b", ""] {
        assert!(
            matches!(
                store.exemplar_ids(bad, "pour"),
                Err(StoreError::BadName { .. })
            ),
            "{bad:?}"
        );
    }
}

fn outcomes_are_kept_in_order_and_once(make: &mut MakeStore) {
    let store = make();
    let doc = |id: &str, at: f64| outcome(id, at).to_doc().unwrap();
    store.append_outcome(&doc("b2", 20.0)).unwrap();
    store.append_outcome(&doc("a1", 10.0)).unwrap();
    let got = store.outcomes().unwrap();
    assert_eq!(
        got.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(),
        ["a1", "b2"]
    );
    assert_eq!(
        OutcomeRecord::from_doc(&got[0]).unwrap(),
        outcome("a1", 10.0)
    );
    assert!(matches!(
        store.append_outcome(&doc("a1", 11.0)),
        Err(StoreError::Conflict(_))
    ));
    assert_eq!(store.outcomes().unwrap().len(), 2);
}

/// The service's outcome store on a state store (how a fleet's replicas keep outcomes):
/// stored before counted, refused twice, read back on reopening, synthetic ones apart.
fn the_outcome_store_keeps_its_records_in_the_state(make: &mut MakeStore) {
    use keygrasp::outcomes::OutcomeStore;
    let store = make();
    let mut outcomes = OutcomeStore::open_shared(store.clone()).unwrap();
    assert!(outcomes.records().is_empty());
    let mut synthetic = outcome("s1", 12.0);
    synthetic.synthetic = true;
    outcomes.append(outcome("a1", 10.0)).unwrap();
    outcomes.append(synthetic.clone()).unwrap();
    assert!(
        outcomes.append(outcome("a1", 13.0)).is_err(),
        "stored twice"
    );
    let key = outcome("a1", 0.0).key;
    let counts = outcomes.counts()[&key];
    assert_eq!((counts.reported, counts.synthetic), (1, 1));
    assert_eq!(store.outcomes().unwrap().len(), 2);

    let mut reopened = OutcomeStore::open_shared(store.clone()).unwrap();
    assert_eq!(reopened.counts()[&key], counts);
    assert_eq!(reopened.get("s1"), Some(&synthetic));
    // What another replica committed is counted once, and not written again.
    assert!(!reopened.take_in(outcome("a1", 10.0)));
    assert!(reopened.take_in(outcome("c1", 14.0)));
    assert_eq!(reopened.counts()[&key].reported, 2);
    assert_eq!(store.outcomes().unwrap().len(), 2);
}

/// One case of the suite: its name and the function that runs it on a store factory.
type Case = (&'static str, fn(&mut MakeStore));

const SUITE: &[Case] = &[
    ("empty_store_has_nothing", empty_store_has_nothing),
    (
        "seeding_copies_everything_and_is_idempotent",
        seeding_copies_everything_and_is_idempotent,
    ),
    (
        "an_upload_commits_exemplar_and_version_together",
        an_upload_commits_exemplar_and_version_together,
    ),
    (
        "a_stale_writer_is_refused_by_a_shared_store",
        a_stale_writer_is_refused_by_a_shared_store,
    ),
    (
        "a_refused_commit_changes_nothing",
        a_refused_commit_changes_nothing,
    ),
    (
        "names_that_escape_are_refused",
        names_that_escape_are_refused,
    ),
    (
        "outcomes_are_kept_in_order_and_once",
        outcomes_are_kept_in_order_and_once,
    ),
    (
        "the_outcome_store_keeps_its_records_in_the_state",
        the_outcome_store_keeps_its_records_in_the_state,
    ),
];

#[test]
fn directory_backend_passes_the_suite() {
    for (name, case) in SUITE {
        let dirs: std::cell::RefCell<Vec<tempfile::TempDir>> = Default::default();
        let mut make = || -> Arc<dyn StateStore> {
            let dir = tempfile::tempdir().unwrap();
            let store = ModelStore::create(&dir.path().join("models"))
                .unwrap()
                .with_outcomes_dir(&dir.path().join("outcomes"));
            dirs.borrow_mut().push(dir);
            Arc::new(store)
        };
        println!("dir: {name}");
        case(&mut make);
    }
}

#[test]
fn postgres_backend_passes_the_suite() {
    let cluster = pg_common::PgCluster::start();
    for (i, (name, case)) in SUITE.iter().enumerate() {
        let mut n = 0;
        let mut make = || -> Arc<dyn StateStore> {
            n += 1;
            let url = cluster.create_database(&format!("suite_{i}_{n}"));
            Arc::new(keygrasp::store::PgStore::open_url(&url).unwrap())
        };
        println!("postgres: {name}");
        case(&mut make);
    }
    migrations_are_recorded_once_and_passwords_come_apart(&cluster);
    the_session_registry_names_live_owners_only(&cluster);
}

/// Versions in `migrations/postgres/`.
const MIGRATIONS: i32 = 3;

/// Polls `check` for up to 20 s (heartbeats here are 100 ms, leases 1 s).
fn soon(what: &str, check: impl Fn() -> bool) {
    let start = std::time::Instant::now();
    while start.elapsed() < std::time::Duration::from_secs(20) {
        if check() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    panic!("{what}: not within 20 s");
}

fn the_session_registry_names_live_owners_only(cluster: &pg_common::PgCluster) {
    use keygrasp::store::{PgStore, Replica, SessionRegistry};
    use std::sync::Mutex;
    use std::time::Duration;
    let url = cluster.create_database("registry");
    let store = Arc::new(PgStore::open_url(&url).unwrap());
    let replica = |name: &str| Replica {
        id: name.into(),
        address: format!("{name}.keygrasp:50051"),
    };
    let start = |name: &str, live: &Arc<Mutex<Vec<String>>>| {
        let live = live.clone();
        SessionRegistry::start(
            store.clone(),
            replica(name),
            Box::new(move || live.lock().unwrap().clone()),
            Duration::from_millis(100),
            Duration::from_secs(1),
        )
    };
    let (live_a, live_b) = (Arc::default(), Arc::default());
    let a = start("a", &live_a);
    let b = start("b", &live_b);
    soon("registries healthy", || a.is_healthy() && b.is_healthy());

    live_a.lock().unwrap().push("s1".to_string());
    assert!(a.register("s1"), "a healthy registry confirms the row");
    assert_eq!(b.owner_of("s1").unwrap(), Some(replica("a")));
    // The owner itself does not name itself: it holds the session or it is gone.
    assert_eq!(a.owner_of("s1").unwrap(), None);
    assert_eq!(b.owner_of("nobody").unwrap(), None);

    // Closed: the row goes.
    live_a.lock().unwrap().clear();
    a.remove("s1");
    soon("a closed session is forgotten", || {
        b.owner_of("s1").unwrap().is_none()
    });

    // A session the registration missed (database away) is written by the heartbeat.
    live_a.lock().unwrap().push("s2".to_string());
    soon("the heartbeat registers the live set", || {
        b.owner_of("s2").unwrap() == Some(replica("a"))
    });

    // Graceful shutdown removes every row of the replica at once.
    live_b.lock().unwrap().push("t1".to_string());
    assert!(b.register("t1"));
    assert_eq!(a.owner_of("t1").unwrap(), Some(replica("b")));
    live_b.lock().unwrap().clear();
    assert!(b.remove_all(Duration::from_secs(5)));
    assert_eq!(a.owner_of("t1").unwrap(), None);

    // A crashed replica (its task gone, nothing removed) is named until its lease lapses.
    drop(a);
    assert_eq!(b.owner_of("s2").unwrap(), Some(replica("a")));
    soon("a crashed replica's rows lapse", || {
        b.owner_of("s2").unwrap().is_none()
    });
    // And b's heartbeat sweeps the lapsed row away.
    soon("lapsed rows are swept", || {
        cluster.psql("registry", "SELECT count(*) FROM sessions") == "0"
    });
}

fn migrations_are_recorded_once_and_passwords_come_apart(cluster: &pg_common::PgCluster) {
    let url = cluster.create_database("migrations");
    let first = keygrasp::store::PgStore::open_url(&url).unwrap();
    assert_eq!(first.schema_version().unwrap(), MIGRATIONS);
    drop(first);
    // A second open (another replica) applies nothing again.
    let pw = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(pw.path(), format!("{}\n", pg_common::PASSWORD)).unwrap();
    let config = keygrasp::store::PgConfig::from_url(&cluster.url_without_password("migrations"))
        .unwrap()
        .with_password_file(pw.path())
        .unwrap();
    let shown = format!("{config:?} {}", config.location());
    assert!(!shown.contains(pg_common::PASSWORD), "{shown}");
    let second = keygrasp::store::PgStore::open(config).unwrap();
    assert_eq!(second.schema_version().unwrap(), MIGRATIONS);
    assert_eq!(
        cluster.psql("migrations", "SELECT count(*) FROM keygrasp_schema_version"),
        MIGRATIONS.to_string()
    );
    // A wrong password is refused, and the error does not carry it.
    let wrong = format!(
        "postgres://{}:not-the-password@127.0.0.1:{}/migrations",
        pg_common::USER,
        cluster.port
    );
    let err = keygrasp::store::PgStore::open_url(&wrong).unwrap_err();
    assert!(matches!(err, StoreError::Database { .. }), "{err}");
    assert!(!err.to_string().contains("not-the-password"), "{err}");
}
