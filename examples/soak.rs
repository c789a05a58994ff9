//! Soak test of the service (a bench, not CI): N clients (default 4), each running full
//! sessions open → 4 frames → plan → outcome → close at a fixed rate against an in-process
//! server over loopback gRPC, for a fixed time (default 30 minutes). Every outcome is sent
//! with `synthetic = true`: no robot executed anything.
//!
//! ```text
//! cargo run --release --example soak [-- --clients 4 --minutes 30 --rate 0.5 --width 320]
//! ```
//! `--rate` is sessions per second per client. Prints, every minute and at the end, the
//! sessions done, errors, p50/p99 session latency and the resident memory (VmRSS) with its
//! least-squares slope in MB per hour after the first tenth of the run (warm-up: allocator
//! arenas and caches grow to their working size). A flat memory has a slope within noise
//! (a few MB/h); the last line says FLAT, GROWING or SHRINKING against `--max-slope-mb-h`
//! (default 20).

#[path = "load_common/mod.rs"]
#[allow(dead_code)] // the soak counts sessions; the per-RPC breakdown is loadgen's
mod load_common;

use keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient;
use keygrasp::service::ServiceConfig;
use load_common::{one_session, percentile_ms, proc_status_mb};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

struct Options {
    clients: usize,
    minutes: f64,
    rate_per_client: f64,
    width: u32,
    max_slope_mb_h: f64,
}

fn parse_args() -> anyhow::Result<Options> {
    let mut o = Options {
        clients: 4,
        minutes: 30.0,
        rate_per_client: 0.5,
        width: 320,
        max_slope_mb_h: 20.0,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))
        };
        match flag.as_str() {
            "--clients" => o.clients = value()?.parse()?,
            "--minutes" => o.minutes = value()?.parse()?,
            "--rate" => o.rate_per_client = value()?.parse()?,
            "--width" => o.width = value()?.parse()?,
            "--max-slope-mb-h" => o.max_slope_mb_h = value()?.parse()?,
            other => anyhow::bail!("unknown flag {other}"),
        }
    }
    anyhow::ensure!(
        o.clients > 0 && o.minutes > 0.0 && o.rate_per_client > 0.0,
        "clients, minutes and rate must be positive"
    );
    Ok(o)
}

/// Least-squares slope of (t hours, y) samples.
fn slope(samples: &[(f64, f64)]) -> f64 {
    let n = samples.len() as f64;
    if samples.len() < 2 {
        return f64::NAN;
    }
    let (mt, my) = samples
        .iter()
        .fold((0.0, 0.0), |(a, b), (t, y)| (a + t / n, b + y / n));
    let (num, den) = samples.iter().fold((0.0, 0.0), |(a, b), (t, y)| {
        (a + (t - mt) * (y - my), b + (t - mt) * (t - mt))
    });
    num / den
}

#[derive(Default)]
struct Tally {
    latencies: Vec<Duration>,
    errors: u64,
    first_error: Option<String>,
}

fn main() -> anyhow::Result<()> {
    let options = parse_args()?;
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(run(options))
}

async fn run(o: Options) -> anyhow::Result<()> {
    let server = load_common::start_server(ServiceConfig::default()).await?;
    let url = server.url.clone();
    let (frames, (width, height)) = load_common::rendered_frames("cup", o.width)?;
    let frames = Arc::new(frames);

    let duration = Duration::from_secs_f64(o.minutes * 60.0);
    let period = Duration::from_secs_f64(1.0 / o.rate_per_client);
    println!(
        "soak: {} clients × {:.2} sessions/s for {:.1} min (cup/handover, {} frames of {}×{})",
        o.clients,
        o.rate_per_client,
        o.minutes,
        frames.len(),
        width,
        height
    );
    let tally = Arc::new(Mutex::new(Tally::default()));
    let start = Instant::now();
    let mut workers = Vec::new();
    for _ in 0..o.clients {
        let (url, frames, tally) = (url.clone(), frames.clone(), tally.clone());
        workers.push(tokio::spawn(async move {
            let mut client = GraspPlannerClient::connect(url).await?;
            // Fixed rate: the next session starts on the tick whether or not the last was
            // slow (missed ticks are skipped, not bunched up).
            let mut ticker = tokio::time::interval(period);
            ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            while start.elapsed() < duration {
                ticker.tick().await;
                let t = Instant::now();
                let result = one_session(&mut client, "cup", "handover", &frames, true).await;
                let mut tally = tally.lock().unwrap_or_else(|p| p.into_inner());
                match result {
                    Ok(_) => tally.latencies.push(t.elapsed()),
                    Err(e) => {
                        tally.errors += 1;
                        tally.first_error.get_or_insert_with(|| e.to_string());
                    }
                }
            }
            anyhow::Ok(())
        }));
    }
    let mut rss = Vec::new();
    let mut sampler = tokio::time::interval(Duration::from_secs(10));
    let mut last_report = Instant::now();
    while start.elapsed() < duration {
        sampler.tick().await;
        rss.push((
            start.elapsed().as_secs_f64() / 3600.0,
            proc_status_mb("VmRSS"),
        ));
        if last_report.elapsed() >= Duration::from_secs(60) {
            last_report = Instant::now();
            let t = tally.lock().unwrap_or_else(|p| p.into_inner());
            println!(
                "  {:5.1} min: {} sessions, {} errors, RSS {:.1} MB",
                start.elapsed().as_secs_f64() / 60.0,
                t.latencies.len(),
                t.errors,
                rss.last().map_or(f64::NAN, |r| r.1)
            );
        }
    }
    for w in workers {
        w.await??;
    }
    rss.push((
        start.elapsed().as_secs_f64() / 3600.0,
        proc_status_mb("VmRSS"),
    ));
    let _ = server.stop.send(());
    server.task.await??;

    let mut t = tally.lock().unwrap_or_else(|p| p.into_inner());
    t.latencies.sort();
    let warm = duration.as_secs_f64() / 3600.0 / 10.0;
    let steady: Vec<(f64, f64)> = rss.iter().copied().filter(|(h, _)| *h >= warm).collect();
    let slope_mb_h = slope(&steady);
    println!(
        "sessions {}  errors {}  p50 {:.1} ms  p99 {:.1} ms",
        t.latencies.len(),
        t.errors,
        percentile_ms(&t.latencies, 0.5),
        percentile_ms(&t.latencies, 0.99)
    );
    if let Some(e) = &t.first_error {
        println!("first error: {e}");
    }
    println!(
        "RSS {:.1} MB after warm-up → {:.1} MB at the end, slope {:+.2} MB/h over {} samples: {}",
        steady.first().map_or(f64::NAN, |s| s.1),
        steady.last().map_or(f64::NAN, |s| s.1),
        slope_mb_h,
        steady.len(),
        if slope_mb_h > o.max_slope_mb_h {
            "GROWING"
        } else if slope_mb_h < -o.max_slope_mb_h {
            "SHRINKING"
        } else {
            "FLAT"
        }
    );
    Ok(())
}
