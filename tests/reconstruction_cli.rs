//! `keygrasp reconstruct` end to end: a synthetic capture saved in the keygrasp-capture/1
//! format, fused by the binary, with the JSON report and the PLY it writes checked.
//!
//! Setting `KEYGRASP_KEEP_CAPTURE=DIR` keeps the rendered capture in `DIR` (the Open3D
//! comparison in `bench/` can then read it).

use keygrasp::geometry::ply::read_vertex_properties;
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use std::path::PathBuf;
use std::process::Command;

#[test]
fn reconstruct_command_reports_metrics_and_writes_the_cloud() {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 7,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    let scene = render_scene(&spec, &RenderConfig::default()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("KEYGRASP_KEEP_CAPTURE")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().join("capture"));
    scene.capture.save(&dir).unwrap();
    let ply = tmp.path().join("surface.ply");
    let output = Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args(["reconstruct", "--capture"])
        .arg(&dir)
        .args(["--voxel-mm", "2", "--json", "--ply"])
        .arg(&ply)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    println!("{report}");
    let number = |key: &str| {
        report[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} missing in {report}"))
    };
    assert_eq!(number("frames"), 4.0);
    assert_eq!(number("voxel_mm"), 2.0);
    assert!(number("points") > 1000.0);
    assert!(number("integrate_ms_per_frame") > 0.0);
    assert!(number("extract_ms") > 0.0);
    assert!(number("chamfer_mm") <= 2.0);
    assert!(number("accuracy_mm") < number("chamfer_mm") * 2.0);
    assert!(number("completeness_mm") > 0.0);
    let cloud = read_vertex_properties(&ply).unwrap();
    for key in ["x", "y", "z", "nx", "ny", "nz", "uncertainty", "variation"] {
        assert_eq!(
            cloud.get(key).map(Vec::len),
            Some(number("points") as usize),
            "PLY property {key}"
        );
    }
    // c_i is the fused sigma (completed points: a prior of at most c_max). A point seen only
    // at grazing incidence keeps eq. 9's large sigma, so only the bulk is bounded tightly.
    let mut sigma = cloud["uncertainty"].clone();
    assert!(sigma.iter().all(|c| c.is_finite() && *c > 0.0));
    sigma.sort_by(f64::total_cmp);
    let median = sigma[sigma.len() / 2];
    assert!(median < 0.005, "median c_i {median} m");
    assert_eq!(cloud["completed"].len(), sigma.len());
    assert!(cloud["variation"]
        .iter()
        .all(|&u| (0.0..=1.0 / 3.0 + 1e-9).contains(&u)));

    // A capture that is not there is an error naming it, not a panic.
    let missing = Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args(["reconstruct", "--capture"])
        .arg(tmp.path().join("nowhere"))
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nowhere"));
}
