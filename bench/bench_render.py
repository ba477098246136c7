"""Speed of the mixed-reality preview (TinyRenderer, 640x480).

    PYTHONPATH=. python bench/bench_render.py [--repeats 15]

Times, for a 16-block scene with a planned pick:
- a preview PNG (scene, ghosts, markers and overlays, written to disk) from the
  first-person camera (a new head pose each time) and from the overview;
- a 30-frame clip written as MP4;
- the one-off set-up of a PreviewStage (its clients) and its first render.
Baseline, in the same process: one plain ``getCameraImage`` of the world's own
client at 640x480 (table, blocks and arm, nothing else).  Both wall-clock and
CPU (process) time are printed: on a shared machine wall time also counts other
processes; the load average is printed for that reason.
Targets (issue #7): preview <= 150 ms median, 30-frame clip <= 3 s.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet as p

from demo.participants.scene import make_scene
from planner import World, plan_pick
from planner import preview as pv


def _timed(fn, repeats: int) -> tuple[float, float]:
    wall, cpu = [], []
    for i in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn(i)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--clip-repeats", type=int, default=3)
    args = ap.parse_args()

    rows = make_scene(np.random.default_rng(0), "p00")
    world = World(rows)
    guess, target = rows[6]["object_id"], rows[3]["object_id"]
    plan = plan_pick(world, guess, seed=0)
    beliefs = {r["object_id"]: x for r, x in zip(rows, np.random.default_rng(1).dirichlet(np.full(16, 0.3)))}
    speech = "please give me the small green one"
    head0 = pv.nominal_head_pose((0.0, 0.0, 0.0))
    out = Path(tempfile.mkdtemp(prefix="bench-render-"))
    print(f"pybullet API {p.getAPIVersion()}, plan: plan_pick ({len(plan.waypoints)} waypoints), "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    cam = pv.make_camera("first_person", head_pose=head0)
    view, proj = cam.pybullet_matrices()

    def baseline(i):
        p.getCameraImage(640, 480, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=world.client)

    base_wall, base_cpu = _timed(baseline, args.repeats)
    print(f"baseline: one plain getCameraImage of the world, 640x480: {1e3 * base_wall:.1f} ms wall, "
          f"{1e3 * base_cpu:.1f} ms CPU")

    w0, c0 = time.perf_counter(), time.process_time()
    stage = pv.PreviewStage(world)
    pv.render_preview(stage, guess_id=guess, target_id=target, plan=plan, head_pose=head0)
    print(f"PreviewStage set-up and first render: {1e3 * (time.perf_counter() - w0):.0f} ms wall, "
          f"{1e3 * (time.process_time() - c0):.0f} ms CPU")

    def preview(camera):
        def run(i):
            xyz, roll, pitch, yaw = head0
            head = (xyz, 0.02 * np.sin(i), pitch + 0.01 * np.cos(i), yaw + 0.03 * np.sin(0.7 * i))
            img = pv.render_preview(stage, guess_id=guess, target_id=target, plan=plan, beliefs=beliefs,
                                    speech_text=speech, head_pose=head, camera=camera)
            pv.save_png(out / f"{camera}.png", img)
        return run

    for camera in pv.CAMERAS:
        wall, cpu = _timed(preview(camera), args.repeats)
        print(f"preview PNG {camera:12s} 640x480: {1e3 * wall:6.1f} ms wall, {1e3 * cpu:6.1f} ms CPU "
              f"(median of {args.repeats}; {wall / base_wall:.2f}x / {cpu / base_cpu:.2f}x the baseline)"
              f"  target <= 150 ms")

    def clip(i):
        pv.render_clip(stage, plan, out / "clip.mp4", frames=30, camera="overview", guess_id=guess,
                       target_id=target, head_pose=head0, speech_text=speech)

    wall, cpu = _timed(clip, args.clip_repeats)
    print(f"clip 30 frames 640x480 MP4: {wall:.2f} s wall, {cpu:.2f} s CPU (median of {args.clip_repeats}; "
          f"{wall / base_wall / 30:.2f}x / {cpu / base_cpu / 30:.2f}x the baseline per frame)  target <= 3 s")
    stage.close()
    world.close()


if __name__ == "__main__":
    main()
