//! The README's Python client example against the real server binary: run as documented it
//! reports nothing (twice over); with `--report held,task_met` it reports exactly one outcome,
//! and that outcome is not synthetic.
//!
//! The test makes its own Python environment with `examples/python/setup.sh` (a venv with
//! grpcio, numpy and Pillow from PyPI, and stubs generated from the current proto). Where
//! that cannot be done (no python3, no package index) it says so loudly and skips.

mod spawned;

use spawned::{shipped_models, sum_of, Spawned};
use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The venv's python, after running setup.sh; `None` (with the reason printed) if it fails.
fn python_env() -> Option<PathBuf> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("kg-py-venv");
    let setup = Command::new("bash")
        .arg(Path::new(ROOT).join("examples/python/setup.sh"))
        .env("KEYGRASP_PY_VENV", &venv)
        .output();
    match setup {
        Ok(out) if out.status.success() => Some(venv.join("bin/python")),
        Ok(out) => {
            eprintln!(
                "\n*** SKIPPED tests/python_client.rs: examples/python/setup.sh failed ({}):\n{}{}\n",
                out.status,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            None
        }
        Err(e) => {
            eprintln!("\n*** SKIPPED tests/python_client.rs: cannot run bash setup.sh: {e}\n");
            None
        }
    }
}

fn run_client(python: &Path, server: &Spawned, capture: &Path, extra: &[&str]) -> String {
    let out = Command::new(python)
        .arg(Path::new(ROOT).join("examples/python/client.py"))
        .arg("--server")
        .arg(server.grpc_addr.to_string())
        .arg("--capture")
        .arg(capture)
        .args(extra)
        .output()
        .expect("run client.py");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "client.py {extra:?} failed:\n{text}");
    text
}

async fn metrics(server: &Spawned) -> String {
    reqwest::get(server.url("/metrics"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_readme_example_reports_nothing_unless_told_what_happened() {
    let Some(python) = python_env() else { return };
    let work = tempfile::tempdir().unwrap();
    let capture = work.path().join("cup1");
    // As the README renders it.
    let render = Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args([
            "render-scene",
            "--class",
            "cup",
            "--instance",
            "1",
            "--seed",
            "7",
        ])
        .arg("--out")
        .arg(&capture)
        .output()
        .unwrap();
    assert!(render.status.success(), "{render:?}");
    let server = Spawned::start(&shipped_models(), &work.path().join("server.log"));

    for _ in 0..2 {
        let text = run_client(&python, &server, &capture, &["--task", "pour"]);
        assert!(text.contains("no outcome reported"), "{text}");
    }
    let after_two = metrics(&server).await;
    assert_eq!(sum_of(&after_two, "keygrasp_outcomes_total", &[]), 0.0);
    assert_eq!(
        sum_of(&after_two, "keygrasp_plans_total", &[]),
        2.0,
        "the two runs did not both plan"
    );

    let text = run_client(
        &python,
        &server,
        &capture,
        &["--task", "handover", "--report", "held,task_met"],
    );
    assert!(text.contains("held=True task_met=True"), "{text}");
    let after = metrics(&server).await;
    assert_eq!(sum_of(&after, "keygrasp_outcomes_total", &[]), 1.0);
    assert_eq!(
        sum_of(
            &after,
            "keygrasp_outcomes_total",
            &[
                ("synthetic", "false"),
                ("held", "true"),
                ("task_met", "true")
            ]
        ),
        1.0,
        "{after}"
    );

    // A contradictory report is refused by the client itself, before any RPC.
    let bad = Command::new(&python)
        .arg(Path::new(ROOT).join("examples/python/client.py"))
        .args([
            "--capture",
            "x",
            "--task",
            "pour",
            "--report",
            "dropped,task_met",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("dropped"));
    server.kill9();
}
