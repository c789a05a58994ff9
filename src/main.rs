//! The `keygrasp` command line: the service, its demo, and every pipeline stage offline.
//! Each subcommand lives in `cli/<name>.rs`, parses its flags and calls one core function.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
