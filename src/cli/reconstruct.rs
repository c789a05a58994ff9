//! `keygrasp reconstruct` (being built: see the open issue).

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Fails loudly until the command is built.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`keygrasp reconstruct` is not built yet")
}
