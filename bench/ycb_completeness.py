#!/usr/bin/env python3
"""Completeness and accuracy on real scanned objects: keygrasp's reconstruction against Open3D's.

For each YCB object (mug, hammer, both screwdrivers, knife, spoon, spatula) at several random
yaws, `keygrasp render-scene --ycb` renders four noisy masked 1280x720 views on the table and
writes `surface.ply`, the scan's own surface in the world frame. Then:

- keygrasp: `keygrasp reconstruct --ply` fuses them; every point it writes counts;
- Open3D 0.19: ScalableTSDFVolume integrates the SAME masked depth frames at the same voxel
  size and truncation, and `extract_point_cloud` gives its points.

completeness = mean distance from points sampled uniformly on the WHOLE true surface (seen or
not) to the nearest reconstructed point; accuracy = mean distance from the reconstructed
points to the true surface (to the nearest of a dense sample of it). Both in mm, lower is
better. Normal error: keygrasp's own split (observed points against the triangle they project
on; completed points within 1 cm), and, the same rule for both systems, the angle to the
normal of the nearest true triangle for every point within 4 mm of the truth. Open3D's points on the table plane (z < 0.5 mm) are dropped.

Usage (creates its own venv in /tmp and installs open3d-cpu==0.19.0 there; Open3D needs
Debian's libusb-1.0-0: `apt-get install -y libusb-1.0-0`):
    python3 bench/ycb_completeness.py [--yaws 3] [--seed 0] [--profile release|dev]
        [--binary target/release/keygrasp] [--objects 025_mug,048_hammer]
"""

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from open3d_compare import OPEN3D, VENV, keygrasp_binary, load_frames  # noqa: E402

OBJECTS = ["025_mug", "048_hammer", "043_phillips_screwdriver", "044_flat_screwdriver",
           "032_knife", "031_spoon", "033_spatula"]
TRUTH_SAMPLES = 50_000
DENSE_TRUTH = 400_000


def ensure_environment():
    """Re-runs this script inside the venv that has Open3D, creating it if needed."""
    if Path(sys.prefix) == VENV:
        return
    if subprocess.run(["sh", "-c", "ldconfig -p | grep -q libusb-1.0"]).returncode != 0:
        sys.exit("Open3D needs Debian's libusb-1.0-0: apt-get install -y libusb-1.0-0")
    python = VENV / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    if subprocess.run([str(python), "-c", "import open3d"], capture_output=True).returncode != 0:
        subprocess.run([str(python), "-m", "pip", "install", "-q", OPEN3D], check=True)
    os.execv(str(python), [str(python), __file__] + sys.argv[1:])


def none_nan(value):
    return float("nan") if value is None else float(value)


def run(cmd):
    out = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"`{' '.join(map(str, cmd))}` failed:\n{out.stderr}")
    return out.stdout


def open3d_points(capture, voxel_m, trunc_m):
    import numpy as np
    import open3d as o3d

    volume = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=voxel_m, sdf_trunc=trunc_m,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor)
    for rgbd, intrinsic, extrinsic in load_frames(capture):
        volume.integrate(rgbd, intrinsic, extrinsic)
    cloud = volume.extract_point_cloud()
    return np.asarray(cloud.points), np.asarray(cloud.normals)


def median_normal_error_deg(points, normals, truth_mesh, max_m=0.004):
    """Median angle between each point's normal and the normal of the true triangle nearest
    it, over points within `max_m` of the truth (the same rule for both systems)."""
    import numpy as np
    import open3d as o3d

    if len(points) == 0 or len(normals) != len(points):
        return float("nan")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(truth_mesh))
    closest = scene.compute_closest_points(o3d.core.Tensor(points, dtype=o3d.core.float32))
    nearest = closest["points"].numpy()
    true_normals = closest["primitive_normals"].numpy()
    near = np.linalg.norm(nearest - points, axis=1) <= max_m
    n = normals[near] / (np.linalg.norm(normals[near], axis=1, keepdims=True) + 1e-30)
    t = true_normals[near] / (np.linalg.norm(true_normals[near], axis=1, keepdims=True) + 1e-30)
    cos = np.clip(np.sum(n * t, axis=1), -1.0, 1.0)
    return float(np.median(np.degrees(np.arccos(cos)))) if len(cos) else float("nan")


def mean_nearest_mm(queries, targets):
    import numpy as np
    import open3d as o3d

    if len(queries) == 0 or len(targets) == 0:
        return float("nan")
    cloud = lambda p: o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))  # noqa: E731
    return 1000.0 * float(np.mean(cloud(queries).compute_point_cloud_distance(cloud(targets))))


def table_free(points, normals, min_z=0.0005):
    """Drops reconstructed table points (both systems see only the masked object, but a
    masked pixel at the object's foot can still carry table depth)."""
    keep = points[:, 2] > min_z
    return points[keep], (normals[keep] if len(normals) == len(points) else normals)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--yaws", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--voxel-mm", type=float, default=2.0)
    parser.add_argument("--truncation-mm", type=float, default=6.0)
    parser.add_argument("--spacing-mm", type=float, default=1.0,
                        help="spacing of keygrasp's surface points (Open3D writes one per voxel)")
    parser.add_argument("--profile", choices=["release", "dev"], default="release")
    parser.add_argument("--binary", type=Path)
    parser.add_argument("--objects", default=",".join(OBJECTS))
    args = parser.parse_args()
    ensure_environment()
    import numpy as np
    import open3d as o3d

    binary = args.binary if args.binary else keygrasp_binary(args.profile)
    rng = random.Random(args.seed)
    rows = []
    with tempfile.TemporaryDirectory(prefix="kg-ycb-") as tmp:
        for obj in args.objects.split(","):
            for k in range(args.yaws):
                yaw = rng.uniform(0.0, 360.0)
                seed = rng.randrange(1 << 31)
                capture = Path(tmp) / f"{obj}_{k}"
                run([binary, "render-scene", "--ycb", obj, "--yaw-deg", f"{yaw:.2f}",
                     "--seed", seed, "--out", capture])
                ply = capture / "reconstruction.ply"
                report = json.loads(run([binary, "reconstruct", "--capture", capture,
                                         "--voxel-mm", args.voxel_mm, "--truncation-mm",
                                         args.truncation_mm, "--spacing-mm", args.spacing_mm,
                                         "--ply", ply, "--json"]))
                kg = o3d.io.read_point_cloud(str(ply))
                kg_points = np.asarray(kg.points)
                o3d_points_, o3d_normals = open3d_points(capture, args.voxel_mm / 1000,
                                                         args.truncation_mm / 1000)
                truth = o3d.io.read_triangle_mesh(str(capture / "surface.ply"))
                samples = np.asarray(truth.sample_points_uniformly(TRUTH_SAMPLES).points)
                dense = np.asarray(truth.sample_points_uniformly(DENSE_TRUTH).points)
                o3d_points_, o3d_normals = table_free(o3d_points_, o3d_normals)
                row = {
                    "object": obj, "yaw_deg": yaw,
                    "kg_completeness": mean_nearest_mm(samples, kg_points),
                    "kg_accuracy": mean_nearest_mm(kg_points, dense),
                    "o3d_completeness": mean_nearest_mm(samples, o3d_points_),
                    "o3d_accuracy": mean_nearest_mm(o3d_points_, dense),
                    "kg_points": len(kg_points), "o3d_points": len(o3d_points_),
                    "kg_completed_points": report.get("completed_points"),
                    "kg_accuracy_observed": report.get("accuracy_observed_mm", float("nan")),
                    "kg_accuracy_completed": report.get("accuracy_completed_mm", float("nan")),
                    "kg_normal_observed": none_nan(
                        report.get("normal_error_observed_median_deg")),
                    "kg_normal_smoothed": none_nan(
                        report.get("normal_error_observed_smoothed_median_deg")),
                    "kg_normal_completed": none_nan(
                        report.get("normal_error_completed_median_deg")),
                    "kg_normal_all": median_normal_error_deg(
                        kg_points, np.asarray(kg.normals), truth),
                    "o3d_normal_all": median_normal_error_deg(o3d_points_, o3d_normals, truth),
                }
                rows.append(row)
                print(f"{obj} yaw {yaw:5.1f}: keygrasp {row['kg_completeness']:.2f} / "
                      f"{row['kg_accuracy']:.2f} mm, Open3D {row['o3d_completeness']:.2f} / "
                      f"{row['o3d_accuracy']:.2f} mm", file=sys.stderr)
    load = os.getloadavg()
    print(f"\nvoxel {args.voxel_mm} mm, truncation {args.truncation_mm} mm, keygrasp points every "
          f"{args.spacing_mm} mm, {args.yaws} yaws per "
          f"object (seed {args.seed}), four 1280x720 noisy masked views; Open3D {o3d.__version__}; "
          f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores\n")
    print("| object | completeness keygrasp (mm) | completeness Open3D (mm) | accuracy keygrasp (mm) "
          "| accuracy Open3D (mm) | keygrasp accuracy observed / completed (mm) "
          "| points keygrasp (completed) / Open3D "
          "| median normal error keygrasp observed / completed (deg) "
          "| observed, against the truth's normal over 2 mm (deg) "
          "| median normal error, all points, keygrasp / Open3D (deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for obj in args.objects.split(","):
        mine = [r for r in rows if r["object"] == obj]
        mean = lambda key: sum(r[key] for r in mine) / len(mine)  # noqa: E731
        print(f"| {obj} | {mean('kg_completeness'):.2f} | {mean('o3d_completeness'):.2f} | "
              f"{mean('kg_accuracy'):.2f} | {mean('o3d_accuracy'):.2f} | "
              f"{mean('kg_accuracy_observed'):.2f} / {mean('kg_accuracy_completed'):.2f} | "
              f"{mean('kg_points'):.0f} ({mean('kg_completed_points'):.0f}) / "
              f"{mean('o3d_points'):.0f} | "
              f"{mean('kg_normal_observed'):.1f} / {mean('kg_normal_completed'):.1f} | "
              f"{mean('kg_normal_smoothed'):.1f} | "
              f"{mean('kg_normal_all'):.1f} / {mean('o3d_normal_all'):.1f} |")


if __name__ == "__main__":
    main()
