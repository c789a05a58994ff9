#!/usr/bin/env python3
"""Side-by-side: keygrasp's pSDF fusion against Open3D's ScalableTSDFVolume and its tensor VoxelBlockGrid.

All three integrate the same masked depth frames of one keygrasp-capture/1 directory at the
same voxel size and truncation; the script times integration per frame and extraction
for each and prints the ratios. keygrasp's figures come from `keygrasp reconstruct --json
--no-completion` (the timings it measures around its own calls), Open3D's from perf_counter
around `integrate` and `extract_triangle_mesh` (legacy ScalableTSDFVolume) and around
`compute_unique_block_coordinates` + `integrate`, `extract_triangle_mesh` and
`extract_point_cloud` (tensor VoxelBlockGrid, CPU device, 8³ blocks like keygrasp's).

The systems alternate within one run (keygrasp, legacy, tensor, keygrasp, ...) so a change
of the machine's load hits all of them; each figure is the median over `--runs` rounds
(at least 5), and the 1-minute load average (`os.getloadavg()`) is printed before the first
and after every round. The machine is shared: quote figures with their load average.

keygrasp carries a variance per voxel (eq. 1) and its extraction also samples the surface,
estimates normals, interpolates uncertainty and computes surface variation; Open3D's
extraction only builds the mesh. So the comparison is, if anything, in Open3D's favour.

Usage (creates its own venv in /tmp, installs open3d-cpu==0.19.0 there):
    python3 bench/open3d_compare.py --capture DIR
    python3 bench/open3d_compare.py --ycb 025_mug --yaw-deg 40 --seed 3   # renders a YCB scan
    python3 bench/open3d_compare.py --class cup --instance 1 --seed 7     # a procedural one
Options: --voxel-mm 2 --truncation-mm 6 --runs 7 --profile release|dev
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VENV = Path("/tmp/kg-o3d-venv")
OPEN3D = "open3d-cpu==0.19.0"  # 0.20.0's ScalableTSDFVolume returns no points
REPO = Path(__file__).resolve().parent.parent


def ensure_environment():
    """Re-runs this script inside a venv that has Open3D, creating it if needed."""
    if Path(sys.prefix) == VENV:
        return
    if subprocess.run(["sh", "-c", "ldconfig -p | grep -q libusb-1.0"]).returncode != 0:
        sys.exit(
            "Open3D needs Debian's libusb-1.0-0, which is not installed.\n"
            "Install it with: apt-get install -y libusb-1.0-0"
        )
    python = VENV / "bin" / "python"
    if not python.exists():
        print(f"creating venv {VENV}", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    probe = subprocess.run([str(python), "-c", "import open3d"], capture_output=True)
    if probe.returncode != 0:
        print(f"installing {OPEN3D} into {VENV}", file=sys.stderr)
        subprocess.run([str(python), "-m", "pip", "install", "-q", OPEN3D], check=True)
    os.execv(str(python), [str(python), __file__] + sys.argv[1:])


def keygrasp_binary(profile):
    target = REPO / "target" / ("release" if profile == "release" else "debug") / "keygrasp"
    cmd = ["cargo", "build", "--bin", "keygrasp"] + (["--release"] if profile == "release" else [])
    subprocess.run(cmd, cwd=REPO, check=True)
    return target


def render_capture(binary, args, out):
    if args.ycb:
        what = ["--ycb", args.ycb, "--yaw-deg", str(args.yaw_deg)]
    else:
        what = ["--class", args.cls, "--instance", str(args.instance)]
    cmd = [str(binary), "render-scene"] + what + ["--seed", str(args.seed), "--out", str(out)]
    result = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    if result.returncode != 0:
        sys.exit(f"`{' '.join(cmd)}` failed:\n{result.stderr}")


def quaternion_matrix(x, y, z, w):
    import numpy as np

    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def load_frames(capture_dir):
    """The capture's frames as Open3D RGBD images with the mask applied to depth."""
    import numpy as np
    import open3d as o3d

    meta = json.loads((capture_dir / "capture.json").read_text())
    depth_scale = float(meta.get("depth_scale", 0.001))
    frames = []
    for i, f in enumerate(meta["frames"]):
        depth = np.asarray(o3d.io.read_image(str(capture_dir / f["depth"]))).astype(np.uint16)
        if depth.ndim != 2:
            sys.exit(f"frames[{i}].depth is not a single-channel 16-bit PNG")
        if "mask" in f:
            mask = np.asarray(o3d.io.read_image(str(capture_dir / f["mask"])))
            if mask.ndim == 3:
                mask = mask[..., 0]
            depth = np.where(mask > 0, depth, 0).astype(np.uint16)
        h, w = depth.shape
        gray = np.full((h, w, 3), 128, dtype=np.uint8)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(gray), o3d.geometry.Image(np.ascontiguousarray(depth)),
            depth_scale=1.0 / depth_scale, depth_trunc=2.0, convert_rgb_to_intensity=False)
        k = f["intrinsics"]
        intrinsic = o3d.camera.PinholeCameraIntrinsic(
            int(k["width"]), int(k["height"]), k["fx"], k["fy"], k["cx"], k["cy"])
        pose = f["world_from_camera"]
        world_from_camera = np.eye(4)
        world_from_camera[:3, :3] = quaternion_matrix(*pose["rotation_xyzw"])
        world_from_camera[:3, 3] = pose["translation"]
        frames.append((rgbd, intrinsic, np.linalg.inv(world_from_camera)))
    return frames


def load_tensor_frames(capture_dir):
    """The same masked frames as tensor images, with intrinsics and extrinsics as tensors."""
    import numpy as np
    import open3d as o3d
    import open3d.core as o3c

    meta = json.loads((capture_dir / "capture.json").read_text())
    depth_scale = float(meta.get("depth_scale", 0.001))
    frames = []
    for rgbd, intrinsic, extrinsic in load_frames(capture_dir):
        # Undo create_from_color_and_depth's conversion to metres: back to the PNG's units.
        depth_m = np.asarray(rgbd.depth)
        units = np.round(depth_m / depth_scale).astype(np.uint16)
        image = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(units)))
        k = o3c.Tensor(np.asarray(intrinsic.intrinsic_matrix), o3c.float64)
        frames.append((image, k, o3c.Tensor(extrinsic, o3c.float64)))
    return frames, 1.0 / depth_scale


def time_legacy(frames, voxel_m, trunc_m):
    """One run of Open3D's ScalableTSDFVolume: ms per frame, extract ms, mesh vertices."""
    import open3d as o3d

    volume = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=voxel_m, sdf_trunc=trunc_m,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor)
    start = time.perf_counter()
    for rgbd, intrinsic, extrinsic in frames:
        volume.integrate(rgbd, intrinsic, extrinsic)
    per_frame = (time.perf_counter() - start) * 1000 / len(frames)
    start = time.perf_counter()
    mesh = volume.extract_triangle_mesh()
    extract = (time.perf_counter() - start) * 1000
    return per_frame, extract, len(mesh.vertices)


def time_tensor(frames, depth_scale, voxel_m, trunc_m):
    """One run of Open3D's tensor VoxelBlockGrid on the CPU: ms per frame, mesh extract ms,
    point-cloud extract ms, mesh vertices, points."""
    import open3d as o3d
    import open3d.core as o3c

    multiplier = trunc_m / voxel_m
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"), attr_dtypes=(o3c.float32, o3c.float32),
        attr_channels=((1), (1)), voxel_size=voxel_m, block_resolution=8,
        block_count=40000, device=o3c.Device("CPU:0"))
    start = time.perf_counter()
    for depth, k, extrinsic in frames:
        coords = vbg.compute_unique_block_coordinates(
            depth, k, extrinsic, depth_scale, 2.0, multiplier)
        vbg.integrate(coords, depth, k, extrinsic, depth_scale, 2.0, multiplier)
    per_frame = (time.perf_counter() - start) * 1000 / len(frames)
    start = time.perf_counter()
    mesh = vbg.extract_triangle_mesh(weight_threshold=1.0)
    mesh_ms = (time.perf_counter() - start) * 1000
    start = time.perf_counter()
    cloud = vbg.extract_point_cloud(weight_threshold=1.0)
    cloud_ms = (time.perf_counter() - start) * 1000
    return per_frame, mesh_ms, cloud_ms, len(mesh.vertex.positions), len(cloud.point.positions)


def time_keygrasp(binary, capture_dir, voxel_mm, trunc_mm):
    """One run of `keygrasp reconstruct`: its own timings and report."""
    out = subprocess.run(
        [str(binary), "reconstruct", "--capture", str(capture_dir), "--voxel-mm", str(voxel_mm),
         "--truncation-mm", str(trunc_mm), "--no-completion", "--json"],
        capture_output=True, text=True, cwd=REPO)
    if out.returncode != 0:
        sys.exit(f"keygrasp reconstruct failed:\n{out.stderr}")
    report = json.loads(out.stdout)
    return report["integrate_ms_per_frame"], report["extract_ms"], report


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--capture", type=Path)
    parser.add_argument("--ycb", help="render this YCB scan (e.g. 025_mug) instead of --class")
    parser.add_argument("--yaw-deg", type=float, default=40.0)
    parser.add_argument("--class", dest="cls", default="cup")
    parser.add_argument("--instance", type=int, default=1)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--voxel-mm", type=float, default=2.0)
    parser.add_argument("--truncation-mm", type=float)
    parser.add_argument("--runs", type=int, default=7, help="alternating rounds (>= 5)")
    parser.add_argument("--profile", choices=["release", "dev"], default="release")
    parser.add_argument("--binary", type=Path,
                        help="use this keygrasp binary instead of building one")
    parser.add_argument("--threads", type=int,
                        help="threads for every system (OMP_NUM_THREADS, RAYON_NUM_THREADS); "
                             "1 compares work per core, which a loaded machine distorts least")
    args = parser.parse_args()
    if args.threads is not None:
        if args.threads < 1:
            parser.error("--threads must be at least 1")
        # Before Open3D is imported (its OpenMP reads the variable once) and inherited by
        # the keygrasp subprocesses (rayon reads its own).
        os.environ["OMP_NUM_THREADS"] = str(args.threads)
        os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    if args.runs < 5:
        parser.error("--runs must be at least 5 (the figures are medians)")
    ensure_environment()
    trunc_mm = args.truncation_mm if args.truncation_mm else 3.0 * args.voxel_mm
    binary = args.binary if args.binary else keygrasp_binary(args.profile)
    tmp = None
    capture = args.capture
    if capture is None:
        tmp = Path(tempfile.mkdtemp(prefix="kg-o3d-"))
        capture = tmp / "capture"
        render_capture(binary, args, capture)
    frames = load_frames(capture)
    tensor_frames, depth_scale = load_tensor_frames(capture)
    voxel_m, trunc_m = args.voxel_mm / 1000, trunc_mm / 1000
    # Warm-up: first calls load libraries and fault pages in.
    time_keygrasp(binary, capture, args.voxel_mm, trunc_mm)
    time_legacy(frames, voxel_m, trunc_m)
    time_tensor(tensor_frames, depth_scale, voxel_m, trunc_m)
    import open3d as o3d

    loads = [os.getloadavg()[0]]
    kg, legacy, tensor = [], [], []
    for _ in range(args.runs):
        kg.append(time_keygrasp(binary, capture, args.voxel_mm, trunc_mm))
        legacy.append(time_legacy(frames, voxel_m, trunc_m))
        tensor.append(time_tensor(tensor_frames, depth_scale, voxel_m, trunc_m))
        loads.append(os.getloadavg()[0])
    med = lambda rows, i: statistics.median(r[i] for r in rows)
    kg_frame, kg_extract = med(kg, 0), med(kg, 1)
    lg_frame, lg_extract = med(legacy, 0), med(legacy, 1)
    vb_frame, vb_mesh, vb_cloud = med(tensor, 0), med(tensor, 1), med(tensor, 2)
    report = kg[-1][2]

    print(f"capture {capture}: {len(frames)} frames, voxel {args.voxel_mm} mm, "
          f"truncation {trunc_mm} mm, median of {args.runs} alternating rounds, keygrasp "
          f"{args.binary or args.profile + ' build'}, Open3D {o3d.__version__}, "
          f"{os.cpu_count()} cores, threads {args.threads or 'default'}")
    print("load average (1 min) before and after each round: "
          + " ".join(f"{l:.2f}" for l in loads))
    print(f"{'':38}{'keygrasp':>10}{'legacy':>10}{'ratio':>8}{'tensor':>10}{'ratio':>8}")
    print(f"{'integrate, ms per frame':38}{kg_frame:10.2f}{lg_frame:10.2f}"
          f"{lg_frame / kg_frame:7.2f}x{vb_frame:10.2f}{vb_frame / kg_frame:7.2f}x")
    print(f"{'extract (mesh), ms':38}{kg_extract:10.2f}{lg_extract:10.2f}"
          f"{lg_extract / kg_extract:7.2f}x{vb_mesh:10.2f}{vb_mesh / kg_extract:7.2f}x")
    print(f"{'tensor extract_point_cloud, ms':38}{'':10}{'':10}{'':8}{vb_cloud:10.2f}"
          f"{vb_cloud / kg_extract:7.2f}x")
    print("per round, ms (integrate/frame, extract): "
          + "; ".join(f"kg {a[0]:.1f} {a[1]:.1f} | legacy {b[0]:.1f} {b[1]:.1f} | "
                      f"tensor {c[0]:.1f} {c[1]:.1f}/{c[2]:.1f}"
                      for a, b, c in zip(kg, legacy, tensor)))
    print(f"keygrasp: {report['points']} surface points, {report['mesh_triangles']} triangles, "
          f"{report['blocks']} blocks; legacy: {legacy[-1][2]} mesh vertices; tensor: "
          f"{tensor[-1][3]} mesh vertices, {tensor[-1][4]} points")
    if "chamfer_mm" in report:
        print(f"keygrasp chamfer {report['chamfer_mm']:.3f} mm "
              f"(accuracy {report['accuracy_mm']:.3f}, completeness {report['completeness_mm']:.3f})")
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
