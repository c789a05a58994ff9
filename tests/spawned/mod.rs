//! Shared by the tests that need the real `keygrasp serve` process (the metrics recorder is
//! global to a process, and kill -9 needs a process): spawn it on loopback port 0, learn
//! the bound addresses from its JSON log, and kill it on drop.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// An admin token long enough for the config validation.
pub const ADMIN_TOKEN: &str = "spawned-admin-token-0123456789";

/// The shipped model store.
pub fn shipped_models() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/models"))
}

/// Copies a directory tree (a private model store for a test that writes to it).
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// A running `keygrasp serve` child process.
pub struct Spawned {
    child: Child,
    /// Where gRPC listens.
    pub grpc_addr: SocketAddr,
    /// Where HTTP listens.
    pub http_addr: SocketAddr,
    /// The process's log (stdout and stderr), kept for failure messages.
    pub log_path: PathBuf,
}

impl Spawned {
    /// Starts the server binary on `models_dir` with loopback port-0 listeners and waits
    /// (at most 60 s) for its "keygrasp serving" log line.
    pub fn start(models_dir: &Path, log_path: &Path) -> Spawned {
        // A fresh outcome store beside the log: outcomes must not leak between tests.
        Self::start_with_outcomes(models_dir, &log_path.with_extension("outcomes"), log_path)
    }

    /// [`Spawned::start`] with the durable outcome store in `outcomes_dir` (a restart on
    /// the same directory finds the outcomes of the previous process).
    pub fn start_with_outcomes(models_dir: &Path, outcomes_dir: &Path, log_path: &Path) -> Spawned {
        Self::start_with_env(models_dir, outcomes_dir, log_path, &[])
    }

    /// [`Spawned::start_with_outcomes`] with more environment variables (`KEYGRASP_STORE`).
    pub fn start_with_env(
        models_dir: &Path,
        outcomes_dir: &Path,
        log_path: &Path,
        env: &[(&str, &str)],
    ) -> Spawned {
        let mut child = Command::new(env!("CARGO_BIN_EXE_keygrasp"))
            .arg("serve")
            .envs(env.iter().copied())
            .env_remove("KEYGRASP_CONFIG")
            .env("KEYGRASP_GRPC_ADDR", "127.0.0.1:0")
            .env("KEYGRASP_HTTP_ADDR", "127.0.0.1:0")
            .env("KEYGRASP_MODELS_DIR", models_dir)
            .env("KEYGRASP_OUTCOMES_DIR", outcomes_dir)
            .env("KEYGRASP_LOG_FORMAT", "json")
            .env("KEYGRASP_ADMIN_TOKEN", ADMIN_TOKEN)
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn keygrasp serve");
        let stdout = child.stdout.take().expect("stdout");
        let stderr = child.stderr.take().expect("stderr");
        let (tx, rx) = mpsc::channel::<(SocketAddr, SocketAddr)>();
        let log = std::fs::File::create(log_path).expect("log file");
        let mut log_err = log.try_clone().expect("log file");
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = writeln!(log_err, "{line}");
            }
        });
        std::thread::spawn(move || {
            let mut log = log;
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = writeln!(log, "{line}");
                if let Some(addrs) = serving_addrs(&line) {
                    let _ = tx.send(addrs);
                }
            }
        });
        let (grpc_addr, http_addr) = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(addrs) => addrs,
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "keygrasp serve did not report its addresses; log:\n{}",
                    std::fs::read_to_string(log_path).unwrap_or_default()
                );
            }
        };
        Spawned {
            child,
            grpc_addr,
            http_addr,
            log_path: log_path.to_path_buf(),
        }
    }

    /// `http://127.0.0.1:port` + path.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.http_addr, path)
    }

    /// The gRPC endpoint as a URI.
    pub fn grpc_uri(&self) -> String {
        format!("http://{}", self.grpc_addr)
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGKILL (kill -9) and reap.
    pub fn kill9(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// The log so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }
}

impl Drop for Spawned {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serving_addrs(line: &str) -> Option<(SocketAddr, SocketAddr)> {
    let value: serde_json::Value = serde_json::from_str(line).ok()?;
    let field = |name: &str| {
        value
            .get(name)
            .or_else(|| value.get("fields").and_then(|f| f.get(name)))
            .and_then(|v| v.as_str())
            .and_then(|s| s.parse::<SocketAddr>().ok())
    };
    let message = value
        .get("message")
        .or_else(|| value.get("fields").and_then(|f| f.get("message")))
        .and_then(|v| v.as_str())?;
    if message != "keygrasp serving" {
        return None;
    }
    Some((field("grpc_addr")?, field("http_addr")?))
}

/// One Prometheus sample: series name, labels, value.
pub type Sample = (String, Vec<(String, String)>, f64);

/// Parses Prometheus text: every sample as (series name, labels, value).
pub fn samples(text: &str) -> Vec<Sample> {
    let mut out = Vec::new();
    for line in text.lines() {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((series, value)) = line.rsplit_once(' ') else {
            continue;
        };
        let value = match value {
            "+Inf" => f64::INFINITY,
            "-Inf" => f64::NEG_INFINITY,
            v => v.parse().unwrap_or(f64::NAN),
        };
        let (name, labels) = match series.split_once('{') {
            Some((name, rest)) => (name, rest.trim_end_matches('}')),
            None => (series, ""),
        };
        let labels = labels
            .split(',')
            .filter(|kv| !kv.is_empty())
            .filter_map(|kv| kv.split_once('='))
            .map(|(k, v)| (k.to_string(), v.trim_matches('"').to_string()))
            .collect();
        out.push((name.to_string(), labels, value));
    }
    out
}

/// Sum of the samples of `name` whose labels include every `(key, value)` of `with`.
pub fn sum_of(text: &str, name: &str, with: &[(&str, &str)]) -> f64 {
    samples(text)
        .into_iter()
        .filter(|(n, labels, _)| {
            n == name
                && with
                    .iter()
                    .all(|(k, v)| labels.iter().any(|(lk, lv)| lk == k && lv == v))
        })
        .map(|(_, _, v)| v)
        .sum()
}
