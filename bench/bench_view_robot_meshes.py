"""The Panda's meshes and the browser's first frame: the view's page (the synthetic request
of tests/demo/view_feed.py) with the Panda as pybullet_data's files have it (39 meshes,
each with its own 1024x1024 texture) against the Panda with vertex colours
(``demo.view.scene.load_panda_urdf``, what the view shows) and without the robot,
alternately in one headless Chromium (SwiftShader WebGL), against viser's empty scene.

    PYTHONPATH=. python bench/bench_view_robot_meshes.py [--rounds 2]

Each figure is page load to the first frame (the belief panel there, the canvas drawn;
bench/bench_view_first_frame.py's test).  The empty scene is loaded first, in the cold
browser (its JavaScript compiled for the first time), then again: the second, warm, is
the baseline.  Prints every figure with the load average, then the medians and their ratios
to the empty scene.  Needs the 'view' extra, selenium and /usr/bin/chromium with
/usr/bin/chromedriver.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import viser

from bench.bench_view_first_frame import _browser, _first_frame
from bench.measure import load
from demo.view.scene import ViewerPage, load_panda_urdf
from tests.demo import view_feed

VARIANTS = ("textured", "vertex colours", "no robot")


def _server(variant: str, timeline):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    if variant == "empty":
        server.scene.add_box("/box", color=(200, 30, 30), dimensions=(0.5, 0.5, 0.5))
        server.initial_camera.position, server.initial_camera.look_at = (1.0, -1.0, 0.8), (0, 0, 0)
        return server, None
    urdf = load_panda_urdf(textures=True) if variant == "textured" else None
    return server, ViewerPage(server, timeline, robot=variant != "no robot", urdf=urdf)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=400.0, help="seconds a page may take (then it counts as that)")
    args = ap.parse_args(argv)
    timeline = view_feed.timeline(view_feed.plans())
    times: dict[str, list[float]] = {v: [] for v in ("empty", *VARIANTS)}
    print(f"load average {load()} at the start")
    with tempfile.TemporaryDirectory() as profile:
        driver = _browser(profile)
        try:
            for variant in ("empty", "empty", *VARIANTS * args.rounds):  # the first, cold, is not the baseline
                server, page = _server(variant, timeline)
                driver.get("about:blank")
                t0 = time.perf_counter()
                try:
                    t = _first_frame(driver, f"http://127.0.0.1:{server.get_port()}", t0,
                                     need_panel=page is not None, timeout=args.timeout)
                except RuntimeError:
                    t = float("inf")
                times[variant].append(t)
                print(f"{variant}: {t:.1f} s (load {load()})", flush=True)
                if page is not None:
                    page.close()
                server.stop()
        finally:
            driver.quit()
    base = times["empty"][-1]  # the empty scene in the warm browser
    for v in VARIANTS:
        m = statistics.median(times[v])
        print(f"{v}: median {m:.1f} s, ratio to the empty scene {m / base:.2f}x")
    print(f"load average {load()} at the end")


if __name__ == "__main__":
    main()
