//! The session registry: which replica of a fleet holds each open session (not in the
//! paper, which has one process and one session table). Sessions stay in their owner's
//! memory; the `sessions` table (migration 0002) only says where they are, so a replica
//! asked about a session it does not hold can answer "replica X has it" instead of "no such
//! session".
//!
//! Writes go through one ordered queue, served by one task on the store's runtime, so a
//! close can never overtake the registration of the same session. Every `heartbeat` the
//! task also writes the owner's whole live set ([`SessionRegistry::start`]'s `live`):
//! rows of sessions it holds are renewed (`expires_at = now + lease`), its rows of sessions
//! it no longer holds are removed, and every lapsed row of any replica is swept. That one
//! statement set puts right whatever was lost while the database was away (registrations
//! and removals are then skipped, not queued), and it is also how a restarted replica
//! clears the rows its previous run left: its first live set is empty.
//!
//! A crashed replica renews nothing: its rows lapse after `lease` and lookups ignore lapsed
//! rows at once, so its ids answer NOT_FOUND again, as an id nobody knows does.

use super::{db, get, PgStore};
use crate::store::StoreError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How often the live set is written (renewals, removals, sweeping of lapsed rows).
pub const HEARTBEAT: Duration = Duration::from_secs(5);
/// How long a row outlives its last renewal: several heartbeats, so one slow round trip
/// does not make a live session look gone.
pub const LEASE: Duration = Duration::from_secs(30);
/// The longest a registration is waited for (only while the database answers): long
/// enough for a loaded database, short enough that OpenSession stays quick.
pub const REGISTER_WAIT: Duration = Duration::from_millis(250);
/// The longest a lookup of a foreign id may take before the caller answers without it.
pub const LOOKUP_WAIT: Duration = Duration::from_millis(500);
/// The longest one queued statement may take (the pool's own timeouts are longer).
const STATEMENT_WAIT: Duration = Duration::from_secs(2);

/// Who a replica is to the others.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Replica {
    /// Unique in the fleet (a pod name, `host:port`).
    pub id: String,
    /// Where clients reach its gRPC port (`host:port`).
    pub address: String,
}

/// The replicas' live session sets, read by the registry's task at each heartbeat.
pub type LiveSessions = Box<dyn Fn() -> Vec<String> + Send + Sync>;

enum Op {
    Register {
        id: String,
        done: std::sync::mpsc::SyncSender<bool>,
    },
    Remove(String),
    RemoveAll(std::sync::mpsc::SyncSender<bool>),
}

/// A replica's handle on the registry (see the module header).
pub struct SessionRegistry {
    store: Arc<PgStore>,
    me: Replica,
    ops: tokio::sync::mpsc::UnboundedSender<Op>,
    healthy: Arc<AtomicBool>,
}

impl std::fmt::Debug for SessionRegistry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SessionRegistry({} at {})", self.me.id, self.me.address)
    }
}

impl SessionRegistry {
    /// Starts the registry task of replica `me` on `store`; `live` gives the ids of the
    /// sessions it holds. The first heartbeat runs at once. The task ends when the handle
    /// is dropped (its rows then lapse, as a crashed replica's do, unless
    /// [`SessionRegistry::remove_all`] ran).
    pub fn start(
        store: Arc<PgStore>,
        me: Replica,
        live: LiveSessions,
        heartbeat: Duration,
        lease: Duration,
    ) -> SessionRegistry {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<Op>();
        let healthy = Arc::new(AtomicBool::new(false));
        let (pool, owner, flag) = (store.pool(), me.clone(), healthy.clone());
        let lease_s = lease.as_secs_f64();
        store.spawn(async move {
            let mut tick = tokio::time::interval(heartbeat);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                let result = tokio::select! {
                    op = rx.recv() => match op {
                        None => return,
                        Some(Op::Register { id, done }) => {
                            // While the database is away nothing waits on it: the next
                            // heartbeat writes the whole live set.
                            let ok = flag.load(Ordering::Acquire)
                                && bounded(register(&pool, &owner, &id, lease_s)).await.is_ok();
                            let _ = done.try_send(ok);
                            if ok { Ok(()) } else { Err(()) }
                        }
                        Some(Op::Remove(id)) => {
                            if !flag.load(Ordering::Acquire) { continue; }
                            bounded(remove(&pool, &owner, &id)).await.map_err(|_| ())
                        }
                        Some(Op::RemoveAll(done)) => {
                            let ok = bounded(remove_all(&pool, &owner)).await.is_ok();
                            let _ = done.try_send(ok);
                            if ok { Ok(()) } else { Err(()) }
                        }
                    },
                    _ = tick.tick() => {
                        let ids = live();
                        match bounded(sync(&pool, &owner, ids, lease_s)).await {
                            Ok(()) => Ok(()),
                            Err(e) => {
                                tracing::debug!(error = %e, "session registry heartbeat failed");
                                Err(())
                            }
                        }
                    }
                };
                flag.store(result.is_ok(), Ordering::Release);
            }
        });
        SessionRegistry {
            store,
            me,
            ops: tx,
            healthy,
        }
    }

    /// This replica.
    pub fn me(&self) -> &Replica {
        &self.me
    }

    /// True when the last registry statement succeeded.
    pub fn is_healthy(&self) -> bool {
        self.healthy.load(Ordering::Acquire)
    }

    /// Registers a session this replica opened. While the database answers, waits for the
    /// row (at most [`REGISTER_WAIT`]) so another replica asked right after OpenSession
    /// finds it; otherwise returns at once and the next heartbeat registers it. Returns
    /// whether the row is known to be written.
    pub fn register(&self, id: &str) -> bool {
        let (done, answer) = std::sync::mpsc::sync_channel(1);
        let sent = self.ops.send(Op::Register {
            id: id.to_string(),
            done,
        });
        if sent.is_err() || !self.is_healthy() {
            return false;
        }
        answer.recv_timeout(REGISTER_WAIT).unwrap_or(false)
    }

    /// Removes a session this replica closed or expired (queued; never waits).
    pub fn remove(&self, id: &str) {
        let _ = self.ops.send(Op::Remove(id.to_string()));
    }

    /// Removes every row of this replica (graceful shutdown), waiting at most `wait`.
    pub fn remove_all(&self, wait: Duration) -> bool {
        let (done, answer) = std::sync::mpsc::sync_channel(1);
        if self.ops.send(Op::RemoveAll(done)).is_err() {
            return false;
        }
        answer.recv_timeout(wait).unwrap_or(false)
    }

    /// The replica that holds session `id`, if another live one does (at most
    /// [`LOOKUP_WAIT`]; a slower or lost database is an error).
    pub fn owner_of(&self, id: &str) -> Result<Option<Replica>, StoreError> {
        let (pool, id) = (self.store.pool(), id.to_string());
        let found = self.store.block_within(LOOKUP_WAIT, async move {
            let client = get(&pool).await?;
            let row = client
                .query_opt(
                    "SELECT owner, address FROM sessions WHERE id = $1 AND expires_at > now()",
                    &[&id],
                )
                .await
                .map_err(db("look a session up"))?;
            Ok(row.map(|r| Replica {
                id: r.get(0),
                address: r.get(1),
            }))
        })?;
        // A row of our own for a session we do not hold is one the next heartbeat removes.
        Ok(found.filter(|owner| owner.id != self.me.id))
    }
}

async fn bounded(
    statement: impl std::future::Future<Output = Result<(), StoreError>>,
) -> Result<(), StoreError> {
    tokio::time::timeout(STATEMENT_WAIT, statement)
        .await
        .unwrap_or_else(|_| {
            Err(StoreError::Database {
                action: "write the session registry",
                message: format!("no answer within {STATEMENT_WAIT:?}"),
            })
        })
}

const UPSERT: &str = "INSERT INTO sessions (id, owner, address, expires_at)
     SELECT t.id, $2::text, $3::text, now() + make_interval(secs => $4::float8)
     FROM unnest($1::text[]) AS t(id)
     ON CONFLICT (id) DO UPDATE SET owner = excluded.owner, address = excluded.address,
         last_seen = now(), expires_at = excluded.expires_at";

async fn register(
    pool: &deadpool_postgres::Pool,
    me: &Replica,
    id: &str,
    lease_s: f64,
) -> Result<(), StoreError> {
    let client = get(pool).await?;
    let ids = vec![id.to_string()];
    client
        .execute(UPSERT, &[&ids, &me.id, &me.address, &lease_s])
        .await
        .map_err(db("register a session"))?;
    Ok(())
}

async fn remove(pool: &deadpool_postgres::Pool, me: &Replica, id: &str) -> Result<(), StoreError> {
    let client = get(pool).await?;
    client
        .execute(
            "DELETE FROM sessions WHERE id = $1 AND owner = $2",
            &[&id, &me.id],
        )
        .await
        .map_err(db("remove a session"))?;
    Ok(())
}

async fn remove_all(pool: &deadpool_postgres::Pool, me: &Replica) -> Result<(), StoreError> {
    let client = get(pool).await?;
    client
        .execute("DELETE FROM sessions WHERE owner = $1", &[&me.id])
        .await
        .map_err(db("remove the replica's sessions"))?;
    Ok(())
}

async fn sync(
    pool: &deadpool_postgres::Pool,
    me: &Replica,
    live: Vec<String>,
    lease_s: f64,
) -> Result<(), StoreError> {
    let mut client = get(pool).await?;
    let tx = client
        .transaction()
        .await
        .map_err(db("begin a registry heartbeat"))?;
    tx.execute(
        "DELETE FROM sessions WHERE owner = $1 AND NOT (id = ANY($2::text[]))",
        &[&me.id, &live],
    )
    .await
    .map_err(db("remove closed sessions"))?;
    if !live.is_empty() {
        tx.execute(UPSERT, &[&live, &me.id, &me.address, &lease_s])
            .await
            .map_err(db("renew sessions"))?;
    }
    tx.execute("DELETE FROM sessions WHERE expires_at < now()", &[])
        .await
        .map_err(db("sweep lapsed sessions"))?;
    tx.commit()
        .await
        .map_err(db("commit a registry heartbeat"))?;
    Ok(())
}
