"""A real browser on the served web viewer: ``fountain_bridge`` with ``rerun:=serve`` starts the Rerun
server on 127.0.0.1, headless Chromium (Debian's ``chromium``, driven by Playwright; installed by
``launch_scripts/install_browser`` if missing) opens the printed URL, and the screenshot must show
the fountain's points in the 3D view in the colormap's colours; with ``surface:=true`` on the real
fountain (``fountain_sim`` node, paused once its jet is up), the water surface in its own colour too.

Requests to anything but 127.0.0.1 are blocked in the page. The screenshots are saved in the test's
tmp dir, and also as ``docs/images/web_viewer.png`` and ``docs/images/fountain_surface.png`` when
FOUNTAIN_SAVE_SCREENSHOTS=1.
"""
from __future__ import annotations

import os
import re
import subprocess
import time
import urllib.parse
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from rosgraph_msgs.msg import Clock

from fountain_sim.ros import CLOCK_TOPIC, SIM_NODE_NAME
from fountain_sim.ros.bridge_node import COLORMAP, WATER_RGBA

from .conftest import free_port, listening
from .test_bridge import start_sim, wait_for_match  # noqa: F401 (start_sim: a fixture)

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM_FLAGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--no-first-run"]
VIEWPORT = {"width": 1280, "height": 720}


@pytest.fixture(scope="session")
def chromium() -> str:
    done = subprocess.run([str(ROOT / "launch_scripts" / "install_browser")], capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1]


def colormap_pixels(image: np.ndarray, tolerance: float = 18.0) -> np.ndarray:
    """For each pixel, the colormap level (0..255) of the nearest colormap colour, or -1 if none is
    within ``tolerance`` (RGB distance). Greys (UI, background, geometry) never match: every colour
    of the map is far from grey."""
    rgb = image[..., :3].reshape(-1, 3).astype(np.float32)
    table = COLORMAP.astype(np.float32)
    best = np.full(len(rgb), -1)
    best_d = np.full(len(rgb), tolerance)
    for level, colour in enumerate(table):
        d = np.linalg.norm(rgb - colour, axis=1)
        closer = d < best_d
        best[closer], best_d[closer] = level, d[closer]
    return best.reshape(image.shape[:2])


def water_pixels(image: np.ndarray) -> np.ndarray:
    """Mask of the pixels in the surface's colour, however lit: shading scales the albedo, which keeps
    hue and saturation. No colormap colour qualifies (viridis is saturated), nor any grey."""
    def hue_saturation(rgb):
        rgb = rgb.astype(np.float32)
        hi, lo = rgb.max(axis=-1), rgb.min(axis=-1)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        hue = np.degrees(np.arctan2(np.sqrt(3.0) * (g - b), 2.0 * r - g - b)) % 360.0
        return hue, (hi - lo) / np.maximum(hi, 1.0), hi

    water_hue, water_saturation, _ = hue_saturation(np.array(WATER_RGBA[:3]))
    hue, saturation, value = hue_saturation(image[..., :3])
    return (abs(hue - water_hue) < 12.0) & (abs(saturation - water_saturation) < 0.1) & (value > 60)


def browse(chromium: str, url: str, shot: Path, looks_right, timeout_s: float = 150.0) -> list[str]:
    """Open ``url`` in headless Chromium (nothing but 127.0.0.1 reachable) and screenshot the page into
    ``shot`` every 3 s until ``looks_right(image)`` or ``timeout_s``; returns the blocked requests."""
    from playwright.sync_api import sync_playwright

    blocked: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)

            def only_local(route):
                host = urllib.parse.urlsplit(route.request.url).hostname
                if host in ("127.0.0.1", "localhost") or route.request.url.startswith(("data:", "blob:")):
                    route.continue_()
                else:
                    blocked.append(route.request.url)
                    route.abort()

            page.route("**/*", only_local)
            page.goto(url)
            deadline = time.monotonic() + timeout_s  # the wasm viewer and the software rasteriser take a while
            while time.monotonic() < deadline:
                time.sleep(3)
                taken = time.monotonic()
                page.screenshot(path=str(shot), timeout=90_000)
                done = looks_right(np.asarray(Image.open(shot).convert("RGB")))
                print(f"screenshot {timeout_s - (deadline - taken):.0f} s in, taking {time.monotonic() - taken:.1f} s:"
                      f" {'as wanted' if done else 'not yet'}", flush=True)  # shown when the test fails
                if done:
                    break
        finally:
            browser.close()
    if os.environ.get("FOUNTAIN_SAVE_SCREENSHOTS") == "1":
        (ROOT / "docs" / "images").mkdir(parents=True, exist_ok=True)
        (ROOT / "docs" / "images" / shot.name).write_bytes(shot.read_bytes())
    return blocked


def served(start_bridge, *ros_args: str):
    """fountain_bridge serving the web viewer on free ports: (bridge, url, grpc_port, web_port)."""
    grpc_port, web_port = free_port(), free_port()
    bridge = start_bridge("-p", "rerun:=serve", "-p", f"serve.grpc_port:={grpc_port}",
                          "-p", f"serve.web_port:={web_port}", *ros_args)
    assert bridge.wait_for_log("web viewer: http://127.0.0.1:", timeout=60), bridge.log()
    url = re.search(r"web viewer: (\S+)", bridge.log()).group(1)
    assert urllib.parse.urlsplit(url).hostname == "127.0.0.1"
    return bridge, url, grpc_port, web_port


def view_of(image: np.ndarray) -> np.ndarray:
    return image[:, : int(0.55 * image.shape[1])]  # the 3D view is the left 3/5 of the viewport


def test_web_viewer_shows_the_fountain_points(chromium, start_bridge, start_publisher, tmp_path):
    bridge, url, grpc_port, web_port = served(start_bridge)
    start_publisher(5000, rate=5.0)  # light enough for a software-rendered viewer on a busy machine
    assert bridge.wait_for_log("receiving clouds", timeout=60), bridge.log()

    shot = tmp_path / "web_viewer.png"
    found = np.array([])

    def points_drawn(image):
        nonlocal found
        levels = colormap_pixels(view_of(image))
        found = levels[levels >= 0]
        return len(found) > 1500 and (found < 100).sum() > 200 and (found > 155).sum() > 200

    blocked = browse(chromium, url, shot, points_drawn)
    # The points are drawn in the map's colours, slow (dark) and fast (bright) ones both.
    assert len(found) > 1500, f"{len(found)} colormap pixels in the 3D view; screenshot {shot}"
    assert (found < 100).sum() > 200 and (found > 155).sum() > 200, f"levels {np.bincount(found // 32)}; {shot}"
    assert water_pixels(view_of(np.asarray(Image.open(shot).convert("RGB")))).sum() < 200  # no surface asked

    assert bridge.stop() == 0, bridge.log_path.read_text()
    deadline = time.monotonic() + 10
    while listening(web_port) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not listening(web_port) and not listening(grpc_port)  # the served viewer went with the bridge
    print("requests blocked (not 127.0.0.1):", sorted(set(blocked)))


@pytest.fixture
def surface_kernels_cached():
    """The surface's kernels in the compile cache, so that the bridge loads them at once, as on any run
    after a first: a fresh clone compiled them in the bridge for 22.7 s while clouds came."""
    from fountain_sim import surface

    surface.load_kernels()


def test_web_viewer_shows_the_water_surface_of_the_real_fountain(chromium, surface_kernels_cached, start_sim,
                                                                  start_bridge, ros, tmp_path):
    """The fountain runs until its jet is up and falling (3 s simulated), is paused through its parameter
    service, and only then shown. Paused, the node sends its cloud once a second and the bridge meshes
    that: the two cores are left to Chromium's software rasteriser, and the viewer has no backlog to take
    in (a bridge started with the simulation had sent it 36 s of history to catch up on). Left running
    on a 2-GHz two-core machine, the engine, the viewer and the rasteriser starved one another: the
    viewer lagged the data by over 80 s and the simulation crept at 0.04 x real time, so when the test
    gave up the view showed no surface yet, or only the first second's bare jet."""
    start_sim()
    clock = ros.collect(Clock, CLOCK_TOPIC)
    assert ros.spin_until(lambda: clock and clock[-1].clock.sec >= 3, timeout=300), "the simulation never reached 3 s"
    assert ros.set_param(SIM_NODE_NAME, "paused", "true").successful
    assert ros.set_param(SIM_NODE_NAME, "stats_rate", "1.0").successful  # less for the viewer to take in
    bridge, url, _, _ = served(start_bridge, "-p", "surface:=true", "-p", "surface_rate:=2.0",
                               "-p", "max_rate:=5.0")
    assert bridge.wait_for_log("receiving clouds", timeout=60), bridge.log()
    # The browser opens once the surface is logged. A fresh clone's bridge compiled the surface's kernels
    # for 22.7 s, and the viewer, opened meanwhile and drawing a frame every few seconds in software, was
    # still taking in the clouds logged before the first mesh when the test gave up (175 s behind).
    assert wait_for_match(bridge, r"surface meshes: [1-9]", timeout=180), bridge.log()

    shot = tmp_path / "fountain_surface.png"
    water, points = 0, 0
    # The camera frames the whole 3 m domain, so the basin's water covers only about 5,000 pixels of
    # the view, and spray drawn in front of it hides part of that (a fresh-clone run ended at 4,427
    # with the surface plainly drawn). Half the basin is asked for: still over ten times the most that
    # the points-only view may show (< 200, test_web_viewer_shows_the_fountain_points).
    water_wanted = 2500

    def surface_drawn(image):
        nonlocal water, points
        view = view_of(image)
        water, points = int(water_pixels(view).sum()), int((colormap_pixels(view) >= 0).sum())
        return water > water_wanted and points > 600  # the jet is up: the fountain, not just the basin

    blocked = browse(chromium, url, shot, surface_drawn, timeout_s=180)
    assert water > water_wanted, f"{water} water-coloured pixels in the 3D view; screenshot {shot}"
    assert points > 600, f"{points} colormap pixels (the spray) in the 3D view; screenshot {shot}"
    assert bridge.stop() == 0, bridge.log_path.read_text()
    print("requests blocked (not 127.0.0.1):", sorted(set(blocked)))
