#!/usr/bin/env python3
"""Side-by-side: keygrasp's pSDF fusion against Open3D's ScalableTSDFVolume.

Both integrate the same masked depth frames of one keygrasp-capture/1 directory at the
same voxel size and truncation; the script times integration per frame and extraction
for each and prints the ratios. keygrasp's figures come from `keygrasp reconstruct --json`
(the timings it measures around its own calls), Open3D's from perf_counter around
`integrate` and `extract_triangle_mesh`.

keygrasp carries a variance per voxel (eq. 1) and its extraction also samples the surface,
estimates normals, interpolates uncertainty and computes surface variation; Open3D's
extraction only builds the mesh. So the comparison is, if anything, in Open3D's favour.

Usage (creates its own venv in /tmp, installs open3d-cpu==0.19.0 there):
    python3 bench/open3d_compare.py --capture DIR
    python3 bench/open3d_compare.py --class cup --instance 1 --seed 7   # renders one
Options: --voxel-mm 2 --truncation-mm 6 --repeats 3 --profile release|dev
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
    cmd = [str(binary), "render-scene", "--class", args.cls, "--instance", str(args.instance),
           "--seed", str(args.seed), "--out", str(out)]
    result = subprocess.run(cmd, capture_output=True, text=True)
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


def time_open3d(frames, voxel_m, trunc_m, repeats):
    import open3d as o3d

    per_frame, extract, vertices = [], [], 0
    for _ in range(repeats):
        volume = o3d.pipelines.integration.ScalableTSDFVolume(
            voxel_length=voxel_m, sdf_trunc=trunc_m,
            color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor)
        start = time.perf_counter()
        for rgbd, intrinsic, extrinsic in frames:
            volume.integrate(rgbd, intrinsic, extrinsic)
        per_frame.append((time.perf_counter() - start) * 1000 / len(frames))
        start = time.perf_counter()
        mesh = volume.extract_triangle_mesh()
        extract.append((time.perf_counter() - start) * 1000)
        vertices = len(mesh.vertices)
    return statistics.median(per_frame), statistics.median(extract), vertices


def time_keygrasp(binary, capture_dir, voxel_mm, trunc_mm, repeats):
    runs = []
    for _ in range(repeats):
        out = subprocess.run(
            [str(binary), "reconstruct", "--capture", str(capture_dir), "--voxel-mm", str(voxel_mm),
             "--truncation-mm", str(trunc_mm), "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"keygrasp reconstruct failed:\n{out.stderr}")
        runs.append(json.loads(out.stdout))
    return (statistics.median(r["integrate_ms_per_frame"] for r in runs),
            statistics.median(r["extract_ms"] for r in runs), runs[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--capture", type=Path)
    parser.add_argument("--class", dest="cls", default="cup")
    parser.add_argument("--instance", type=int, default=1)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--voxel-mm", type=float, default=2.0)
    parser.add_argument("--truncation-mm", type=float)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", choices=["release", "dev"], default="release")
    parser.add_argument("--binary", type=Path,
                        help="use this keygrasp binary instead of building one")
    args = parser.parse_args()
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
    o3d_frame, o3d_extract, o3d_vertices = time_open3d(
        frames, args.voxel_mm / 1000, trunc_mm / 1000, args.repeats)
    kg_frame, kg_extract, report = time_keygrasp(
        binary, capture, args.voxel_mm, trunc_mm, args.repeats)
    import open3d as o3d

    print(f"capture {capture}: {len(frames)} frames, voxel {args.voxel_mm} mm, "
          f"truncation {trunc_mm} mm, median of {args.repeats}, keygrasp {args.binary or args.profile + ' build'}, "
          f"Open3D {o3d.__version__}, {os.cpu_count()} cores")
    print(f"{'':34}{'keygrasp':>12}{'Open3D':>12}{'ratio':>10}")
    print(f"{'integrate, ms per frame':34}{kg_frame:12.1f}{o3d_frame:12.1f}{o3d_frame / kg_frame:9.1f}x")
    print(f"{'extract, ms':34}{kg_extract:12.1f}{o3d_extract:12.1f}{o3d_extract / kg_extract:9.1f}x")
    print(f"keygrasp: {report['points']} surface points, {report['mesh_triangles']} triangles, "
          f"{report['blocks']} blocks; Open3D: {o3d_vertices} mesh vertices")
    if "chamfer_mm" in report:
        print(f"keygrasp chamfer {report['chamfer_mm']:.3f} mm "
              f"(accuracy {report['accuracy_mm']:.3f}, completeness {report['completeness_mm']:.3f})")
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
