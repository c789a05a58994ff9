//! Fits the EM and Dirichlet-process mixtures of `task_model::gmm` to each dataset of a file
//! and prints fit times and held-out log-likelihoods as JSON, for the side-by-side comparison
//! with scikit-learn in `bench/gmm_vs_sklearn.py` (which passes the same settings it gives
//! scikit-learn).
//!
//! Input: `{"datasets": [{"name": "...", "train": [[...], ...], "test": [[...], ...]}]}`.
//! Each dataset is fitted `--runs` times with seeds `--seed`, `--seed + 1`, …; the time is the
//! median over runs, the log-likelihoods the mean over runs.
//!
//! ```text
//! cargo run --release --example gmm_fit -- data.json --runs 7
//! ```

use anyhow::{bail, Context, Result};
use clap::Parser;
use keygrasp::task_model::gmm::{
    fit_dp_report, fit_em_report, DpConfig, EmConfig, FitReport, GmmError,
};
use serde::Deserialize;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::Instant;

/// Command-line settings (defaults match the benchmark script's).
#[derive(Parser, Debug)]
struct Args {
    /// Dataset file.
    data: PathBuf,
    /// Fits per dataset and method (seeds seed, seed + 1, …).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// EM components.
    #[arg(long, default_value_t = 3)]
    em_components: usize,
    /// EM restarts.
    #[arg(long, default_value_t = 1)]
    em_n_init: usize,
    /// EM iteration cap.
    #[arg(long, default_value_t = 100)]
    em_max_iter: usize,
    /// DP truncation level.
    #[arg(long, default_value_t = 10)]
    dp_components: usize,
    /// DP iteration cap.
    #[arg(long, default_value_t = 500)]
    dp_max_iter: usize,
    /// Convergence tolerance of both fits.
    #[arg(long, default_value_t = 1e-3)]
    tol: f64,
    /// Covariance regularisation of both fits.
    #[arg(long, default_value_t = 1e-6)]
    reg_covar: f64,
    /// DP components below this weight are pruned.
    #[arg(long, default_value_t = 0.01)]
    prune_weight: f64,
}

/// One dataset of the input file.
#[derive(Deserialize)]
struct Dataset {
    name: String,
    train: Vec<Vec<f64>>,
    test: Vec<Vec<f64>>,
}

/// The input file.
#[derive(Deserialize)]
struct DatasetFile {
    datasets: Vec<Dataset>,
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let m = values.len() / 2;
    if values.len() % 2 == 1 {
        values[m]
    } else {
        0.5 * (values[m - 1] + values[m])
    }
}

/// Fits `runs` times with successive seeds and summarises times and likelihoods.
fn summarise(
    set: &Dataset,
    runs: usize,
    fit: impl Fn(&[Vec<f64>], u64) -> Result<FitReport, GmmError>,
    seed: u64,
) -> Result<Value> {
    let mut times_ms = Vec::with_capacity(runs);
    let (mut train_ll, mut test_ll, mut components, mut iterations) = (0.0, 0.0, 0.0, 0.0);
    let mut converged = 0;
    for r in 0..runs {
        let start = Instant::now();
        let report =
            fit(&set.train, seed + r as u64).with_context(|| format!("fitting {}", set.name))?;
        times_ms.push(start.elapsed().as_secs_f64() * 1e3);
        train_ll += report.gmm.mean_log_likelihood(&set.train) / runs as f64;
        test_ll += report.gmm.mean_log_likelihood(&set.test) / runs as f64;
        components += report.gmm.n_components() as f64 / runs as f64;
        iterations += report.iterations as f64 / runs as f64;
        converged += usize::from(report.converged);
    }
    let all = times_ms.clone();
    Ok(json!({
        "fit_ms_median": median(&mut times_ms),
        "fit_ms_all": all,
        "train_mean_log_likelihood": train_ll,
        "test_mean_log_likelihood": test_ll,
        "mean_components": components,
        "mean_iterations": iterations,
        "converged_runs": converged,
    }))
}

fn main() -> Result<()> {
    let args = Args::parse();
    if args.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let text = std::fs::read_to_string(&args.data)
        .with_context(|| format!("reading {}", args.data.display()))?;
    let file: DatasetFile =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", args.data.display()))?;
    let mut out = Vec::new();
    for set in &file.datasets {
        if set.test.is_empty() {
            bail!("dataset {} has no test points", set.name);
        }
        let em = |train: &[Vec<f64>], seed| {
            let config = EmConfig {
                components: args.em_components,
                max_iter: args.em_max_iter,
                tol: args.tol,
                reg_covar: args.reg_covar,
                n_init: args.em_n_init,
                seed,
            };
            fit_em_report(train, &config)
        };
        let dp = |train: &[Vec<f64>], seed| {
            let config = DpConfig {
                max_components: args.dp_components,
                max_iter: args.dp_max_iter,
                tol: args.tol,
                reg_covar: args.reg_covar,
                prune_weight: args.prune_weight,
                seed,
                ..DpConfig::default()
            };
            fit_dp_report(train, &config)
        };
        out.push(json!({
            "name": set.name,
            "n_train": set.train.len(),
            "n_test": set.test.len(),
            "dim": set.train.first().map_or(0, Vec::len),
            "em": summarise(set, args.runs, em, args.seed)?,
            "dp": summarise(set, args.runs, dp, args.seed)?,
        }));
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({ "datasets": out }))?
    );
    Ok(())
}
