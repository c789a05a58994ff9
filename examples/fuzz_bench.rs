//! The fuzz bench: ≥ 10⁶ mutated inputs per decoder (capture JSON by bytes and by extreme
//! numbers, PLY, PNG, proto frame → domain), each run under `catch_unwind`; prints inputs,
//! panics and throughput per target and exits non-zero on any panic. The proptest suites in
//! `tests/fuzz_*.rs` run the same targets with 10⁴ inputs each.
//!
//! ```text
//! cargo run --release --example fuzz_bench [-- --inputs 1000000 --seed 1 --target png]
//! ```

#[path = "../tests/fuzz_common/mod.rs"]
mod fuzz_common;

use fuzz_common::{Op, ProtoSeed, Seeds};
use rand::{Rng, SeedableRng};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

static PANICS_SEEN: AtomicU64 = AtomicU64::new(0);

fn ops(rng: &mut impl Rng) -> Vec<Op> {
    let n = rng.random_range(1..12);
    (0..n)
        .map(|_| (rng.random::<u64>() as usize, rng.random(), rng.random()))
        .collect()
}

fn main() {
    let mut inputs: u64 = 1_000_000;
    let mut seed: u64 = 1;
    let mut only: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| panic!("{arg} needs a value"));
        match arg.as_str() {
            "--inputs" => inputs = value().parse().expect("--inputs takes a count"),
            "--seed" => seed = value().parse().expect("--seed takes an integer"),
            "--target" => only = Some(value()),
            other => {
                eprintln!("unknown argument {other}; use --inputs N --seed S --target NAME");
                std::process::exit(2);
            }
        }
    }
    // Count panics without printing a backtrace per input.
    std::panic::set_hook(Box::new(|info| {
        if PANICS_SEEN.fetch_add(1, Ordering::Relaxed) < 5 {
            eprintln!("panic: {info}");
        }
    }));
    let seeds = Seeds::new();
    let proto = ProtoSeed::new();
    type Target<'a> = (&'a str, Box<dyn Fn(&mut rand_chacha::ChaCha8Rng) + 'a>);
    let targets: Vec<Target> = vec![
        (
            "capture_json_bytes",
            Box::new(|r| seeds.capture_json_bytes(&ops(r))),
        ),
        (
            "capture_json_numbers",
            Box::new(|r| {
                let picks: Vec<(usize, u8)> = (0..r.random_range(1..6))
                    .map(|_| (r.random::<u64>() as usize, r.random()))
                    .collect();
                seeds.capture_json_numbers(&picks)
            }),
        ),
        (
            "ply",
            Box::new(|r| seeds.ply(r.random_range(0..2), &ops(r))),
        ),
        (
            "png",
            Box::new(|r| seeds.png(r.random_range(0..3), &ops(r), r.random())),
        ),
        ("proto_frame", Box::new(|r| proto.frame(&ops(r)))),
    ];
    println!(
        "{:<22} {:>10} {:>7} {:>9} {:>12}",
        "target", "inputs", "panics", "seconds", "inputs/s"
    );
    let mut total_panics = 0;
    for (name, run) in &targets {
        if only.as_deref().is_some_and(|o| o != *name) {
            continue;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let start = Instant::now();
        let mut panics = 0u64;
        for _ in 0..inputs {
            if catch_unwind(AssertUnwindSafe(|| run(&mut rng))).is_err() {
                panics += 1;
            }
        }
        let s = start.elapsed().as_secs_f64();
        println!(
            "{name:<22} {inputs:>10} {panics:>7} {s:>9.1} {:>12.0}",
            inputs as f64 / s
        );
        total_panics += panics;
    }
    if total_panics > 0 {
        std::process::exit(1);
    }
}
