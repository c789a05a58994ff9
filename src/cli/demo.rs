//! `keygrasp demo`: the service end to end in one command. Starts the server in-process on
//! loopback, renders a synthetic capture of an unseen instance (sim), streams it through a
//! real tonic client, plans every task of the class (and the baseline), prints a ranked
//! table, and writes each plan's heatmap PNG and scored surface PLY (the same artefacts the
//! dashboard serves, taken from the in-process server).

use keygrasp::service::convert::frame_to_pb;
use keygrasp::service::proto::v1 as pb;
use keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient;
use keygrasp::service::{App, ServiceConfig};
use std::path::PathBuf;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Object class.
    #[arg(long, default_value = "cup")]
    pub class: String,
    /// Procedural instance (1–3 were never used for training).
    #[arg(long, default_value_t = 1)]
    pub instance: u32,
    /// Seed of the render noise and the planner.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Object yaw about the world z axis, degrees.
    #[arg(long, default_value_t = 30.0)]
    pub yaw_deg: f64,
    /// Render width in pixels (the D415 view scaled; 1280 = full resolution).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Model store.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Output directory for the PNGs and PLYs.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
}

/// Runs the demo.
pub fn run(args: Args) -> anyhow::Result<()> {
    super::serve::init_logging(keygrasp::service::LogFormat::Text);
    if !(160..=1280).contains(&args.width) {
        anyhow::bail!("--width must be within 160..=1280, got {}", args.width);
    }
    std::fs::create_dir_all(&args.out)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(demo(args))
}

fn render_config(width: u32) -> keygrasp::sim::RenderConfig {
    keygrasp::sim::RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_at_width(width),
        ..keygrasp::sim::RenderConfig::default()
    }
}

async fn demo(args: Args) -> anyhow::Result<()> {
    let config = ServiceConfig {
        models_dir: args.models.clone(),
        ..ServiceConfig::default()
    };
    let grpc = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let http = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let (grpc_addr, http_addr) = (grpc.local_addr()?, http.local_addr()?);
    let app = App::new(config)?;
    if !app.is_ready() {
        app.models()?;
    }
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(keygrasp::service::run_app(grpc, http, app.clone(), async {
        let _ = stop_rx.await;
    }));
    println!("keygrasp serving gRPC on {grpc_addr}, HTTP on http://{http_addr}/");

    let spec = keygrasp::sim::SceneSpec {
        class: args.class.clone(),
        instance: args.instance,
        seed: args.seed,
        yaw_rad: args.yaw_deg.to_radians(),
        scale: 1.0,
    };
    let render = render_config(args.width);
    let scene =
        tokio::task::spawn_blocking(move || keygrasp::sim::render_scene(&spec, &render)).await??;
    let frames: Vec<pb::Frame> = scene
        .capture
        .frames
        .iter()
        .map(|f| frame_to_pb(f, &Default::default(), true))
        .collect();
    println!(
        "rendered {} / instance {}: {} frames at {}×{}",
        args.class,
        args.instance,
        frames.len(),
        render.intrinsics.width,
        render.intrinsics.height
    );

    let result = client_flow(&args, &app, grpc_addr, http_addr, frames).await;
    let _ = stop_tx.send(());
    server.await??;
    result
}

async fn client_flow(
    args: &Args,
    app: &App,
    grpc_addr: std::net::SocketAddr,
    http_addr: std::net::SocketAddr,
    frames: Vec<pb::Frame>,
) -> anyhow::Result<()> {
    let mut client = GraspPlannerClient::connect(format!("http://{grpc_addr}")).await?;
    let models = client
        .list_models(pb::ListModelsRequest {})
        .await?
        .into_inner()
        .models;
    let tasks: Vec<pb::ModelInfo> = models
        .into_iter()
        .filter(|m| m.object_class == args.class)
        .collect();
    if tasks.is_empty() {
        anyhow::bail!("the server has no task model for class {:?}", args.class);
    }
    let session = client
        .open_session(pb::OpenSessionRequest {
            object_class: args.class.clone(),
            ..Default::default()
        })
        .await?
        .into_inner();
    let id = session.session_id;
    let messages: Vec<_> = frames
        .into_iter()
        .map(|frame| pb::StreamFramesRequest {
            session_id: id.clone(),
            frame: Some(frame),
        })
        .collect();
    let fused = client
        .stream_frames(tokio_stream::iter(messages))
        .await?
        .into_inner();
    println!(
        "fused {} frames: {} pixels, {} voxel blocks, {:.1} MB",
        fused.frames_total,
        fused.pixels_used,
        fused.block_count,
        fused.memory_bytes as f64 / 1e6
    );

    let mut plans = Vec::new();
    for model in &tasks {
        for mode in [pb::PlanMode::TaskModel, pb::PlanMode::Baseline] {
            let mut request = tonic::Request::new(pb::PlanGraspRequest {
                session_id: id.clone(),
                task: model.task.clone(),
                mode: mode as i32,
                max_grasps: 5,
                weights: None,
                seed: args.seed,
                tasks: Vec::new(),
            });
            request.set_timeout(std::time::Duration::from_secs(60));
            let plan = client.plan_grasp(request).await?.into_inner();
            plans.push((model.task.clone(), mode, plan));
        }
    }

    println!();
    println!(
        "{:<10} {:<9} {:<22} {:>4} {:>6} {:>6} {:>6} {:>6} {:>8}  tcp position (m)",
        "task", "mode", "model", "rank", "total", "P1", "P2", "P3", "width mm"
    );
    for (task, mode, plan) in &plans {
        let mode_name = if *mode == pb::PlanMode::Baseline {
            "baseline"
        } else {
            "task"
        };
        let model = if plan.model_id.is_empty() {
            "-".to_string()
        } else {
            format!("{} v{}", plan.model_id, plan.model_version)
        };
        if plan.grasps.is_empty() {
            println!(
                "{task:<10} {mode_name:<9} {model:<22} no grasp found (dropped: {:?})",
                plan.dropped
            );
        }
        for g in &plan.grasps {
            let s = g.score.unwrap_or_default();
            let t = g
                .world_from_tcp
                .as_ref()
                .and_then(|p| p.translation)
                .unwrap_or_default();
            println!(
                "{task:<10} {mode_name:<9} {model:<22} {:>4} {:6.3} {:6.3} {:6.3} {:6.3} {:8.1}  ({:+.3}, {:+.3}, {:+.3})",
                g.rank, s.total, s.p1, s.p2, s.p3, g.width_m * 1000.0, t.x, t.y, t.z
            );
        }
        let stem = format!("{}-{}-{}", args.class, task, mode_name);
        for (what, bytes) in [
            ("heatmap.png", app.plan_heatmap_png(&plan.plan_id)),
            ("surface.ply", app.plan_surface_ply(&plan.plan_id)),
        ] {
            match bytes {
                Ok(bytes) => {
                    let file = args.out.join(format!("{stem}-{what}"));
                    std::fs::write(&file, bytes)?;
                    println!("    wrote {}", file.display());
                }
                Err(err) => println!("    no {what}: {err}"),
            }
        }
    }

    if let Some((_, _, plan)) = plans.iter().find(|(_, _, p)| !p.grasps.is_empty()) {
        client
            .report_outcome(pb::ReportOutcomeRequest {
                session_id: id.clone(),
                plan_id: plan.plan_id.clone(),
                grasp_rank: 1,
                held: true,
                task_met: true,
                note: "keygrasp demo".into(),
                // Nothing was executed: the demo must never teach a model.
                synthetic: true,
                propose_exemplar: false,
            })
            .await?;
    }
    client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await?;
    println!("\ndashboard was at http://{http_addr}/ (the server stops with the demo)");
    Ok(())
}
