//! A throwaway PostgreSQL cluster for the tests: `initdb` into a temporary directory owned
//! by the `postgres` user (initdb refuses root, and the tests run as root here, so the
//! server binaries run through `runuser -u postgres --`), started with `pg_ctl` on a free
//! loopback port with password (SCRAM) authentication, and stopped when the guard drops,
//! also when a test panics. One cluster per test binary; tests make a database each.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The superuser the cluster is made with, and its password.
pub const USER: &str = "keygrasp";
/// The password (tests pass it in the URL or the environment, as an operator would).
pub const PASSWORD: &str = "fixture-password-7d41";

/// A running cluster; stopped on drop.
pub struct PgCluster {
    bin: PathBuf,
    data: PathBuf,
    log: PathBuf,
    socket_dir: PathBuf,
    /// The loopback port it listens on.
    pub port: u16,
    as_postgres: bool,
    _dir: tempfile::TempDir,
}

/// The directory holding `initdb`, `pg_ctl` and `psql`, or a message saying how to get them.
pub fn find_bin() -> Result<PathBuf, String> {
    let mut found: Vec<PathBuf> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path().join("bin")))
        .filter(|bin| bin.join("initdb").is_file() && bin.join("pg_ctl").is_file())
        .collect();
    // The newest major version (directory names are numbers).
    found.sort_by_key(|p| {
        p.parent()
            .and_then(|v| v.file_name())
            .and_then(|v| v.to_str())
            .and_then(|v| v.parse::<u32>().ok())
            .unwrap_or(0)
    });
    if let Some(bin) = found.pop() {
        return Ok(bin);
    }
    if let Ok(path) = std::env::var("PATH") {
        for dir in std::env::split_paths(&path) {
            if dir.join("initdb").is_file() && dir.join("pg_ctl").is_file() {
                return Ok(std::fs::canonicalize(dir.join("initdb"))
                    .ok()
                    .and_then(|p| p.parent().map(Path::to_path_buf))
                    .unwrap_or(dir));
            }
        }
    }
    Err(
        "these tests need a PostgreSQL server (initdb, pg_ctl): none found under \
         /usr/lib/postgresql/*/bin or on PATH. Install it with \
         `apt-get update && apt-get install -y postgresql` (Debian/Ubuntu); .ci/run does this \
         when it is missing"
            .into(),
    )
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    listener.local_addr().expect("local addr").port()
}

fn check(what: &str, output: std::io::Result<Output>) -> Output {
    let output = output.unwrap_or_else(|e| panic!("{what}: cannot run: {e}"));
    assert!(
        output.status.success(),
        "{what} failed ({}):\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

impl PgCluster {
    /// Makes and starts a cluster; panics (failing the test) with how to install PostgreSQL
    /// when it is not there.
    pub fn start() -> PgCluster {
        let bin = find_bin().unwrap_or_else(|why| panic!("{why}"));
        let dir = tempfile::Builder::new()
            .prefix("keygrasp-pg-")
            .tempdir()
            .expect("temporary directory");
        let as_postgres = is_root();
        let data = dir.path().join("data");
        let pwfile = dir.path().join("pwfile");
        std::fs::write(&pwfile, PASSWORD).expect("password file");
        if as_postgres {
            check(
                "chown the cluster directory to postgres",
                Command::new("chown")
                    .args(["-R", "postgres:postgres"])
                    .arg(dir.path())
                    .output(),
            );
        }
        let mut cluster = PgCluster {
            bin,
            log: dir.path().join("server.log"),
            socket_dir: dir.path().to_path_buf(),
            data,
            port: 0,
            as_postgres,
            _dir: dir,
        };
        let initdb = cluster.bin.join("initdb");
        check(
            "initdb",
            cluster
                .command(&initdb)
                .arg("-D")
                .arg(&cluster.data)
                .args([
                    "-U",
                    USER,
                    "-A",
                    "scram-sha-256",
                    "-E",
                    "UTF8",
                    "--locale=C",
                ])
                .arg(format!("--pwfile={}", pwfile.display()))
                .arg("--no-sync")
                .output(),
        );
        // A port taken between probing and binding is retried on another.
        let mut last = String::new();
        for _ in 0..5 {
            cluster.port = free_port();
            match cluster.pg_ctl_start() {
                Ok(()) => return cluster,
                Err(why) => last = why,
            }
        }
        panic!("pg_ctl start failed five times; last:\n{last}");
    }

    fn command(&self, program: &Path) -> Command {
        if self.as_postgres {
            let mut c = Command::new("runuser");
            c.args(["-u", "postgres", "--"]).arg(program);
            c
        } else {
            Command::new(program)
        }
    }

    fn pg_ctl_start(&self) -> Result<(), String> {
        let options = format!(
            "-c listen_addresses=127.0.0.1 -p {} -k {} -c fsync=off -c max_connections=60",
            self.port,
            self.socket_dir.display()
        );
        let output = self
            .command(&self.bin.join("pg_ctl"))
            .arg("-D")
            .arg(&self.data)
            .arg("-l")
            .arg(&self.log)
            .args(["-w", "-t", "60", "-o", &options, "start"])
            .output()
            .map_err(|e| e.to_string())?;
        if output.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{}\n{}\nserver log:\n{}",
                String::from_utf8_lossy(&output.stdout),
                String::from_utf8_lossy(&output.stderr),
                std::fs::read_to_string(&self.log).unwrap_or_default()
            ))
        }
    }

    /// Stops the server (fast: connections are closed), keeping the data.
    pub fn stop(&self) {
        check(
            "pg_ctl stop",
            self.command(&self.bin.join("pg_ctl"))
                .arg("-D")
                .arg(&self.data)
                .args(["-w", "-m", "fast", "stop"])
                .output(),
        );
    }

    /// Starts it again on the same port and data.
    pub fn restart(&self) {
        if let Err(why) = self.pg_ctl_start() {
            panic!("pg_ctl start (restart) failed:\n{why}");
        }
    }

    /// `postgres://keygrasp:<password>@127.0.0.1:<port>/<db>`.
    pub fn url(&self, db: &str) -> String {
        format!("postgres://{USER}:{PASSWORD}@127.0.0.1:{}/{db}", self.port)
    }

    /// The URL without the password (given apart, as an operator would).
    pub fn url_without_password(&self, db: &str) -> String {
        format!("postgres://{USER}@127.0.0.1:{}/{db}", self.port)
    }

    /// Runs one SQL statement with `psql` on database `db`; returns its unaligned output.
    pub fn psql(&self, db: &str, sql: &str) -> String {
        let output = check(
            &format!("psql {sql:?}"),
            Command::new(self.bin.join("psql"))
                .env("PGPASSWORD", PASSWORD)
                .args([
                    "-X",
                    "-q",
                    "-A",
                    "-t",
                    "-v",
                    "ON_ERROR_STOP=1",
                    "-h",
                    "127.0.0.1",
                ])
                .args([
                    "-p",
                    &self.port.to_string(),
                    "-U",
                    USER,
                    "-d",
                    db,
                    "-c",
                    sql,
                ])
                .output(),
        );
        String::from_utf8_lossy(&output.stdout).trim().to_string()
    }

    /// Creates an empty database and returns its URL.
    pub fn create_database(&self, name: &str) -> String {
        self.psql("postgres", &format!("CREATE DATABASE {name}"));
        self.url(name)
    }
}

impl Drop for PgCluster {
    fn drop(&mut self) {
        // Immediate: nothing to keep, and a test that failed may hold connections open.
        let _ = self
            .command(&self.bin.join("pg_ctl"))
            .arg("-D")
            .arg(&self.data)
            .args(["-w", "-m", "immediate", "stop"])
            .output();
    }
}
