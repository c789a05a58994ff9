//! `keygrasp serve`: runs the gRPC + HTTP service until SIGTERM or ctrl-c, then finishes the
//! requests in flight and exits. Settings: defaults < `--config` TOML < `KEYGRASP_*`
//! environment variables < flags.

use keygrasp::service::{self, LogFormat, ServiceConfig};
use std::net::SocketAddr;
use std::path::PathBuf;

/// Flags (each also readable from the environment variable named in its help).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// TOML configuration file (see config/keygrasp.toml).
    #[arg(long, env = "KEYGRASP_CONFIG")]
    pub config: Option<PathBuf>,
    /// gRPC listen address [default 0.0.0.0:50051].
    #[arg(long, env = "KEYGRASP_GRPC_ADDR")]
    pub grpc_addr: Option<SocketAddr>,
    /// HTTP listen address [default 0.0.0.0:8080].
    #[arg(long, env = "KEYGRASP_HTTP_ADDR")]
    pub http_addr: Option<SocketAddr>,
    /// Model store directory [default models].
    #[arg(long, env = "KEYGRASP_MODELS_DIR")]
    pub models: Option<PathBuf>,
    /// Run-time state store: `dir:<path>` or `postgres://user@host:port/db` [default
    /// `dir:` + the models directory]. The database password comes from
    /// KEYGRASP_DB_PASSWORD or the file KEYGRASP_DB_PASSWORD_FILE names, not from here.
    #[arg(long, env = "KEYGRASP_STORE", hide_env_values = true)]
    pub store: Option<String>,
    /// This replica's id in a fleet [default `<hostname>:<gRPC port>`].
    #[arg(long, env = "KEYGRASP_REPLICA_ID")]
    pub replica_id: Option<String>,
    /// Address other replicas name to clients for this replica's sessions [default the
    /// gRPC listen address, hostname for an unspecified IP].
    #[arg(long, env = "KEYGRASP_ADVERTISE_ADDR")]
    pub advertise_addr: Option<String>,
    /// Durable outcome store directory [default outcomes].
    #[arg(long, env = "KEYGRASP_OUTCOMES_DIR")]
    pub outcomes: Option<PathBuf>,
    /// Admin bearer token (prefer the environment variable: flags show in `ps`).
    #[arg(long, env = "KEYGRASP_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Log format.
    #[arg(long, env = "KEYGRASP_LOG_FORMAT", value_enum)]
    pub log_format: Option<LogFormat>,
    /// Maximum open sessions.
    #[arg(long, env = "KEYGRASP_MAX_SESSIONS")]
    pub max_sessions: Option<usize>,
    /// Idle session time-to-live, seconds.
    #[arg(long, env = "KEYGRASP_SESSION_TTL_S")]
    pub session_ttl_s: Option<f64>,
}

impl Args {
    /// The configuration these flags describe.
    pub fn to_config(&self) -> anyhow::Result<ServiceConfig> {
        let mut config = ServiceConfig::load(self.config.as_deref())?;
        if let Some(addr) = self.grpc_addr {
            config.grpc_addr = addr;
        }
        if let Some(addr) = self.http_addr {
            config.http_addr = addr;
        }
        if let Some(models) = &self.models {
            config.models_dir = models.clone();
        }
        if let Some(store) = &self.store {
            config.store = Some(service::config::StoreSetting(store.clone()));
        }
        if let Some(id) = &self.replica_id {
            config.replica_id = Some(id.clone());
        }
        if let Some(addr) = &self.advertise_addr {
            config.advertise_addr = Some(addr.clone());
        }
        if let Some(outcomes) = &self.outcomes {
            config.outcomes_dir = outcomes.clone();
        }
        if let Some(token) = &self.admin_token {
            config.admin_token = Some(token.clone());
        }
        if let Some(format) = self.log_format {
            config.log_format = format;
        }
        if let Some(n) = self.max_sessions {
            config.sessions.max_sessions = n;
        }
        if let Some(ttl) = self.session_ttl_s {
            config.sessions.idle_ttl_s = ttl;
        }
        config.validate()?;
        Ok(config)
    }
}

/// Installs the log subscriber (`RUST_LOG` filters, default `info`).
pub fn init_logging(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    // A second init (the demo after a serve in one process) is harmless: keep the first.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
}

/// Resolves on ctrl-c or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(err) = tokio::signal::ctrl_c().await {
            tracing::error!(%err, "cannot listen for ctrl-c");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(err) => {
                tracing::error!(%err, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => tracing::info!("ctrl-c: shutting down"),
        _ = term => tracing::info!("SIGTERM: shutting down"),
    }
}

/// Runs the server.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.to_config()?;
    init_logging(config.log_format);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let grpc = tokio::net::TcpListener::bind(config.grpc_addr)
            .await
            .map_err(|e| anyhow::anyhow!("cannot bind gRPC on {}: {e}", config.grpc_addr))?;
        let http = tokio::net::TcpListener::bind(config.http_addr)
            .await
            .map_err(|e| anyhow::anyhow!("cannot bind HTTP on {}: {e}", config.http_addr))?;
        service::run(grpc, http, config, shutdown_signal()).await?;
        Ok(())
    })
}
