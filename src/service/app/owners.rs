//! Sessions in a fleet: this replica's entries in the shared session registry
//! (`store::postgres::registry`), and the answer to a call naming a session that another
//! replica holds (FAILED_PRECONDITION naming the owner) rather than one nobody holds
//! (NOT_FOUND). With a directory store there is one replica, no registry, and every call
//! here is a no-op.
//!
//! Registration waits for the row only while the database answers, and never longer than
//! `REGISTER_WAIT`: a lost database must not stop a robot from opening a session on the
//! replica it reached, and the registry's heartbeat writes the row once it is back. The
//! price is a window (until the next heartbeat) in which another replica answers NOT_FOUND
//! for that session instead of naming its owner; routing on a robot id keeps calls on the
//! owner anyway, so the registry only matters for misrouted calls.

use super::App;
use crate::service::api::echo;
use crate::service::errors::ServiceError;
use crate::service::metrics;
use crate::store::SessionRegistry;
use std::time::Duration;

/// How long a graceful shutdown waits for its rows to be removed.
const UNREGISTER_WAIT: Duration = Duration::from_secs(2);

impl App {
    /// Installs the session registry once the database is loaded.
    pub(crate) fn set_registry(&self, registry: SessionRegistry) {
        if self.registry.set(registry).is_err() {
            tracing::warn!("a session registry was already installed");
        }
    }

    /// Records a session this replica just opened.
    pub(super) fn register_session(&self, id: &str) {
        if let Some(registry) = self.registry.get() {
            let started = std::time::Instant::now();
            let confirmed = registry.register(id);
            metrics::store_call("session_register", started.elapsed());
            if !confirmed {
                tracing::debug!(
                    session_id = id,
                    "session not registered yet: the registry heartbeat will"
                );
            }
        }
    }

    /// Forgets a session this replica closed or expired.
    pub(super) fn unregister_session(&self, id: &str) {
        if let Some(registry) = self.registry.get() {
            registry.remove(id);
        }
    }

    /// On graceful shutdown: removes this replica's rows, so its session ids answer
    /// NOT_FOUND at once instead of after the lease.
    pub fn unregister_all_sessions(&self) {
        if let Some(registry) = self.registry.get() {
            if !registry.remove_all(UNREGISTER_WAIT) {
                tracing::warn!("could not remove this replica's sessions from the registry; they lapse with their lease");
            }
        }
    }

    /// `err` (this replica does not hold `id`), turned into FAILED_PRECONDITION naming the
    /// owner when another live replica holds it.
    pub(super) fn not_held_here(&self, id: &str, err: ServiceError) -> ServiceError {
        let Some(registry) = self.registry.get() else {
            return err;
        };
        let message = match &err {
            ServiceError::NotFound(message) => message.clone(),
            _ => return err,
        };
        let started = std::time::Instant::now();
        let owner = registry.owner_of(id);
        metrics::store_call("session_lookup", started.elapsed());
        match owner {
            Ok(Some(owner)) => ServiceError::SessionElsewhere {
                message: format!(
                    "session {} is open on replica {} ({}), not on this replica ({}): send its calls there \
                     (route a robot's calls to one replica, see \"Running a fleet\")",
                    echo(id),
                    echo(&owner.id),
                    echo(&owner.address),
                    echo(&registry.me().id),
                ),
                owner: owner.id,
                address: owner.address,
            },
            Ok(None) => err,
            Err(lookup) => {
                tracing::warn!(error = %lookup, "cannot ask the session registry");
                ServiceError::NotFound(format!(
                    "{message} (the fleet's session registry could not be asked: {lookup})"
                ))
            }
        }
    }
}
