//! Service configuration: defaults that serve the shipped `models/`, overridden by a TOML
//! file, then by `KEYGRASP_*` environment variables and flags (both handled by `keygrasp
//! serve`, flags winning).

use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// Why the configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("config file {path} is invalid: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What toml said.
        source: Box<toml::de::Error>,
    },
    /// A value is out of range.
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

/// How logs are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Text,
    /// One JSON object per line, for log collectors.
    Json,
}

/// What identifies a client for the per-client session quota.
///
/// Behind a proxy every robot shares the proxy's address, so the quota can be keyed by a
/// metadata value the robots send, or by the address a trusted proxy forwards. A metadata
/// key is the client's own claim: use it only where clients are authenticated before they
/// reach the server (a mesh, an authenticating proxy), since a client that changes the
/// value gets a fresh quota.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClientKeySource {
    /// The peer's IP address (the port is ignored: each connection has its own).
    #[default]
    Peer,
    /// The value of this gRPC metadata key; clients that send none are keyed by peer address.
    Metadata(String),
    /// The first address of this header (e.g. `x-forwarded-for`), believed only when the
    /// peer is one of `sessions.trusted_proxies`; otherwise the peer address.
    Forwarded(String),
}

/// Who may fetch a plan's heatmap and surface (`/plans/{id}/…`) and see the dashboard's
/// plan list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ArtefactPolicy {
    /// No artefact is rendered or kept; the endpoints answer 404.
    Off,
    /// The admin bearer token is needed for the artefacts and the plan list.
    #[default]
    Token,
    /// Plan ids (128 random bits) are capabilities: whoever holds one may fetch its
    /// artefacts without a token, until its session closes or expires. The dashboard lists
    /// no plan ids.
    Capability,
}

/// Where the run-time state (classes, exemplars, models) lives: `dir:<path>` or a
/// `postgres://user@host:port/db` URL. Its `Debug` hides a password written in the URL.
#[derive(Clone, PartialEq, Eq, Deserialize)]
#[serde(transparent)]
pub struct StoreSetting(pub String);

impl std::fmt::Debug for StoreSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", redact_url(&self.0))
    }
}

/// The store URL with any password in its user part replaced by `***`.
pub fn redact_url(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_string();
    };
    let (authority, tail) = match rest.find('/') {
        Some(i) => rest.split_at(i),
        None => (rest, ""),
    };
    match authority.rsplit_once('@') {
        Some((user, host)) if user.contains(':') => {
            let name = user.split(':').next().unwrap_or("");
            format!("{scheme}://{name}:***@{host}{tail}")
        }
        _ => url.to_string(),
    }
}

/// The machine's name (the pod name in Kubernetes), for the default replica id.
fn hostname() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let name: String = name
        .trim()
        .chars()
        .filter(|c| c.is_ascii_graphic())
        .take(100)
        .collect();
    if name.is_empty() {
        "keygrasp".into()
    } else {
        name
    }
}

/// The parsed [`StoreSetting`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StoreSpec {
    /// A `models/`-layout directory.
    Dir(PathBuf),
    /// A PostgreSQL URL (may hold a password: do not log it, see [`redact_url`]).
    Postgres(String),
}

/// Limits on what clients may hold in the server.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SessionLimitsConfig {
    /// Open sessions at once; one more gets RESOURCE_EXHAUSTED.
    pub max_sessions: usize,
    /// Frames fused per session.
    pub max_frames_per_session: u32,
    /// Pixels of one frame (width × height).
    pub max_frame_pixels: u64,
    /// Memory of one session's pSDF grid and keypoint observations.
    pub max_session_memory_bytes: u64,
    /// Memory of all sessions together.
    pub max_total_memory_bytes: u64,
    /// A session with no request for this long is closed.
    pub idle_ttl_s: f64,
    /// How often the sweeper looks for idle sessions.
    pub sweep_interval_s: f64,
    /// Open sessions one client may hold at once.
    pub max_sessions_per_client: usize,
    /// What identifies a client for that quota.
    pub client_key: ClientKeySource,
    /// Peers whose forwarded-address header is believed (`client_key = { forwarded = … }`).
    pub trusted_proxies: Vec<std::net::IpAddr>,
    /// Smallest voxel a session may ask for, metres: memory grows with the inverse cube.
    pub min_voxel_size_m: f64,
    /// Voxel blocks (8³ voxels, about 6 KiB each) one frame may allocate.
    pub max_blocks_per_frame: usize,
}

impl Default for SessionLimitsConfig {
    fn default() -> Self {
        SessionLimitsConfig {
            max_sessions: 64,
            max_frames_per_session: 32,
            // A 1280×720 D415 frame, with room for 1920×1080 colour-aligned depth.
            max_frame_pixels: 1920 * 1080,
            max_session_memory_bytes: 256 << 20,
            max_total_memory_bytes: 2 << 30,
            idle_ttl_s: 300.0,
            sweep_interval_s: 5.0,
            max_sessions_per_client: 8,
            client_key: ClientKeySource::Peer,
            trusted_proxies: Vec::new(),
            // Half the default 2 mm: below it a tabletop object needs hundreds of MB.
            min_voxel_size_m: 0.001,
            // About 96 MiB: several times what a close 1280×720 view of an object allocates.
            max_blocks_per_frame: 16_384,
        }
    }
}

/// The whole service configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceConfig {
    /// gRPC listen address.
    pub grpc_addr: SocketAddr,
    /// HTTP (REST, metrics, dashboard) listen address.
    pub http_addr: SocketAddr,
    /// The model store: class definitions, exemplars, task models, robot, grippers.
    pub models_dir: PathBuf,
    /// Where classes, exemplars and models are read and committed: `dir:<path>` or
    /// `postgres://…`. Absent: `dir:` + `models_dir` (grippers and the arm are always read
    /// from `models_dir`).
    pub store: Option<StoreSetting>,
    /// File holding the database password (else `KEYGRASP_DB_PASSWORD`, else the URL's).
    pub store_password_file: Option<PathBuf>,
    /// The durable outcome store and exemplar proposals (created if missing). Outcomes
    /// survive restarts here; the calibration prior is `<models_dir>/calibration.json`.
    pub outcomes_dir: PathBuf,
    /// Bearer token of the admin endpoints; with none, they are refused.
    pub admin_token: Option<String>,
    /// Log format.
    pub log_format: LogFormat,
    /// Session limits.
    pub sessions: SessionLimitsConfig,
    /// Largest HTTP request body; larger gets 413.
    pub max_http_body_bytes: usize,
    /// Largest gRPC message (one frame); larger gets RESOURCE_EXHAUSTED from tonic.
    pub max_grpc_message_bytes: usize,
    /// Gripper used when a session names none (a file under `models/grippers/`).
    pub default_gripper: String,
    /// Grasps returned when a request asks for 0.
    pub default_max_grasps: u32,
    /// How many recent plans the dashboard keeps (with their heatmaps).
    pub recent_plans: usize,
    /// Who may read plan artefacts.
    pub plan_artefacts: ArtefactPolicy,
    /// This replica's id in a fleet, unique among the replicas of one database (the
    /// session registry names the owner of a session by it). Default: `<hostname>:<gRPC
    /// port>`.
    pub replica_id: Option<String>,
    /// Where clients reach this replica's gRPC port, told to a client that calls another
    /// replica with one of this replica's sessions. Default: the gRPC listen address, with
    /// the hostname in place of an unspecified IP (`0.0.0.0`).
    pub advertise_addr: Option<String>,
    /// On SIGTERM, how long open streams and calls may run before they are ended with
    /// UNAVAILABLE and the process exits, seconds (Kubernetes kills at 30 s by default).
    pub drain_deadline_s: f64,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            grpc_addr: SocketAddr::from(([0, 0, 0, 0], 50051)),
            http_addr: SocketAddr::from(([0, 0, 0, 0], 8080)),
            models_dir: PathBuf::from("models"),
            store: None,
            store_password_file: None,
            outcomes_dir: PathBuf::from("outcomes"),
            admin_token: None,
            log_format: LogFormat::Text,
            sessions: SessionLimitsConfig::default(),
            max_http_body_bytes: 4 << 20,
            // A float-depth 1920×1080 frame with colour and mask is about 16 MiB.
            max_grpc_message_bytes: 32 << 20,
            default_gripper: "panda_hand".into(),
            default_max_grasps: 5,
            recent_plans: 20,
            plan_artefacts: ArtefactPolicy::Token,
            drain_deadline_s: 20.0,
            replica_id: None,
            advertise_addr: None,
        }
    }
}

impl ServiceConfig {
    /// Defaults, overridden by the TOML file if one is given.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        let config = match path {
            None => ServiceConfig::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                    path: path.to_owned(),
                    source,
                })?;
                Self::from_toml(&text).map_err(|source| ConfigError::Parse {
                    path: path.to_owned(),
                    source: Box::new(source),
                })?
            }
        };
        config.validate()?;
        Ok(config)
    }

    /// Parses TOML text (missing keys keep their defaults).
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// Where the run-time state lives.
    pub fn store_spec(&self) -> Result<StoreSpec, ConfigError> {
        let Some(StoreSetting(text)) = &self.store else {
            return Ok(StoreSpec::Dir(self.models_dir.clone()));
        };
        if text.starts_with("postgres://") || text.starts_with("postgresql://") {
            return Ok(StoreSpec::Postgres(text.clone()));
        }
        match text.strip_prefix("dir:") {
            Some(path) if !path.is_empty() => Ok(StoreSpec::Dir(PathBuf::from(path))),
            _ => Err(ConfigError::Invalid(format!(
                "store must be \"dir:<path>\" or \"postgres://user@host:port/db\", got {:?}",
                redact_url(text)
            ))),
        }
    }

    /// Who this replica is to the other replicas of a fleet (see `replica_id`).
    pub fn replica(&self) -> crate::store::Replica {
        let host = hostname();
        let port = self.grpc_addr.port();
        let id = self
            .replica_id
            .clone()
            .unwrap_or_else(|| format!("{host}:{port}"));
        let address = self.advertise_addr.clone().unwrap_or_else(|| {
            if self.grpc_addr.ip().is_unspecified() {
                format!("{host}:{port}")
            } else {
                self.grpc_addr.to_string()
            }
        });
        crate::store::Replica { id, address }
    }

    /// Rejects limits that would make the server useless or unsafe.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.store_spec()?;
        for (what, value) in [
            ("replica_id", &self.replica_id),
            ("advertise_addr", &self.advertise_addr),
        ] {
            // Both travel in response metadata: visible ASCII, bounded.
            if let Some(v) = value {
                if v.is_empty() || v.len() > 128 || !v.bytes().all(|b| b.is_ascii_graphic()) {
                    return Err(ConfigError::Invalid(format!(
                        "{what} must be 1 to 128 visible ASCII characters, got {v:?}"
                    )));
                }
            }
        }
        let s = &self.sessions;
        let bad = |what: &str| Err(ConfigError::Invalid(what.to_string()));
        if s.max_sessions == 0 || s.max_frames_per_session == 0 || s.max_frame_pixels == 0 {
            return bad("sessions.max_sessions, max_frames_per_session and max_frame_pixels must be positive");
        }
        if !(s.idle_ttl_s.is_finite() && s.idle_ttl_s > 0.0) {
            return bad("sessions.idle_ttl_s must be positive");
        }
        if !(s.sweep_interval_s.is_finite() && s.sweep_interval_s > 0.0) {
            return bad("sessions.sweep_interval_s must be positive");
        }
        if s.max_sessions_per_client == 0 || s.max_blocks_per_frame == 0 {
            return bad(
                "sessions.max_sessions_per_client and max_blocks_per_frame must be positive",
            );
        }
        if !(s.min_voxel_size_m.is_finite() && s.min_voxel_size_m >= 1e-4) {
            return bad("sessions.min_voxel_size_m must be at least 0.0001");
        }
        if !(self.drain_deadline_s.is_finite() && self.drain_deadline_s >= 0.0) {
            return bad("drain_deadline_s must be a non-negative number of seconds");
        }
        if self.max_http_body_bytes == 0 || self.max_grpc_message_bytes == 0 {
            return bad("max_http_body_bytes and max_grpc_message_bytes must be positive");
        }
        if self.admin_token.as_deref().is_some_and(|t| t.len() < 16) {
            return bad("admin_token must be at least 16 characters");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_overrides_only_what_it_names() {
        let config = ServiceConfig::from_toml(
            "grpc_addr = \"127.0.0.1:9000\"\n[sessions]\nmax_sessions = 3\n",
        )
        .unwrap();
        assert_eq!(config.grpc_addr.port(), 9000);
        assert_eq!(config.sessions.max_sessions, 3);
        assert_eq!(config.sessions.max_frames_per_session, 32);
        assert_eq!(config.http_addr.port(), 8080);
        assert!(ServiceConfig::from_toml("no_such_key = 1").is_err());
    }

    #[test]
    fn client_keys_and_artefact_policies_parse() {
        let config = ServiceConfig::from_toml(
            "plan_artefacts = \"capability\"\n[sessions]\nclient_key = { metadata = \"x-robot-id\" }\n",
        )
        .unwrap();
        assert_eq!(config.plan_artefacts, ArtefactPolicy::Capability);
        assert_eq!(
            config.sessions.client_key,
            ClientKeySource::Metadata("x-robot-id".into())
        );
        let config = ServiceConfig::from_toml(
            "[sessions]\nclient_key = { forwarded = \"x-forwarded-for\" }\ntrusted_proxies = [\"10.0.0.1\"]\n",
        )
        .unwrap();
        assert_eq!(config.sessions.trusted_proxies.len(), 1);
        let defaults = ServiceConfig::default();
        assert_eq!(defaults.plan_artefacts, ArtefactPolicy::Token);
        assert_eq!(defaults.sessions.client_key, ClientKeySource::Peer);
        assert_eq!(defaults.drain_deadline_s, 20.0);
    }

    #[test]
    fn replicas_default_to_host_and_port_and_reject_bad_ids() {
        let config = ServiceConfig::from_toml("grpc_addr = \"127.0.0.1:50052\"\n").unwrap();
        let replica = config.replica();
        assert!(replica.id.ends_with(":50052"), "{replica:?}");
        assert_eq!(replica.address, "127.0.0.1:50052");
        let defaults = ServiceConfig::default().replica();
        assert!(!defaults.address.starts_with("0.0.0.0"), "{defaults:?}");
        let named = ServiceConfig::from_toml(
            "replica_id = \"cell-7\"\nadvertise_addr = \"kg-1.keygrasp:50051\"\n",
        )
        .unwrap();
        assert_eq!(named.replica().id, "cell-7");
        assert_eq!(named.replica().address, "kg-1.keygrasp:50051");
        for bad in ["", "a b", "caf\u{e9}"] {
            let config = ServiceConfig {
                replica_id: Some(bad.into()),
                ..ServiceConfig::default()
            };
            assert!(config.validate().is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn store_settings_parse_and_hide_passwords() {
        let config = ServiceConfig::default();
        assert_eq!(
            config.store_spec().unwrap(),
            StoreSpec::Dir("models".into())
        );
        let config =
            ServiceConfig::from_toml("store = \"postgres://kg:s3cret@db:5432/keygrasp\"\n")
                .unwrap();
        assert!(matches!(
            config.store_spec().unwrap(),
            StoreSpec::Postgres(_)
        ));
        let shown = format!("{config:?}");
        assert!(!shown.contains("s3cret"), "{shown}");
        assert!(
            shown.contains("postgres://kg:***@db:5432/keygrasp"),
            "{shown}"
        );
        let config = ServiceConfig::from_toml("store = \"dir:/srv/models\"\n").unwrap();
        assert_eq!(
            config.store_spec().unwrap(),
            StoreSpec::Dir("/srv/models".into())
        );
        let config = ServiceConfig::from_toml("store = \"mysql://x\"\n").unwrap();
        assert!(config.validate().is_err());
    }

    #[test]
    fn rejects_short_tokens_and_zero_limits() {
        let mut config = ServiceConfig {
            admin_token: Some("short".into()),
            ..ServiceConfig::default()
        };
        assert!(config.validate().is_err());
        config.admin_token = Some("a-long-enough-admin-token".into());
        assert!(config.validate().is_ok());
        config.sessions.max_sessions = 0;
        assert!(config.validate().is_err());
    }
}
