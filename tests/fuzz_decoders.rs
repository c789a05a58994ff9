//! Fuzzing on the stable toolchain: proptest feeds every file decoder ≥ 10⁴ mutated inputs
//! (capture JSON by bytes and by extreme numbers, PLY, PNG with and without fixed chunk
//! CRCs). An error is the right answer to garbage; a panic fails the test. The bench
//! `cargo run --release --example fuzz_bench` runs ≥ 10⁶ per target.

mod fuzz_common;

use fuzz_common::{Op, Seeds};
use proptest::prelude::*;
use std::sync::OnceLock;

const CASES: u32 = 10_000;

fn seeds() -> &'static Seeds {
    static SEEDS: OnceLock<Seeds> = OnceLock::new();
    SEEDS.get_or_init(Seeds::new)
}

fn ops() -> impl Strategy<Value = Vec<Op>> {
    prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..12)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

#[test]
fn the_seeds_are_valid_inputs() {
    let s = seeds();
    assert!(
        keygrasp::capture::Capture::from_json_str(s.capture_dir.path(), &s.capture_json).is_ok()
    );
    for (i, ply) in s.ply.iter().enumerate() {
        std::fs::write(s.capture_dir.path().join("seed.ply"), ply).unwrap();
        let read = keygrasp::geometry::ply::read_mesh(&s.capture_dir.path().join("seed.ply"));
        assert!(read.is_ok(), "PLY seed {i}: {read:?}");
    }
    let p = std::path::Path::new("seed.png");
    assert!(keygrasp::capture::decode_depth_png(&s.depth_png, p, "d").is_ok());
    assert!(keygrasp::capture::decode_mask_png(&s.mask_png, p, "m").is_ok());
    assert!(keygrasp::capture::decode_color_png(&s.color_png, p, "c").is_ok());
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn capture_json_bytes_never_panic(ops in ops()) {
        seeds().capture_json_bytes(&ops);
    }

    #[test]
    fn capture_json_numbers_never_panic(picks in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6)) {
        seeds().capture_json_numbers(&picks);
    }

    #[test]
    fn ply_never_panics(which in 0usize..2, ops in ops()) {
        seeds().ply(which, &ops);
    }

    #[test]
    fn png_never_panics(which in 0usize..3, ops in ops(), fix_crc in any::<bool>()) {
        seeds().png(which, &ops, fix_crc);
    }
}
