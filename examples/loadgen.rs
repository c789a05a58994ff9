//! Load benchmark of the service: 1, 4 and 16 concurrent sessions, each doing
//! open → 4 frames → plan → close over loopback gRPC against an in-process server.
//!
//! ```text
//! cargo run --release --example loadgen [-- --sessions 48 --width 320 --task pour]
//! ```
//! `--no-artefacts` runs the server with `plan_artefacts = "off"` (no heatmap or surface
//! rendered per plan), to show what the dashboard's pictures cost. `--store URL` runs the
//! server on that store (`postgres://…`, password from `KEYGRASP_DB_PASSWORD`) instead of the
//! shipped `models/` directory, to compare the two.
//! Prints full sessions per second, p50/p99 session latency and the process's peak
//! resident memory (VmHWM: server and client share the process, so it bounds the server).
//! Then, per level, where a session's time goes: the mean client-side time of each RPC and
//! the mean of each planning stage the server reports in `timings_ms`.

#[path = "load_common/mod.rs"]
#[allow(dead_code)] // the core frames are session_cost's
mod load_common;

use keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient;
use keygrasp::service::ServiceConfig;
use load_common::{one_session, percentile_ms, proc_status_mb, SessionTrace};
use std::sync::Arc;
use std::time::Instant;

struct Options {
    sessions_per_level: usize,
    width: u32,
    class: String,
    task: String,
    levels: Vec<usize>,
    artefacts: keygrasp::service::config::ArtefactPolicy,
    store: Option<String>,
}

fn parse_args() -> anyhow::Result<Options> {
    let mut options = Options {
        sessions_per_level: 48,
        width: 320,
        class: "cup".into(),
        task: "pour".into(),
        levels: vec![1, 4, 16],
        artefacts: Default::default(),
        store: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))
        };
        match flag.as_str() {
            "--sessions" => options.sessions_per_level = value()?.parse()?,
            "--width" => options.width = value()?.parse()?,
            "--class" => options.class = value()?,
            "--task" => options.task = value()?,
            "--levels" => {
                options.levels = value()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--store" => options.store = Some(value()?),
            "--no-artefacts" => options.artefacts = keygrasp::service::config::ArtefactPolicy::Off,
            other => anyhow::bail!("unknown flag {other}"),
        }
    }
    Ok(options)
}

fn main() -> anyhow::Result<()> {
    let options = parse_args()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(run(options))
}

async fn run(options: Options) -> anyhow::Result<()> {
    let mut config = ServiceConfig::default();
    config.sessions.max_sessions = 64;
    config.plan_artefacts = options.artefacts;
    config.store = options
        .store
        .clone()
        .map(keygrasp::service::config::StoreSetting);
    let server = load_common::start_server(config).await?;
    let (frames, (width, height)) = load_common::rendered_frames(&options.class, options.width)?;
    let frames = Arc::new(frames);
    println!(
        "loadgen: {} {} at {width}×{height}, {} frames per session, {} sessions per level, store {}",
        options.class,
        options.task,
        frames.len(),
        options.sessions_per_level,
        options.store.as_deref().unwrap_or("dir:models")
    );
    println!(
        "{:>11} {:>10} {:>10} {:>10} {:>10} {:>12} {:>14}",
        "concurrency", "sessions", "sessions/s", "p50 ms", "p99 ms", "VmHWM MB", "grasps/plan"
    );
    let mut breakdowns = Vec::new();
    for &concurrency in &options.levels {
        let per_worker = options.sessions_per_level.div_ceil(concurrency);
        let start = Instant::now();
        let mut workers = Vec::new();
        for _ in 0..concurrency {
            let url = server.url.clone();
            let frames = frames.clone();
            let (class, task) = (options.class.clone(), options.task.clone());
            workers.push(tokio::spawn(async move {
                // One channel (one HTTP/2 connection) per worker, like one robot.
                let mut client = GraspPlannerClient::connect(url).await?;
                let mut latencies = Vec::with_capacity(per_worker);
                let mut total = SessionTrace::default();
                for _ in 0..per_worker {
                    let t = Instant::now();
                    total.add(&one_session(&mut client, &class, &task, &frames, false).await?);
                    latencies.push(t.elapsed());
                }
                anyhow::Ok((latencies, total))
            }));
        }
        let mut latencies = Vec::new();
        let mut total = SessionTrace::default();
        for worker in workers {
            let (l, t) = worker.await??;
            latencies.extend(l);
            total.add(&t);
        }
        let wall = start.elapsed();
        latencies.sort();
        let sessions = latencies.len().max(1) as f64;
        println!(
            "{:>11} {:>10} {:>10.1} {:>10.1} {:>10.1} {:>12.1} {:>14.1}",
            concurrency,
            latencies.len(),
            latencies.len() as f64 / wall.as_secs_f64(),
            percentile_ms(&latencies, 0.50),
            percentile_ms(&latencies, 0.99),
            proc_status_mb("VmHWM"),
            total.grasps as f64 / sessions
        );
        breakdowns.push((concurrency, sessions, total));
    }
    println!("\nwhere a session's time goes (mean ms per session; plan stages as the server reports them)");
    for (concurrency, sessions, total) in &breakdowns {
        let mean = |(k, v): (&str, &f64)| format!("{k} {:.1}", v / sessions);
        let rpcs: Vec<String> = total
            .rpc_ms
            .iter()
            .map(|(k, v)| mean((&k[2..], v)))
            .collect();
        let stages: Vec<String> = total.stage_ms.iter().map(|(k, v)| mean((k, v))).collect();
        println!("  concurrency {concurrency}: RPCs: {}", rpcs.join(", "));
        println!(
            "  concurrency {concurrency}: plan stages: {}",
            stages.join(", ")
        );
    }
    let _ = server.stop.send(());
    server.task.await??;
    Ok(())
}
