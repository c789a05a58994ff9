//! Subcommands. Each file holds one command's flags (`Args`) and its `run`.

mod demo;
mod eval;
mod make_defaults;
mod plan;
mod plan_calibration;
mod reconstruct;
mod render_scene;
mod score;
mod serve;
mod store;
mod train;

use clap::{Parser, Subcommand};

/// keygrasp: task-specific grasps for a Franka Panda from RGB-D frames and keypoints.
#[derive(Debug, Parser)]
#[command(name = "keygrasp", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the gRPC + HTTP service.
    Serve(serve::Args),
    /// Start the service on loopback, stream a synthetic capture through a real client and plan.
    Demo(demo::Args),
    /// Write a synthetic capture (depth, masks, keypoints, ground truth) of a procedural object.
    RenderScene(render_scene::Args),
    /// Fuse a capture into a pSDF and extract the surface.
    Reconstruct(reconstruct::Args),
    /// Fuse, triangulate keypoints and score the surface with a task model (heatmap).
    Score(score::Args),
    /// Copy classes, exemplars and models between a models/ directory and a database.
    Store(store::Args),
    /// Refit task models from the stored exemplars.
    Train(train::Args),
    /// Regenerate the shipped exemplars and task models from procedural training instances.
    MakeDefaults(make_defaults::Args),
    /// Run the whole pipeline offline on a capture and print ranked grasps.
    Plan(plan::Args),
    /// Reproduce the paper's experiment (Table I, Fig. 5) in simulation.
    Eval(eval::Args),
}

/// Runs the chosen subcommand.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Serve(args) => serve::run(args),
        Command::Demo(args) => demo::run(args),
        Command::RenderScene(args) => render_scene::run(args),
        Command::Reconstruct(args) => reconstruct::run(args),
        Command::Score(args) => score::run(args),
        Command::Store(args) => store::run(args),
        Command::Train(args) => train::run(args),
        Command::MakeDefaults(args) => make_defaults::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Eval(args) => eval::run(args),
    }
}
