//! `keygrasp store import|export`: copies the run-time state (classes, exemplars, models and
//! their versions, and outcomes if asked) between a `models/` directory and a database.
//! Both are idempotent: run again, they find everything in place and change nothing.

use keygrasp::store::{copy_state, ModelStore, PgStore, StateStore};
use std::path::PathBuf;

/// `store` subcommands.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Load a models/ directory into a database (an empty one, or one it was loaded into).
    Import {
        /// The model directory to read.
        #[arg(long)]
        from: PathBuf,
        /// The database: postgres://user@host:port/db (password from KEYGRASP_DB_PASSWORD or
        /// KEYGRASP_DB_PASSWORD_FILE).
        #[arg(long, env = "KEYGRASP_STORE", hide_env_values = true)]
        to: String,
        /// Also copy the outcome records of this outcome directory.
        #[arg(long)]
        outcomes: Option<PathBuf>,
    },
    /// Write a database's state out as a models/ directory (created if missing).
    Export {
        /// The database.
        #[arg(long, env = "KEYGRASP_STORE", hide_env_values = true)]
        from: String,
        /// The model directory to write.
        #[arg(long)]
        to: PathBuf,
        /// Also write the outcomes to this outcome directory.
        #[arg(long)]
        outcomes: Option<PathBuf>,
    },
}

fn directory(
    path: &std::path::Path,
    outcomes: &Option<PathBuf>,
    create: bool,
) -> anyhow::Result<ModelStore> {
    let store = if create {
        ModelStore::create(path)?
    } else {
        ModelStore::open(path)?
    };
    Ok(match outcomes {
        Some(dir) => store.with_outcomes_dir(dir),
        None => store,
    })
}

/// Runs the subcommand and prints what it copied.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (from, to, with_outcomes): (Box<dyn StateStore>, Box<dyn StateStore>, bool) =
        match args.command {
            Command::Import { from, to, outcomes } => (
                Box::new(directory(&from, &outcomes, false)?),
                Box::new(PgStore::open_url(&to)?),
                outcomes.is_some(),
            ),
            Command::Export { from, to, outcomes } => (
                Box::new(PgStore::open_url(&from)?),
                Box::new(directory(&to, &outcomes, true)?),
                outcomes.is_some(),
            ),
        };
    let report = copy_state(&*from, &*to, with_outcomes)?;
    println!(
        "{} -> {}: {} class definitions written, {} models written, {} already up to date, {} outcomes appended",
        from.location(),
        to.location(),
        report.classes,
        report.models,
        report.models_unchanged,
        report.outcomes
    );
    Ok(())
}
