//! Sessions, outcomes and classes across a fleet: two real `keygrasp serve` processes on one
//! throwaway PostgreSQL.
//! - a session opened on A and asked for on B gets FAILED_PRECONDITION naming A, with A's id
//!   and address in the response metadata; an id nobody holds is NOT_FOUND on both; once A
//!   closes it, B answers NOT_FOUND too;
//! - an outcome reported on A is a row in the database, counted by B, and only the real one
//!   (not the synthetic one) reaches B's calibration;
//! - a class added in the database with plain SQL is served by both without a restart;
//! - a replica stopped gracefully removes its rows at once; one killed with SIGKILL stops
//!   renewing them and its session ids turn NOT_FOUND when the lease lapses.
//!
//! Every wait polls with a generous deadline; no time is asserted.

mod pg_common;
mod service_common;
mod spawned;

use keygrasp::service::proto::v1 as pb;
use pb::grasp_planner_client::GraspPlannerClient;
use spawned::{shipped_models, Spawned};
use std::time::{Duration, Instant};
use tonic::transport::Channel;

/// Long enough for a loaded CI machine and the 30 s registry lease.
const DEADLINE: Duration = Duration::from_secs(120);
const OWNER: &str = "x-keygrasp-session-owner";
const OWNER_ADDRESS: &str = "x-keygrasp-session-owner-address";

async fn eventually<F, Fut>(what: &str, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let start = Instant::now();
    while start.elapsed() < DEADLINE {
        if check().await {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("{what}: not within {DEADLINE:?}");
}

async fn client(server: &Spawned) -> GraspPlannerClient<Channel> {
    GraspPlannerClient::connect(server.grpc_uri())
        .await
        .unwrap()
        .max_decoding_message_size(64 << 20)
}

async fn open(client: &mut GraspPlannerClient<Channel>, class: &str) -> String {
    client
        .open_session(pb::OpenSessionRequest {
            object_class: class.into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .session_id
}

async fn plan(
    client: &mut GraspPlannerClient<Channel>,
    id: &str,
) -> Result<pb::PlanGraspResponse, tonic::Status> {
    client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id.into(),
            task: "handover".into(),
            max_grasps: 3,
            seed: 1,
            ..Default::default()
        })
        .await
        .map(|r| r.into_inner())
}

async fn close(client: &mut GraspPlannerClient<Channel>, id: &str) -> Result<(), tonic::Status> {
    client
        .close_session(pb::CloseSessionRequest {
            session_id: id.into(),
        })
        .await
        .map(|_| ())
}

/// Streams the cup frames into `id` and plans handover.
async fn fuse_and_plan(
    client: &mut GraspPlannerClient<Channel>,
    id: &str,
) -> pb::PlanGraspResponse {
    let messages: Vec<_> = service_common::wire_frames("cup", 1, 3)
        .into_iter()
        .map(|f| pb::StreamFramesRequest {
            session_id: id.into(),
            frame: Some(f),
        })
        .collect();
    client
        .stream_frames(tokio_stream::iter(messages))
        .await
        .unwrap();
    let planned = plan(client, id).await.unwrap();
    assert!(planned.found, "{:?}", planned.refusal);
    planned
}

/// True when `status` is the FAILED_PRECONDITION that names `owner` at `address`.
fn names_owner(status: &tonic::Status, owner: &str, address: &str) -> bool {
    status.code() == tonic::Code::FailedPrecondition
        && status.message().contains(owner)
        && status.metadata().get(OWNER).is_some_and(|v| v == owner)
        && status
            .metadata()
            .get(OWNER_ADDRESS)
            .is_some_and(|v| v == address)
}

async fn stored_counts(http: &reqwest::Client, server: &Spawned) -> (u64, u64) {
    let Ok(response) = http.get(server.url("/v1/outcomes")).send().await else {
        return (0, 0);
    };
    let body: serde_json::Value = response.json().await.unwrap_or_default();
    let rows = body["outcomes"].as_array().cloned().unwrap_or_default();
    let sum = |field: &str| rows.iter().filter_map(|r| r[field].as_u64()).sum();
    (sum("reported"), sum("synthetic"))
}

async fn serves_class(http: &reqwest::Client, server: &Spawned, class: &str) -> bool {
    let Ok(response) = http.get(server.url("/v1/models")).send().await else {
        return false;
    };
    let body: serde_json::Value = response.json().await.unwrap_or_default();
    body.to_string().contains(&format!("\"{class}\""))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_outcomes_and_classes_across_two_replicas() {
    let cluster = pg_common::PgCluster::start();
    let url = cluster.create_database("sessions");
    let imported = std::process::Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args(["store", "import", "--from"])
        .arg(shipped_models())
        .args(["--to", &url])
        .env_remove("KEYGRASP_STORE")
        .output()
        .expect("run keygrasp store import");
    assert!(imported.status.success(), "{imported:?}");

    let work = tempfile::tempdir().unwrap();
    let store = cluster.url_without_password("sessions");
    let start = |name: &str| {
        let id = format!("replica-{name}");
        Spawned::start_with_env(
            &shipped_models(),
            &work.path().join(format!("{name}.outcomes")),
            &work.path().join(format!("{name}.log")),
            &[
                ("KEYGRASP_STORE", store.as_str()),
                ("KEYGRASP_DB_PASSWORD", pg_common::PASSWORD),
                ("KEYGRASP_REPLICA_ID", id.as_str()),
            ],
        )
    };
    let a = start("a");
    let b = start("b");
    let http = reqwest::Client::new();
    for server in [&a, &b] {
        eventually("replica ready", || async {
            http.get(server.url("/readyz"))
                .send()
                .await
                .is_ok_and(|r| r.status() == 200)
        })
        .await;
    }
    let (mut on_a, mut on_b) = (client(&a).await, client(&b).await);
    let a_address = a.grpc_addr.to_string();

    // A's session, asked for on B: FAILED_PRECONDITION naming A, for plans and closes.
    let id = open(&mut on_a, "cup").await;
    eventually("B names A as the owner", || {
        let (mut client, id, address) = (on_b.clone(), id.clone(), a_address.clone());
        async move {
            names_owner(
                &plan(&mut client, &id).await.unwrap_err(),
                "replica-a",
                &address,
            )
        }
    })
    .await;
    let refused = close(&mut on_b, &id).await.unwrap_err();
    assert!(
        names_owner(&refused, "replica-a", &a_address),
        "{refused:?}"
    );
    // An id nobody holds is NOT_FOUND on both replicas.
    let unknown = "0123456789abcdef0123456789abcdef";
    for client in [&mut on_a, &mut on_b] {
        let status = plan(client, unknown).await.unwrap_err();
        assert_eq!(status.code(), tonic::Code::NotFound, "{status:?}");
        assert!(status.metadata().get(OWNER).is_none());
    }

    // Outcomes reported on A are rows in the database that B counts; only the real one
    // reaches B's calibration.
    let planned = fuse_and_plan(&mut on_a, &id).await;
    for synthetic in [true, false] {
        on_a.report_outcome(pb::ReportOutcomeRequest {
            session_id: id.clone(),
            plan_id: planned.plan_id.clone(),
            grasp_rank: 1,
            held: true,
            task_met: true,
            note: "fleet test".into(),
            synthetic,
            propose_exemplar: false,
        })
        .await
        .unwrap();
    }
    assert_eq!(
        cluster.psql("sessions", "SELECT count(*) FROM outcomes"),
        "2"
    );
    assert!(
        !work.path().join("a.outcomes").join("records").exists(),
        "with the database store, outcome records are not files"
    );
    eventually("B counts A's outcomes", || async {
        stored_counts(&http, &b).await == (1, 1)
    })
    .await;
    let on_b_id = open(&mut on_b, "cup").await;
    let planned_on_b = fuse_and_plan(&mut on_b, &on_b_id).await;
    let calibration = planned_on_b.grasps[0]
        .calibration
        .as_ref()
        .expect("provenance");
    assert_eq!(
        calibration.reported_samples, 1,
        "B calibrates with A's real outcome, not with the synthetic one"
    );

    // A closes its session: B stops naming A.
    close(&mut on_a, &id).await.unwrap();
    eventually("B answers NOT_FOUND for a closed session", || {
        let (mut client, id) = (on_b.clone(), id.clone());
        async move { plan(&mut client, &id).await.unwrap_err().code() == tonic::Code::NotFound }
    })
    .await;
    assert_eq!(
        plan(&mut on_a, &id).await.unwrap_err().code(),
        tonic::Code::NotFound
    );

    // A class added with plain SQL is served by both replicas without a restart.
    cluster.psql(
        "sessions",
        "INSERT INTO classes (name, body) SELECT 'mug2', \
         regexp_replace(body, '\"name\": \"cup\"', '\"name\": \"mug2\"') FROM classes WHERE name = 'cup'",
    );
    for server in [&a, &b] {
        eventually("the new class is served", || {
            serves_class(&http, server, "mug2")
        })
        .await;
    }
    let mug = open(&mut on_b, "mug2").await;
    assert_eq!(mug.len(), 32);

    // Graceful shutdown (SIGTERM) of B removes its rows: A answers NOT_FOUND for them.
    drop(on_b);
    let status = std::process::Command::new("kill")
        .args(["-TERM", &b.pid().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    eventually("B has stopped", || async {
        let log = b.log();
        log.contains("keygrasp stopped") || log.contains("drain deadline passed")
    })
    .await;
    assert!(b.log().contains("session registry started"), "{}", b.log());
    // Removed, not lapsed: the rows were renewed moments ago, for 30 s.
    assert_eq!(
        cluster.psql(
            "sessions",
            "SELECT count(*) FROM sessions WHERE owner = 'replica-b'"
        ),
        "0"
    );
    let gone = plan(&mut on_a, &mug).await.unwrap_err();
    assert_eq!(gone.code(), tonic::Code::NotFound, "{gone:?}");

    // A replica killed with SIGKILL leaves rows that lapse with their lease.
    let c = start("c");
    eventually("replica C ready", || async {
        http.get(c.url("/readyz"))
            .send()
            .await
            .is_ok_and(|r| r.status() == 200)
    })
    .await;
    let mut on_c = client(&c).await;
    let doomed = open(&mut on_c, "cup").await;
    let c_address = c.grpc_addr.to_string();
    eventually("A names C as the owner", || {
        let (mut client, id, address) = (on_a.clone(), doomed.clone(), c_address.clone());
        async move {
            names_owner(
                &plan(&mut client, &id).await.unwrap_err(),
                "replica-c",
                &address,
            )
        }
    })
    .await;
    c.kill9();
    eventually("A answers NOT_FOUND once C's lease lapsed", || {
        let (mut client, id) = (on_a.clone(), doomed.clone());
        async move { plan(&mut client, &id).await.unwrap_err().code() == tonic::Code::NotFound }
    })
    .await;
}
