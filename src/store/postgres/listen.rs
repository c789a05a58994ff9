//! Change notifications: every commit of a model sends `NOTIFY keygrasp_models,
//! '<class>/<task>@<version>'` inside its transaction, every change of a class definition
//! `'class:<name>'` and every stored outcome `'outcome:<id>'` (triggers, migration 0003),
//! so listeners hear of a change only once it is committed. A listener holds one connection of its own (outside the pool: a pooled
//! connection would drop its LISTEN when recycled) and reconnects with backoff. Since
//! notifications sent while it was away are lost, every (re)connection is announced as
//! [`StoreEvent::Connected`], on which the receiver compares versions to catch up.

use super::{PgStore, CONNECT_TIMEOUT};
use std::sync::mpsc::Sender;
use std::time::Duration;

/// The channel models are announced on.
pub const NOTIFY_CHANNEL: &str = "keygrasp_models";

/// First and longest wait between two connection attempts.
const BACKOFF: (Duration, Duration) = (Duration::from_millis(250), Duration::from_secs(5));

/// What a listener reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StoreEvent {
    /// Listening (again): notifications may have been missed, compare versions.
    Connected,
    /// A model version was committed.
    Changed {
        /// Object class.
        class: String,
        /// Task.
        task: String,
        /// The committed version.
        version: u64,
    },
    /// A class definition was added, changed or removed.
    ClassChanged {
        /// The class.
        name: String,
    },
    /// An outcome was stored (by any replica).
    OutcomeAdded {
        /// Its id.
        id: String,
    },
    /// The listening connection is lost or cannot be made; retrying with backoff.
    Lost(String),
}

impl StoreEvent {
    /// Parses a notification payload `class/task@version`, `class:<name>` or `outcome:<id>`.
    pub fn parse_payload(payload: &str) -> Option<StoreEvent> {
        if let Some(id) = payload.strip_prefix("outcome:") {
            return (!id.is_empty()).then(|| StoreEvent::OutcomeAdded { id: id.to_string() });
        }
        if let Some(name) = payload.strip_prefix("class:") {
            return (!name.is_empty()).then(|| StoreEvent::ClassChanged {
                name: name.to_string(),
            });
        }
        let (id, version) = payload.rsplit_once('@')?;
        let (class, task) = id.split_once('/')?;
        Some(StoreEvent::Changed {
            class: class.to_string(),
            task: task.to_string(),
            version: version.parse().ok()?,
        })
    }
}

impl PgStore {
    /// Starts listening; events go to `events` until its receiver is dropped (then the
    /// listener stops at its next event).
    pub fn listen(&self, events: Sender<StoreEvent>) {
        let config = self.config().driver().clone();
        self.spawn(async move {
            let mut wait = BACKOFF.0;
            loop {
                let why = match listen_once(&config, &events).await {
                    Ok(()) => return,
                    Err(why) => why,
                };
                if events.send(StoreEvent::Lost(why)).is_err() {
                    return;
                }
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(BACKOFF.1);
            }
        });
    }
}

/// One connection's life: `Ok` when the receiver is gone, `Err` when the connection is.
async fn listen_once(
    config: &tokio_postgres::Config,
    events: &Sender<StoreEvent>,
) -> Result<(), String> {
    let connect = config.connect(tokio_postgres::NoTls);
    let (client, mut connection) = tokio::time::timeout(CONNECT_TIMEOUT, connect)
        .await
        .map_err(|_| "connecting timed out".to_string())?
        .map_err(|e| e.to_string())?;
    let (note_tx, mut note_rx) = tokio::sync::mpsc::unbounded_channel();
    let driver = tokio::spawn(async move {
        let mut stream = futures::stream::poll_fn(move |cx| connection.poll_message(cx));
        use futures::StreamExt;
        while let Some(message) = stream.next().await {
            match message {
                Ok(tokio_postgres::AsyncMessage::Notification(n)) => {
                    if note_tx.send(Ok(n.payload().to_string())).is_err() {
                        return;
                    }
                }
                Ok(_) => {}
                Err(e) => {
                    let _ = note_tx.send(Err(e.to_string()));
                    return;
                }
            }
        }
        let _ = note_tx.send(Err("the server closed the connection".into()));
    });
    let listened = client
        .batch_execute(&format!("LISTEN {NOTIFY_CHANNEL}"))
        .await
        .map_err(|e| e.to_string());
    if let Err(why) = listened {
        driver.abort();
        return Err(why);
    }
    if events.send(StoreEvent::Connected).is_err() {
        driver.abort();
        return Ok(());
    }
    // Keep-alive: a database that vanished without closing the socket is noticed here.
    let mut ping = tokio::time::interval(Duration::from_secs(5));
    loop {
        tokio::select! {
            note = note_rx.recv() => match note {
                Some(Ok(payload)) => {
                    let Some(event) = StoreEvent::parse_payload(&payload) else {
                        tracing::warn!(%payload, "ignored a malformed model notification");
                        continue;
                    };
                    if events.send(event).is_err() {
                        driver.abort();
                        return Ok(());
                    }
                }
                Some(Err(why)) => return Err(why),
                None => return Err("the connection ended".into()),
            },
            _ = ping.tick() => {
                let pinged = tokio::time::timeout(CONNECT_TIMEOUT, client.simple_query("SELECT 1")).await;
                match pinged {
                    Ok(Ok(_)) => {}
                    Ok(Err(e)) => { driver.abort(); return Err(e.to_string()); }
                    Err(_) => { driver.abort(); return Err("the database stopped answering".into()); }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payloads_parse() {
        assert_eq!(
            StoreEvent::parse_payload("mug/pour@12"),
            Some(StoreEvent::Changed {
                class: "mug".into(),
                task: "pour".into(),
                version: 12
            })
        );
        assert_eq!(StoreEvent::parse_payload("mug@1"), None);
        assert_eq!(
            StoreEvent::parse_payload("class:mug"),
            Some(StoreEvent::ClassChanged { name: "mug".into() })
        );
        assert_eq!(StoreEvent::parse_payload("class:"), None);
        assert_eq!(
            StoreEvent::parse_payload("outcome:0f"),
            Some(StoreEvent::OutcomeAdded { id: "0f".into() })
        );
        assert_eq!(StoreEvent::parse_payload("mug/pour@x"), None);
    }
}
