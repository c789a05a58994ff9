#!/usr/bin/env python3
"""Streams a keygrasp-capture/1 directory to a keygrasp server and prints the grasps.

    ./setup.sh                      # once: venv + stubs
    /tmp/kg-py-venv/bin/python client.py --capture DIR --task pour [--server localhost:50051]
    ... --report held,task_met      # after the robot executed grasp --rank (default 1)

Without --report nothing is reported: the client cannot know what happened to a grasp it did
not execute, and an invented success would teach the server something false.

The capture format is the one `keygrasp render-scene` writes: capture.json with 16-bit depth
PNGs (value x depth_scale = metres), optional 8-bit masks and colour, intrinsics, the camera
pose world_from_camera and 2-D keypoints per frame.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "gen"))

import grpc  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from keygrasp.v1 import keygrasp_pb2 as pb  # noqa: E402
from keygrasp.v1 import keygrasp_pb2_grpc as pb_grpc  # noqa: E402


def pose(p):
    t, q = p["translation"], p["rotation_xyzw"]
    return pb.Pose(
        translation=pb.Vector3(x=t[0], y=t[1], z=t[2]),
        rotation=pb.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def load_frames(capture_dir, doc):
    """Yields wire frames, reading each image only when the stream asks for it."""
    scale = float(doc.get("depth_scale", 0.001))
    for f in doc["frames"]:
        k = f["intrinsics"]
        depth = np.asarray(Image.open(os.path.join(capture_dir, f["depth"])), dtype=np.uint16)
        if depth.shape != (k["height"], k["width"]):
            raise SystemExit(f"{f['depth']}: {depth.shape} does not match the intrinsics")
        frame = pb.Frame(
            intrinsics=pb.Intrinsics(**{n: k[n] for n in ("width", "height", "fx", "fy", "cx", "cy")}),
            depth=pb.DepthImage(u16_le=depth.astype("<u2").tobytes(), depth_scale=scale),
            world_from_camera=pose(f["world_from_camera"]),
            keypoints_2d=[
                pb.Keypoint2d(name=kp["name"], u=kp["u"], v=kp["v"], confidence=kp.get("confidence", 1.0))
                for kp in f.get("keypoints_2d", [])
            ],
        )
        if f.get("mask"):
            mask = np.asarray(Image.open(os.path.join(capture_dir, f["mask"])).convert("L"))
            frame.mask.object = (mask != 0).astype(np.uint8).tobytes()
        if f.get("color"):
            rgb = np.asarray(Image.open(os.path.join(capture_dir, f["color"])).convert("RGB"))
            frame.color.rgb8 = rgb.tobytes()
        yield frame


def parse_report(text):
    """`held[,task_met|,task_failed]` or `dropped` -> (held, task_met)."""
    words = [w.strip() for w in text.split(",") if w.strip()]
    allowed = {"held", "dropped", "task_met", "task_failed"}
    unknown = [w for w in words if w not in allowed]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown word(s) {unknown}; use {sorted(allowed)}")
    if ("held" in words) == ("dropped" in words):
        raise argparse.ArgumentTypeError("say exactly one of held or dropped")
    if "task_met" in words and "task_failed" in words:
        raise argparse.ArgumentTypeError("task_met and task_failed contradict each other")
    held = "held" in words
    if "task_met" in words and not held:
        raise argparse.ArgumentTypeError("a dropped object cannot have met the task")
    return held, "task_met" in words


def print_calibration(c, indent="     "):
    """Where a probability comes from: the event it is of, the calibration's key and method,
    its samples, and for a task sequence each task's part (the product assumes the tasks
    succeed independently)."""
    # Servers before the `outcome` field give task grasps only: held and task met.
    outcome = c.outcome or "held_and_task_met"
    print(f"{indent}calibration {c.key} ({c.method}): P({outcome}) {c.probability:.3f} at score "
          f"{c.calibrated_score:.3f}; {c.sim_samples} simulated, {c.reported_samples} reported outcomes")
    for part in c.parts:
        print_calibration(part, indent + "  part ")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--server", default="localhost:50051")
    ap.add_argument("--capture", required=True, help="capture directory (capture.json)")
    ap.add_argument("--task", required=True,
                    help="e.g. handover, pour, tool_use; a comma-separated list (tool_use,handover) "
                         "plans one grasp for the task sequence")
    ap.add_argument("--baseline", action="store_true", help="P1+P2 only, uniform sampling")
    ap.add_argument("--max-grasps", type=int, default=5)
    ap.add_argument("--timeout", type=float, default=30.0, help="PlanGrasp deadline, seconds")
    ap.add_argument("--report", type=parse_report, metavar="WHAT",
                    help="what happened when the robot executed the grasp: held or dropped, "
                         "optionally with task_met or task_failed (e.g. held,task_met); "
                         "without it no outcome is reported")
    ap.add_argument("--rank", type=int, default=1, help="rank of the executed grasp (with --report)")
    ap.add_argument("--note", default="examples/python/client.py", help="note sent with --report")
    ap.add_argument("--propose", action="store_true",
                    help="with --report held,task_met: propose the grasp's contacts as an exemplar "
                         "(an admin approves it over REST, /v1/proposals)")
    args = ap.parse_args()

    with open(os.path.join(args.capture, "capture.json")) as fh:
        doc = json.load(fh)
    channel = grpc.insecure_channel(
        args.server, options=[("grpc.max_send_message_length", 64 << 20), ("grpc.max_receive_message_length", 64 << 20)]
    )
    stub = pb_grpc.GraspPlannerStub(channel)

    open_req = pb.OpenSessionRequest(object_class=doc["object_class"])
    if doc.get("table"):
        n = doc["table"]["normal"]
        open_req.table.CopyFrom(pb.Plane(normal=pb.Vector3(x=n[0], y=n[1], z=n[2]), offset_m=doc["table"].get("offset", 0.0)))
    session = stub.OpenSession(open_req)
    sid = session.session_id
    print(f"session {sid} ({doc['object_class']}), limits: {session.limits.max_frames} frames")
    try:
        summary = stub.StreamFrames(pb.StreamFramesRequest(session_id=sid, frame=fr) for fr in load_frames(args.capture, doc))
        print(f"fused {summary.frames_accepted} frames: {summary.pixels_used} pixels, "
              f"{summary.block_count} blocks, {summary.memory_bytes / 1e6:.1f} MB")
        # Frames sent without a mask were segmented by the server (table plane, clusters).
        for s in summary.segmentations:
            n = s.table.plane.normal
            print(f"frame {s.frame_index}: no mask, took cluster {s.cluster} of {s.cluster_count} "
                  f"({s.pixel_count} px): {s.reason}; table normal ({n.x:+.3f}, {n.y:+.3f}, {n.z:+.3f}) "
                  f"offset {s.table.plane.offset_m:+.3f} m, rms {s.table.rms_m * 1e3:.1f} mm"
                  + (" (now the session's table)" if s.table.adopted else ""))
        mode = pb.PLAN_MODE_BASELINE if args.baseline else pb.PLAN_MODE_TASK_MODEL
        tasks = [t for t in args.task.split(",") if t]
        request = pb.PlanGraspRequest(session_id=sid, mode=mode, max_grasps=args.max_grasps)
        if len(tasks) == 1:
            request.task = tasks[0]
        else:
            request.tasks.extend(tasks)
        plan = stub.PlanGrasp(request, timeout=args.timeout)
        print(f"plan {plan.plan_id}: model {plan.model_id or 'baseline'} v{plan.model_version}, "
              + ", ".join(f"{k} {v:.1f} ms" for k, v in sorted(plan.timings_ms.items())))
        print("keypoints: " + ", ".join(
            f"{k.name} ({k.position.x:+.3f}, {k.position.y:+.3f}, {k.position.z:+.3f})" for k in plan.keypoints))
        print(f"{'rank':>4} {'total':>6} {'P1':>6} {'P2':>6} {'P3':>6} {'P(ok)':>6} {'width mm':>8}  tcp position (m)")
        for g in plan.grasps:
            t = g.world_from_tcp.translation
            print(f"{g.rank:>4} {g.score.total:6.3f} {g.score.p1:6.3f} {g.score.p2:6.3f} {g.score.p3:6.3f} "
                  f"{g.success_probability:6.3f} {g.width_m * 1000:8.1f}  ({t.x:+.3f}, {t.y:+.3f}, {t.z:+.3f})")
            if g.task_factors:
                print("     task factors: " + " · ".join(f"{f.task} {f.factor:.3f}" for f in g.task_factors))
            print_calibration(g.calibration)
        if plan.HasField("refusal"):
            print(f"refused ({plan.refusal.reason}): {plan.refusal.message}")
        if plan.HasField("not_task_suitable"):
            # Offered apart, never a task grasp: its probability is of holding only.
            g = plan.not_task_suitable
            c = g.calibration
            print(f"not task-suitable: total {g.score.total:.3f}, P3 {g.score.p3:.3f}; "
                  f"P({c.outcome or 'held'}) {g.success_probability:.3f} (does not suit the task)")
            print_calibration(c)
        if plan.HasField("conflict"):
            print(f"no grasp: {plan.conflict.message}")
        if args.report is None:
            print("no outcome reported (pass --report held,task_met or --report dropped after executing a grasp)")
        elif not plan.grasps:
            print("no grasp to report an outcome for", file=sys.stderr)
            return 1
        else:
            held, task_met = args.report
            out = stub.ReportOutcome(pb.ReportOutcomeRequest(
                session_id=sid, plan_id=plan.plan_id, grasp_rank=args.rank,
                held=held, task_met=task_met, note=args.note, synthetic=False,
                propose_exemplar=args.propose))
            print(f"reported grasp {args.rank}: held={held} task_met={task_met} "
                  f"({out.outcomes_recorded} in this session, stored as {out.outcome_id})")
            if out.proposal_id:
                print(f"proposed as exemplar {out.proposal_id}: approve with "
                      f"POST /v1/proposals/{out.proposal_id}/approve (admin token)")
    except grpc.RpcError as err:
        print(f"error: {err.code().name}: {err.details()}", file=sys.stderr)
        return 1
    finally:
        try:
            stub.CloseSession(pb.CloseSessionRequest(session_id=sid))
        except grpc.RpcError:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
