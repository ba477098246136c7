"""Time from ``mrfetch view SESSION`` to the first frame in a browser, against viser's
own floor: the same browser loading a viser server with an empty scene.

    PYTHONPATH=. python bench/bench_view_first_frame.py SESSION [--port 8765]

Chromium (Debian's, headless, SwiftShader WebGL) is started first and is not timed.
Then the command is started; the browser reloads the URL until the page's belief panel
is there and the 3D canvas has a non-white pixel in most of its rows: the first frame.
Prints: when the command said it was serving, the first frame, the baseline's first
frame (an empty viser scene, page load to first drawn canvas), and their ratio.
Needs the 'view' extra, selenium and /usr/bin/chromium with /usr/bin/chromedriver.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np
import viser
from selenium import webdriver
from selenium.common.exceptions import StaleElementReferenceException
from selenium.webdriver.chrome.service import Service

from bench.measure import load

FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1000,700")


def _browser(profile: str):
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={profile}")
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def _panel_rows(driver) -> list[str]:
    texts = []
    for e in driver.find_elements("css selector", "tr"):
        try:
            texts.append(e.text)
        except StaleElementReferenceException:  # the panel redrew the row while it was read
            pass
    return texts


def _drawn(driver, need_panel: bool) -> bool:
    if need_panel and not [t for t in _panel_rows(driver) if t.startswith("1 ")]:
        return False
    img = cv2.imdecode(np.frombuffer(driver.get_screenshot_as_png(), np.uint8), cv2.IMREAD_COLOR)
    canvas = img[160:660, 0:600]
    return np.count_nonzero(np.any(canvas < 235, axis=-1)) > 0.05 * canvas.shape[0] * canvas.shape[1]


def _first_frame(driver, url: str, t0: float, need_panel: bool, timeout: float = 300.0) -> float:
    loaded = False
    while time.perf_counter() - t0 < timeout:
        if not loaded:
            try:
                driver.get(url)
                loaded = "Viser" in driver.title
            except Exception:  # noqa: BLE001 (connection refused until the server is up)
                time.sleep(0.2)
                continue
        if loaded and _drawn(driver, need_panel):
            return time.perf_counter() - t0
        time.sleep(0.1)
    raise RuntimeError(f"no frame within {timeout} s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", help="a mrfetch demo folder or a dataset folder")
    ap.add_argument("--port", type=int, default=8765)
    ap.add_argument("args", nargs="*", help="more mrfetch view arguments")
    args = ap.parse_args(argv)
    print(f"load average {load()} at the start")
    with tempfile.TemporaryDirectory() as profile:
        driver = _browser(profile)
        try:
            # Baseline: viser's floor, an empty scene on its bundled client.
            server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
            server.scene.add_box("/box", color=(200, 30, 30), dimensions=(0.5, 0.5, 0.5))
            server.initial_camera.position, server.initial_camera.look_at = (1.0, -1.0, 0.8), (0, 0, 0)
            t0 = time.perf_counter()
            base = _first_frame(driver, f"http://127.0.0.1:{server.get_port()}", t0, need_panel=False)
            server.stop()
            driver.get("about:blank")
            t0 = time.perf_counter()
            cmd = subprocess.Popen([sys.executable, "-m", "demo.cli", "view", args.session, "--port",
                                    str(args.port), *args.args], stdout=subprocess.PIPE, text=True)
            try:
                first = _first_frame(driver, f"http://127.0.0.1:{args.port}", t0, need_panel=True)
            finally:
                cmd.terminate()
                out, _ = cmd.communicate(timeout=30)
        finally:
            driver.quit()
    served = [line for line in out.splitlines() if "serving http" in line]
    print(out.strip())
    print(f"mrfetch view -> first frame: {first:.1f} s ({served[0].split('(')[1].split(')')[0] if served else '?'} "
          f"until it served); viser's empty scene: {base:.1f} s; ratio {first / base:.1f}x")
    print(f"load average {load()} at the end")


if __name__ == "__main__":
    main()
