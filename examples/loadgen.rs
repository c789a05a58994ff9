//! Load benchmark of the service: 1, 4 and 16 concurrent sessions, each doing
//! open → 4 frames → plan → close over loopback gRPC against an in-process server.
//!
//! ```text
//! cargo run --release --example loadgen [-- --sessions 48 --width 320 --task pour]
//! ```
//! Prints full sessions per second, p50/p99 session latency and the process's peak
//! resident memory (VmHWM: server and client share the process, so it bounds the server).

use keygrasp::service::convert::frame_to_pb;
use keygrasp::service::proto::v1 as pb;
use keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient;
use keygrasp::service::{App, ServiceConfig};
use std::sync::Arc;
use std::time::{Duration, Instant};

struct Options {
    sessions_per_level: usize,
    width: u32,
    class: String,
    task: String,
    levels: Vec<usize>,
}

fn parse_args() -> anyhow::Result<Options> {
    let mut options = Options {
        sessions_per_level: 48,
        width: 320,
        class: "cup".into(),
        task: "pour".into(),
        levels: vec![1, 4, 16],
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
            other => anyhow::bail!("unknown flag {other}"),
        }
    }
    Ok(options)
}

/// Peak resident set of this process, kB.
fn vm_hwm_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let rank = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[rank.min(sorted.len() - 1)]
}

async fn one_session(
    client: &mut GraspPlannerClient<tonic::transport::Channel>,
    class: &str,
    task: &str,
    frames: &[pb::Frame],
) -> anyhow::Result<usize> {
    let open = client
        .open_session(pb::OpenSessionRequest {
            object_class: class.into(),
            ..Default::default()
        })
        .await?
        .into_inner();
    let id = open.session_id;
    let stream: Vec<_> = frames
        .iter()
        .map(|f| pb::StreamFramesRequest {
            session_id: id.clone(),
            frame: Some(f.clone()),
        })
        .collect();
    client.stream_frames(tokio_stream::iter(stream)).await?;
    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id.clone(),
            task: task.into(),
            max_grasps: 3,
            ..Default::default()
        })
        .await?
        .into_inner();
    client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await?;
    Ok(plan.grasps.len())
}

fn render_config(width: u32) -> keygrasp::sim::RenderConfig {
    keygrasp::sim::RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_at_width(width),
        ..keygrasp::sim::RenderConfig::default()
    }
}

fn main() -> anyhow::Result<()> {
    let options = parse_args()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(run(options))
}

async fn run(options: Options) -> anyhow::Result<()> {
    let mut config = ServiceConfig {
        models_dir: concat!(env!("CARGO_MANIFEST_DIR"), "/models").into(),
        ..ServiceConfig::default()
    };
    config.sessions.max_sessions = 64;
    let grpc = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let http = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let grpc_addr = grpc.local_addr()?;
    let app = App::new(config)?;
    app.models()?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(keygrasp::service::run_app(grpc, http, app, async {
        let _ = stop_rx.await;
    }));

    let spec = keygrasp::sim::SceneSpec {
        class: options.class.clone(),
        instance: 1,
        seed: 11,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    let render = render_config(options.width);
    let scene = keygrasp::sim::render_scene(&spec, &render)?;
    let frames: Arc<Vec<pb::Frame>> = Arc::new(
        scene
            .capture
            .frames
            .iter()
            .map(|f| frame_to_pb(f, &Default::default(), true))
            .collect(),
    );
    println!(
        "loadgen: {} {} at {}×{}, {} frames per session, {} sessions per level",
        options.class,
        options.task,
        render.intrinsics.width,
        render.intrinsics.height,
        frames.len(),
        options.sessions_per_level
    );
    println!(
        "{:>11} {:>10} {:>10} {:>10} {:>10} {:>12} {:>14}",
        "concurrency", "sessions", "sessions/s", "p50 ms", "p99 ms", "VmHWM MB", "grasps/plan"
    );
    let url = format!("http://{grpc_addr}");
    for &concurrency in &options.levels {
        let per_worker = options.sessions_per_level.div_ceil(concurrency);
        let start = Instant::now();
        let mut workers = Vec::new();
        for _ in 0..concurrency {
            let url = url.clone();
            let frames = frames.clone();
            let (class, task) = (options.class.clone(), options.task.clone());
            workers.push(tokio::spawn(async move {
                // One channel (one HTTP/2 connection) per worker, like one robot.
                let mut client = GraspPlannerClient::connect(url).await?;
                let mut latencies = Vec::with_capacity(per_worker);
                let mut grasps = 0usize;
                for _ in 0..per_worker {
                    let t = Instant::now();
                    grasps += one_session(&mut client, &class, &task, &frames).await?;
                    latencies.push(t.elapsed());
                }
                anyhow::Ok((latencies, grasps))
            }));
        }
        let mut latencies = Vec::new();
        let mut grasps = 0usize;
        for worker in workers {
            let (l, g) = worker.await??;
            latencies.extend(l);
            grasps += g;
        }
        let wall = start.elapsed();
        latencies.sort();
        println!(
            "{:>11} {:>10} {:>10.1} {:>10.1} {:>10.1} {:>12.1} {:>14.1}",
            concurrency,
            latencies.len(),
            latencies.len() as f64 / wall.as_secs_f64(),
            percentile(&latencies, 0.50).as_secs_f64() * 1000.0,
            percentile(&latencies, 0.99).as_secs_f64() * 1000.0,
            vm_hwm_kb().map_or(f64::NAN, |kb| kb as f64 / 1024.0),
            grasps as f64 / latencies.len().max(1) as f64
        );
    }
    let _ = stop_tx.send(());
    server.await??;
    Ok(())
}
