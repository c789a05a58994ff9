//! Known, free and unknown space: a sphere hovering 1 cm above a table, seen from above by
//! one noise-free camera whose mask holds only the sphere. What the camera's rays crossed
//! is free (well beyond the 6 mm band), what lies at or behind the seen surface is
//! occupied, and what no ray reached (the sphere's inside, the gap under it) is unknown.

use keygrasp::camera::{DepthImage, Frame, Intrinsics, Mask};
use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid, SpaceMap, SpaceState};
use keygrasp::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Rotation3, Translation3};

const RADIUS_M: f64 = 0.04;

fn centre() -> Point3 {
    Point3::new(0.001, -0.002, 0.05)
}

fn eye() -> Point3 {
    // Slightly off the vertical so the view is not aligned with the grid.
    Point3::new(0.06, 0.03, 0.45)
}

fn pose() -> Isometry3 {
    let z = (centre() - eye()).normalize();
    let x = z.cross(&Vector3::y()).normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye().coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Ray casts the sphere and the table plane z = 0; only the sphere is masked.
fn frame() -> Frame {
    let k = Intrinsics {
        width: 320,
        height: 320,
        fx: 700.0,
        fy: 700.0,
        cx: 159.5,
        cy: 159.5,
    };
    let world_from_camera = pose();
    let c = world_from_camera.inverse_transform_point(&centre()).coords;
    let table_normal = world_from_camera.inverse_transform_vector(&Vector3::z());
    let table_point = world_from_camera
        .inverse_transform_point(&Point3::origin())
        .coords;
    let mut depth = vec![0.0f32; k.pixel_count()];
    let mut mask = vec![false; k.pixel_count()];
    for y in 0..k.height {
        for x in 0..k.width {
            let dir = Vector3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
            let i = (y * k.width + x) as usize;
            let d = dir.normalize();
            let b = d.dot(&c);
            let disc = b * b - (c.norm_squared() - RADIUS_M * RADIUS_M);
            if disc >= 0.0 {
                depth[i] = ((b - disc.sqrt()) * d.z) as f32;
                mask[i] = true;
                continue;
            }
            let t = table_normal.dot(&table_point) / table_normal.dot(&dir);
            if t > 0.0 {
                depth[i] = t as f32;
            }
        }
    }
    Frame {
        intrinsics: k,
        depth: DepthImage::from_f32_m(k.width, k.height, depth).unwrap(),
        mask: Some(Mask::new(k.width, k.height, mask).unwrap()),
        color: None,
        world_from_camera,
        keypoints_2d: Vec::new(),
    }
}

fn fused(config: FusionConfig) -> (PsdfGrid, SpaceMap) {
    let mut grid = PsdfGrid::new(config).unwrap();
    let stats = grid.integrate(&frame()).unwrap();
    assert!(stats.pixels_used > 1000, "{stats:?}");
    let space = grid.extract(&ExtractConfig::default()).unwrap().space;
    (grid, space)
}

/// The point of the sphere facing the camera, and the outward direction there.
fn facing_point() -> (Point3, Vector3) {
    let outward = (eye() - centre()).normalize();
    (centre() + outward * RADIUS_M, outward)
}

#[test]
fn seen_surface_is_occupied_the_space_in_front_free_and_the_hidden_unknown() {
    let (grid, space) = fused(FusionConfig::default());
    assert!((space.voxel_size_m() - 0.002).abs() < 1e-12);
    let (top, outward) = facing_point();
    // Just behind the seen surface, within the band.
    assert_eq!(
        space.state_at(&(top - outward * 0.002)),
        SpaceState::Occupied
    );
    // In front: inside the band, then well beyond it (seen-free voxels, no SDF there).
    for mm in [4.0, 10.0, 15.0, 20.0, 30.0] {
        let p = top + outward * (mm / 1000.0);
        assert_eq!(space.state_at(&p), SpaceState::Free, "{mm} mm in front");
    }
    // Behind the band, no ray arrived.
    assert_eq!(space.state_at(&centre()), SpaceState::Unknown);
    assert_eq!(space.state_at(&(top - outward * 0.02)), SpaceState::Unknown);
    // The gap between the sphere's underside and the table: occluded by the sphere.
    assert_eq!(
        space.state_at(&Point3::new(centre().x, centre().y, 0.005)),
        SpaceState::Unknown
    );
    // Beside the silhouette, a table ray (not an object pixel) crossed the space: free.
    let side = outward.cross(&Vector3::x()).normalize();
    let beside = centre() + side * (RADIUS_M + 0.004);
    assert_eq!(space.state_at(&beside), SpaceState::Free);
    // Far from anything the camera measured near the object: unknown.
    assert_eq!(
        space.state_at(&Point3::new(1.0, 1.0, 1.0)),
        SpaceState::Unknown
    );
    assert_eq!(
        space.state_at(&Point3::new(f64::NAN, 0.0, 0.0)),
        SpaceState::Unknown
    );
    assert!(space.known_voxels() > 10_000);
    // The map is a cheap, shared, thread-safe snapshot.
    fn send_sync<T: Send + Sync>(_: &T) {}
    send_sync(&space);
    let copy = space.clone();
    assert_eq!(copy, space);
    assert_eq!(copy, grid.space_map());
}

#[test]
fn unknown_fraction_of_boxes() {
    let (_, space) = fused(FusionConfig::default());
    let (top, outward) = facing_point();
    let cube =
        |at: Point3, half_m: f64| (at - Vector3::repeat(half_m), at + Vector3::repeat(half_m));
    // A 6 mm cube 12–18 mm in front of the seen surface: all seen free.
    let (lo, hi) = cube(top + outward * 0.015, 0.003);
    assert_eq!(space.unknown_fraction(&lo, &hi), Some(0.0));
    // A cube around the centre, inside the sphere: never seen.
    let (lo, hi) = cube(centre(), 0.01);
    assert_eq!(space.unknown_fraction(&lo, &hi), Some(1.0));
    // Far away and huge: the count does not depend on iterating the box.
    let (lo, hi) = cube(Point3::new(5.0, 5.0, 5.0), 1.0);
    assert_eq!(space.unknown_fraction(&lo, &hi), Some(1.0));
    // The sphere's bounding box: the top half is partly known, the underside not.
    let (lo, hi) = cube(centre(), RADIUS_M);
    let f = space.unknown_fraction(&lo, &hi).unwrap();
    assert!(
        (0.3..0.95).contains(&f),
        "unknown fraction of the sphere's box {f}"
    );
    // A box smaller than a voxel takes its centre's state.
    let p = top + outward * 0.015;
    assert_eq!(
        space.unknown_fraction(&(p - Vector3::repeat(1e-5)), &(p + Vector3::repeat(1e-5))),
        Some(0.0)
    );
    // Bad boxes are refused, not guessed.
    assert_eq!(space.unknown_fraction(&hi, &lo), None);
    assert_eq!(
        space.unknown_fraction(&Point3::new(f64::NAN, 0.0, 0.0), &hi),
        None
    );
    // A map of nothing seen.
    let blank = SpaceMap::unobserved(0.002);
    assert_eq!(blank.state_at(&top), SpaceState::Unknown);
    assert_eq!(blank.unknown_fraction(&lo, &hi), Some(1.0));
}

#[test]
fn seen_free_marking_is_what_makes_space_beyond_the_band_known_and_it_is_counted() {
    let only_band = FusionConfig {
        free_space_m: 0.0,
        ..FusionConfig::default()
    };
    let (band_grid, band_space) = fused(only_band);
    let (grid, space) = fused(FusionConfig::default());
    let (top, outward) = facing_point();
    let far = top + outward * 0.02;
    assert_eq!(band_space.state_at(&far), SpaceState::Unknown);
    assert_eq!(space.state_at(&far), SpaceState::Free);
    // Same SDF either way: the marks store no distance.
    assert_eq!(grid.block_count(), band_grid.block_count());
    assert!(grid.memory_bytes() > band_grid.memory_bytes());
    assert!(space.known_voxels() > band_space.known_voxels());
    assert!(space.memory_bytes() > band_space.memory_bytes());
    let mut fresh = PsdfGrid::new(FusionConfig::default()).unwrap();
    let stats = fresh.integrate(&frame()).unwrap();
    assert!(stats.free_blocks_marked > 0, "{stats:?}");
    // Refused configurations.
    for bad in [-0.01, f64::NAN, 10.0] {
        let config = FusionConfig {
            free_space_m: bad,
            ..FusionConfig::default()
        };
        assert!(PsdfGrid::new(config).is_err(), "free_space_m = {bad}");
    }
}
