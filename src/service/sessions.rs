//! The session table: ids, limits (in total and per client), idle expiry. Generic over what
//! a session holds, so the bookkeeping is tested on its own and the payload
//! ([`super::session::Session`]) stays a plain value.
//!
//! A session is idle only when nobody holds it: a request in progress, or a stream that is
//! open on it (it holds the session's `Arc` for its whole life), is activity, however long
//! the gap between two frames.
//!
//! Each session sits behind its own `std::sync::Mutex`: fusion and planning lock it inside
//! a blocking worker, so two sessions never wait for each other and two requests on one
//! session are serialised (a pSDF grid cannot take two frames at once anyway).

use super::api::echo;
use super::errors::ServiceError;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

struct Entry<S> {
    state: Arc<Mutex<S>>,
    last_used: Instant,
    client: String,
}

impl<S> Entry<S> {
    /// Held outside the table: a request or an open stream is using it.
    fn in_use(&self) -> bool {
        Arc::strong_count(&self.state) > 1
    }
}

/// Open sessions keyed by id.
pub struct SessionTable<S> {
    entries: Mutex<HashMap<String, Entry<S>>>,
    max_sessions: usize,
    max_per_client: usize,
    idle_ttl: Duration,
}

/// Locks a std mutex, recovering the data if a worker panicked while holding it: a session
/// is plain data, and the panic already failed that request.
pub fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl<S> SessionTable<S> {
    /// An empty table.
    pub fn new(max_sessions: usize, max_per_client: usize, idle_ttl: Duration) -> Self {
        SessionTable {
            entries: Mutex::new(HashMap::new()),
            max_sessions,
            max_per_client,
            idle_ttl,
        }
    }

    /// The idle time after which a session expires.
    pub fn idle_ttl(&self) -> Duration {
        self.idle_ttl
    }

    /// Inserts a new session of `client` under a fresh random id; RESOURCE_EXHAUSTED when
    /// the table or the client's quota is full.
    pub fn insert(&self, client: &str, state: S) -> Result<String, ServiceError> {
        let mut entries = lock(&self.entries);
        self.drop_expired(&mut entries, Instant::now());
        if entries.len() >= self.max_sessions {
            return Err(ServiceError::ResourceExhausted(format!(
                "the server already holds its maximum of {} sessions; close one or retry later",
                self.max_sessions
            )));
        }
        let held = entries.values().filter(|e| e.client == client).count();
        if held >= self.max_per_client {
            return Err(ServiceError::ResourceExhausted(format!(
                "client {} already holds its maximum of {} sessions; close one first",
                echo(client),
                self.max_per_client
            )));
        }
        let id = new_session_id();
        entries.insert(
            id.clone(),
            Entry {
                state: Arc::new(Mutex::new(state)),
                last_used: Instant::now(),
                client: client.to_string(),
            },
        );
        Ok(id)
    }

    /// The session with this id, marking it used; NOT_FOUND if unknown or expired.
    pub fn get(&self, id: &str) -> Result<Arc<Mutex<S>>, ServiceError> {
        let mut entries = lock(&self.entries);
        let now = Instant::now();
        match entries.get_mut(id) {
            Some(entry)
                if entry.in_use() || now.duration_since(entry.last_used) <= self.idle_ttl =>
            {
                entry.last_used = now;
                Ok(entry.state.clone())
            }
            Some(_) => {
                entries.remove(id);
                Err(not_found(id, "expired"))
            }
            None => Err(not_found(id, "unknown")),
        }
    }

    /// Removes a session, returning its state; NOT_FOUND if unknown or expired.
    pub fn remove(&self, id: &str) -> Result<Arc<Mutex<S>>, ServiceError> {
        let state = self.get(id)?;
        lock(&self.entries).remove(id);
        Ok(state)
    }

    /// Number of open sessions (expired ones not yet swept included).
    pub fn len(&self) -> usize {
        lock(&self.entries).len()
    }

    /// True if there is no session.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Removes every session idle for longer than the TTL; returns their ids.
    pub fn sweep(&self) -> Vec<String> {
        let mut entries = lock(&self.entries);
        let now = Instant::now();
        let expired: Vec<String> = entries
            .iter()
            .filter(|(_, e)| self.is_expired(e, now))
            .map(|(id, _)| id.clone())
            .collect();
        for id in &expired {
            entries.remove(id);
        }
        expired
    }

    fn is_expired(&self, entry: &Entry<S>, now: Instant) -> bool {
        !entry.in_use() && now.duration_since(entry.last_used) > self.idle_ttl
    }

    /// Ids of the sessions that have not expired (what the fleet's session registry lists
    /// for this replica).
    pub fn live_ids(&self) -> Vec<String> {
        let now = Instant::now();
        lock(&self.entries)
            .iter()
            .filter(|(_, e)| !self.is_expired(e, now))
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Every open session, for the dashboard and memory accounting.
    pub fn snapshot(&self) -> Vec<(String, Arc<Mutex<S>>, Duration)> {
        let now = Instant::now();
        lock(&self.entries)
            .iter()
            .map(|(id, e)| (id.clone(), e.state.clone(), now.duration_since(e.last_used)))
            .collect()
    }

    fn drop_expired(&self, entries: &mut HashMap<String, Entry<S>>, now: Instant) -> usize {
        let before = entries.len();
        entries.retain(|_, e| !self.is_expired(e, now));
        before - entries.len()
    }
}

fn not_found(id: &str, why: &str) -> ServiceError {
    ServiceError::NotFound(format!(
        "session {} is {why}: open a new session (sessions expire when idle)",
        echo(id)
    ))
}

/// 128 random bits as hex. Ids are capabilities (whoever knows one can stream into the
/// session), so they come from the OS-seeded CSPRNG, not from a fixed seed.
fn new_session_id() -> String {
    let bits: u128 = rand::random();
    format!("{bits:032x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_sessions_and_reports_unknown_ids() {
        let table = SessionTable::new(2, 2, Duration::from_secs(60));
        let a = table.insert("c", 1u32).unwrap();
        let _b = table.insert("c", 2u32).unwrap();
        assert_eq!(a.len(), 32);
        assert!(matches!(
            table.insert("c", 3),
            Err(ServiceError::ResourceExhausted(_))
        ));
        assert_eq!(*lock(&table.get(&a).unwrap()), 1);
        table.remove(&a).unwrap();
        assert!(matches!(table.get(&a), Err(ServiceError::NotFound(_))));
        assert!(table.insert("c", 3).is_ok());
        assert_eq!(table.len(), 2);
    }

    #[test]
    fn one_client_cannot_take_every_slot() {
        let table = SessionTable::new(4, 2, Duration::from_secs(60));
        table.insert("10.0.0.7", ()).unwrap();
        table.insert("10.0.0.7", ()).unwrap();
        let err = table.insert("10.0.0.7", ()).unwrap_err();
        assert!(matches!(err, ServiceError::ResourceExhausted(ref m) if m.contains("10.0.0.7")));
        table.insert("10.0.0.8", ()).unwrap();
        assert_eq!(table.len(), 3);
    }

    #[test]
    fn unknown_ids_are_echoed_bounded() {
        let table: SessionTable<()> = SessionTable::new(1, 1, Duration::from_secs(60));
        let err = table.get(&"z".repeat(20_000)).unwrap_err();
        assert!(err.to_string().len() < 200, "{}", err.to_string().len());
    }

    #[test]
    fn idle_sessions_expire_unless_in_use() {
        let table = SessionTable::new(4, 4, Duration::from_millis(30));
        let idle = table.insert("c", "idle").unwrap();
        let busy = table.insert("c", "busy").unwrap();
        let held = table.get(&busy).unwrap();
        std::thread::sleep(Duration::from_millis(60));
        assert_eq!(table.live_ids(), vec![busy.clone()]);
        assert_eq!(table.sweep(), vec![idle.clone()]);
        let err = table.get(&idle).unwrap_err();
        assert!(err.to_string().contains("unknown"), "{err}");
        // Held past its TTL (an open stream between two frames) it is still there.
        assert!(table.get(&busy).is_ok());
        drop(held);
        std::thread::sleep(Duration::from_millis(60));
        let err = table.get(&busy).unwrap_err();
        assert!(err.to_string().contains("expired"), "{err}");
        assert!(table.is_empty());
    }
}
