//! `keygrasp reconstruct` on a capture whose frames have no mask and which gives no table: the
//! binary segments each frame from its depth, takes the fitted plane as the table, and fuses
//! only the object (a rendered cup on the sim's table).

use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use std::process::Command;

#[test]
fn reconstruct_segments_a_capture_without_masks() {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 7,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    let mut capture = render_scene(&spec, &RenderConfig::default())
        .unwrap()
        .capture;
    for frame in &mut capture.frames {
        frame.mask = None;
    }
    capture.table = None;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("capture");
    capture.save(&dir).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args(["reconstruct", "--capture"])
        .arg(&dir)
        .args(["--voxel-mm", "2", "--json"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    println!("{stderr}");
    assert_eq!(stderr.matches("no mask; cluster").count(), 4, "{stderr}");
    assert_eq!(
        stderr.matches("(taken as the table)").count(),
        1,
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let chamfer_mm = report["chamfer_mm"].as_f64().unwrap();
    println!("chamfer {chamfer_mm:.2} mm");
    // As with the renderer's own masks (`tests/reconstruction_cli.rs`): nothing of the table
    // was fused into the cup.
    assert!(chamfer_mm <= 2.0, "chamfer {chamfer_mm} mm");
}
