//! The extraction's surface variation `u_i` (eq. 4), computed on a cell grid with a
//! closed-form eigenvalue, against the kd-tree reference of `geometry::variation` on a fused
//! four-view render of a cup: the values agree, and P2 (eq. 4) ranks contact pairs the same.

use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid};
use keygrasp::geometry::neighbours::PointIndex;
use keygrasp::geometry::variation::surface_variation;
use keygrasp::grasp::{p2_surface_quality, PlannerConfig};
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Kendall's τ-b between two score lists (ties in either list handled as τ-b does).
fn kendall_tau(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    let (mut concordant, mut discordant, mut tied_a, mut tied_b) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        for j in i + 1..n {
            let (sa, sb) = ((a[i] - a[j]).signum(), (b[i] - b[j]).signum());
            let (ta, tb) = (a[i] == a[j], b[i] == b[j]);
            match (ta, tb) {
                (true, true) => {}
                (true, false) => tied_a += 1.0,
                (false, true) => tied_b += 1.0,
                (false, false) if sa == sb => concordant += 1.0,
                (false, false) => discordant += 1.0,
            }
        }
    }
    let untied_a = concordant + discordant + tied_b;
    let untied_b = concordant + discordant + tied_a;
    (concordant - discordant) / (untied_a * untied_b).sqrt()
}

fn top(scores: &[f64], count: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&i, &j| scores[j].total_cmp(&scores[i]));
    order.truncate(count);
    order
}

#[test]
fn fused_cup_variation_matches_the_kd_tree_and_p2_ranks_the_same() {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 7,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    let scene = render_scene(&spec, &RenderConfig::default()).expect("the cup renders");
    let mut grid = PsdfGrid::new(FusionConfig::default()).expect("default config");
    for frame in &scene.capture.frames {
        grid.integrate(frame).expect("rendered frames fuse");
    }
    let surface = grid
        .extract(&ExtractConfig::default())
        .expect("the cup has a surface")
        .surface;
    let points = &surface.points;
    assert!(points.len() > 1000, "only {} points", points.len());
    let reference = surface_variation(points, &PointIndex::new(points), 20);
    let worst = reference
        .iter()
        .zip(&surface.variation)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "u differs from the kd-tree's by {worst}");
    assert!(
        reference.iter().any(|&u| u > 0.02),
        "the cup's rim and handle should show some variation"
    );

    // P2 of random contact pairs, with the extraction's c_i and either u_i.
    let c_max_m = PlannerConfig::default().c_max_m;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let pairs: Vec<(usize, usize)> = (0..1500)
        .map(|_| {
            (
                rng.random_range(0..points.len()),
                rng.random_range(0..points.len()),
            )
        })
        .collect();
    let p2 = |u: &[f64]| -> Vec<f64> {
        pairs
            .iter()
            .map(|&(i, j)| {
                let c = &surface.uncertainty_m;
                p2_surface_quality(&[(c[i], u[i]), (c[j], u[j])], c_max_m)
            })
            .collect()
    };
    let (ours, theirs) = (p2(&surface.variation), p2(&reference));
    assert_eq!(top(&ours, 5), top(&theirs, 5), "top-5 P2 candidates differ");
    let tau = kendall_tau(&ours, &theirs);
    assert!(tau >= 0.95, "Kendall τ of the P2 rankings {tau:.4}");
}
