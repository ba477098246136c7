"""The browser view in a real headless browser: Debian's Chromium, driven by selenium
through /usr/bin/chromedriver, software WebGL (SwiftShader).  ``mrfetch view`` of an ``interact --renders`` folder
serves the recorded request (its guesses, the "no" and the exclusion on the slider).
The page of a synthetic
request (tests/demo/view_feed.py: four blocks of four colours, a wrong guess and a
right one with real plans) loads; the screenshot's 3D canvas is not blank and shows
every block's colour; the belief panel names the top object; moving the slider (its
number box, as a person types) changes the robot's pose on screen; the live view fed
from another thread shows the newest belief; the static export opens from file://.

Set MRFETCH_VIEW_SCREENSHOTS=DIR to keep the screenshots (docs/view.md's come from here).
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.extras

viser = pytest.importorskip("viser")
pytest.importorskip("yourdfpy")
webdriver = pytest.importorskip("selenium.webdriver")
cv2 = pytest.importorskip("cv2")

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
    _WHY = ("needs Debian's chromium and chromium-driver (/usr/bin/chromium, /usr/bin/chromedriver): "
            "apt-get install -y chromium chromium-driver")
    if os.environ.get("MRFETCH_TEST_BROWSER") == "1":  # .ci/run: the browser must be there
        raise RuntimeError(f"MRFETCH_TEST_BROWSER=1, but the browser tests {_WHY}")
    pytest.skip(_WHY, allow_module_level=True)

from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.common.exceptions import StaleElementReferenceException  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402

from demo.cli.main import main  # noqa: E402
from demo.participants.simulate import simulate_to  # noqa: E402
from demo.participants.simulation_config import SimulationConfig  # noqa: E402
from demo.view.export import export_html  # noqa: E402
from demo.view.live import LiveView  # noqa: E402
from demo.view.scene import ViewerPage  # noqa: E402
from robot_assets import catalog  # noqa: E402
from fusion.data.reader import read_dataset  # noqa: E402
from tests.demo import view_feed  # noqa: E402
from tests.demo.scripted_people import REPLAY_ENV  # noqa: E402

# Headless, offline, no GPU: WebGL through SwiftShader (ANGLE), which Chromium only
# allows for WebGL with --enable-unsafe-swiftshader.
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1000,700")
LOAD_TIMEOUT_S = 120  # a loaded 2-core machine takes tens of seconds to bring the page up
# The 3D view's part of the screenshot: left of the panel, below the software-WebGL notice.
CANVAS = (slice(160, 660), slice(0, 600))


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    keep = os.environ.get("MRFETCH_VIEW_SCREENSHOTS")
    path = Path(keep) if keep else tmp_path_factory.mktemp("view_shots")
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    driver.set_page_load_timeout(LOAD_TIMEOUT_S)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def plan_of():
    return view_feed.plans()


def screenshot(driver, path: Path) -> np.ndarray:
    png = driver.get_screenshot_as_png()
    path.write_bytes(png)
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


def settled(driver, path: Path, timeout: float = 20.0) -> np.ndarray:
    """A screenshot once two taken half a second apart agree (the scene has finished drawing)."""
    end = time.monotonic() + timeout
    last = screenshot(driver, path)
    while time.monotonic() < end:
        time.sleep(0.5)
        img = screenshot(driver, path)
        if np.array_equal(img[CANVAS], last[CANVAS]):
            return img
        last = img
    return last


def wait_for(driver, condition, timeout: float = LOAD_TIMEOUT_S, what: str = ""):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")


def belief_rows(driver) -> list[str]:
    """The panel's table rows; [] while the page redraws them (wait_for asks again)."""
    try:
        return [e.text for e in driver.find_elements("css selector", "tr")]
    except StaleElementReferenceException:  # a row replaced between finding and reading it
        return []


def colour_pixels(img: np.ndarray, colour: str) -> int:
    """Pixels of the canvas whose hue is the catalogue colour's (shaded: any brightness)."""
    r, g, b, _ = catalog.RGBA[colour]
    ref = cv2.cvtColor(np.uint8([[[round(255 * b), round(255 * g), round(255 * r)]]]), cv2.COLOR_BGR2HSV)[0, 0].astype(int)
    hsv = cv2.cvtColor(img[CANVAS], cv2.COLOR_BGR2HSV).astype(int)
    dh = np.abs(hsv[..., 0] - ref[0])
    dh = np.minimum(dh, 180 - dh)
    return int(np.count_nonzero((dh <= 5) & (hsv[..., 1] > 110) & (hsv[..., 2] > 50)))


def assert_scene_drawn(img: np.ndarray, objects=view_feed.OBJECTS) -> None:
    canvas = img[CANVAS]
    non_white = np.count_nonzero(np.any(canvas < 235, axis=-1))
    assert non_white > 0.05 * canvas.shape[0] * canvas.shape[1], "the 3D canvas is blank"
    counts = {c: colour_pixels(img, c) for c in sorted({o["colour"] for o in objects})}
    assert min(counts.values()) >= 20, f"a block colour is missing from the canvas: {counts}"


def _drawn(img: np.ndarray) -> bool:
    try:
        assert_scene_drawn(img)
        return True
    except AssertionError:
        return False


def click_slider_at(driver, t: float, t_min: float, t_max: float) -> None:
    """Clicks the time slider's track where request time ``t`` lies, as a person would."""
    track = wait_for(driver, lambda: driver.find_elements("css selector", ".mantine-Slider-track"),
                     what="the time slider")[0]
    width = track.size["width"]
    dx = (t - t_min) / (t_max - t_min) * width - width / 2  # offsets are from the element's centre
    ActionChains(driver).move_to_element_with_offset(track, int(round(dx)), 0).click().perform()


@pytest.fixture(scope="module")
def replay_page(plan_of):
    tl = view_feed.timeline(plan_of)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    page = ViewerPage(server, tl)
    yield server, page, tl
    page.close()
    server.stop()


def test_the_page_shows_the_scene_the_belief_and_the_robot_moves_with_the_slider(browser, replay_page, shots):
    server, page, tl = replay_page
    right = tl.guesses[1]
    t0 = right.motion_start_t + 0.2  # both moments in the same row: only the arm moves between them
    t1 = right.motion_start_t + 0.9 * right.duration_s
    assert tl.row_index(t0) == tl.row_index(t1)
    page.show(t0)
    top = tl.top(tl.frame(t0).belief, 1)[0][0]
    browser.get(f"http://127.0.0.1:{server.get_port()}")
    rows = wait_for(browser, lambda: [r for r in belief_rows(browser) if r.startswith("1 ")],
                    what="the belief panel")
    assert rows[0].split()[1] == top == view_feed.TARGET
    before = settled(browser, shots / "view_replay.png")
    assert_scene_drawn(before)
    click_slider_at(browser, t1, float(page.slider.min), float(page.slider.max))
    wait_for(browser, lambda: page.t > t0 + 0.3, timeout=30, what="the page to follow the slider")
    assert tl.row_index(page.t) == tl.row_index(t0) and page.t < right.answer_t, page.t  # the same row
    after = settled(browser, shots / "view_replay_moved.png")
    changed = np.count_nonzero(np.abs(after[CANVAS].astype(int) - before[CANVAS].astype(int)).max(axis=-1) > 40)
    assert changed > 2000, f"moving the slider changed only {changed} pixels of the 3D view: the robot did not move"


def test_the_live_view_shows_the_newest_belief(browser, plan_of, shots):
    view = LiveView(view_feed.OBJECTS, participant_id="p00", port=0, title="live (synthetic feed)").start()
    try:
        upto = view_feed.RIGHT_T + 0.5
        feeder = threading.Thread(target=view_feed.feed, args=(view, plan_of, upto))
        feeder.start()  # another thread, as the live loop's
        feeder.join()
        state = view.wait_idle(60)
        assert state is not None and state["rejected"] == 0
        rows, beliefs = view_feed.rows_and_beliefs()
        fed = [b for r, b in zip(rows, beliefs) if r["t"] <= upto]
        expected = view_feed.IDS[int(np.argmax(fed[-1]))]
        assert state["top"] == expected and state["t"] == state["end_t"]  # it follows the newest moment
        browser.get(view.url)
        rows = wait_for(browser, lambda: [r for r in belief_rows(browser) if r.startswith("1 ")],
                        what="the live belief panel")
        assert rows[0].split()[1] == expected
        assert f"t = {state['end_t']:.2f} s" in browser.find_element("tag name", "body").text
        assert_scene_drawn(settled(browser, shots / "view_live.png"))
    finally:
        view.close()


def test_the_static_export_opens_without_a_server(browser, plan_of, shots, tmp_path):
    tl = view_feed.timeline(plan_of)
    path = export_html(tl, tmp_path / "export", fps=4)
    browser.get(path.as_uri())
    wait_for(browser, lambda: browser.find_elements("css selector", "canvas"), what="the exported page's canvas")
    # The recording plays (and loops) on its own, so the page never settles: look after a while.
    wait_for(browser, lambda: _drawn(screenshot(browser, shots / "view_export.png")), timeout=60,
             what="the exported scene to be drawn")
    assert_scene_drawn(screenshot(browser, shots / "view_export.png"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.filterwarnings("ignore::fusion.filter.calibration.CalibrationFallbackWarning")  # a scripted person
def test_mrfetch_view_serves_an_interact_renders_folder(browser, shots, tmp_path):
    """``mrfetch interact --renders DIR`` (a scripted person: a wrong guess, "no", then the
    right one) and ``mrfetch view DIR`` as a person runs them: the page shows the
    recorded request, its guesses and the exclusion at the "no" on the slider."""
    folder = simulate_to(tmp_path / "ds", SimulationConfig(participants=3, requests=4), seed=1)
    renders = tmp_path / "renders"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(REPLAY_ENV, str(folder))
        assert main(["interact", str(folder), "--participants", "1", "--requests", "1", "--quiet", "--models", "bf",
                     "--person-model", "tests.demo.scripted_people:scripted", "--renders", str(renders),
                     "--no-cache"]) == 0
    summary = json.loads((renders / "bf" / "p01" / "summary.json").read_text())
    attempts = summary["requests"][0]["attempts"]
    assert [a["heard"] for a in attempts[:2]] == ["no", "yes"]  # the script: wrong, then right
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "demo.cli", "view", str(renders), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out = []
        end = time.monotonic() + LOAD_TIMEOUT_S
        while time.monotonic() < end:
            line = proc.stdout.readline()
            if not line:
                break
            out.append(line)
            if "serving http://" in line:
                break
        assert any("serving http://" in line for line in out), "".join(out)
        browser.get(f"http://127.0.0.1:{port}")
        rows = wait_for(browser, lambda: [r for r in belief_rows(browser) if r.startswith("1 ")],
                        what="the belief panel")
        assert rows[0].split()[1] == attempts[0]["object_id"]  # shown first: the first guess, its object on top
        body = browser.find_element("tag name", "body").text
        wrong = attempts[0]["object_id"]
        assert f"1: {wrong} (forced)" in body or f"1: {wrong} (voluntary)" in body
        assert f"no · {wrong} excluded" in body  # the exclusion at the "no" the robot heard
        tab = read_dataset(folder).objects_of("p01")
        assert_scene_drawn(settled(browser, shots / "view_interact.png"), [dict(tab.row(i)) for i in range(len(tab))])
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()
