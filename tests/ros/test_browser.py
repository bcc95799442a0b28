"""A real browser on the served web viewer: ``fountain_bridge`` with ``rerun:=serve`` starts the Rerun
server on 127.0.0.1, headless Chromium (Debian's ``chromium``, driven by Playwright; installed by
``launch_scripts/install_browser`` if missing) opens the printed URL, and the screenshot must show
the fountain's points in the 3D view in the colormap's colours.

Requests to anything but 127.0.0.1 are blocked in the page. The screenshot is saved in the test's
tmp dir, and also as ``docs/images/web_viewer.png`` when FOUNTAIN_SAVE_SCREENSHOTS=1.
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

from fountain_sim.ros.bridge_node import COLORMAP

from .conftest import free_port, listening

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


def test_web_viewer_shows_the_fountain_points(chromium, start_bridge, start_publisher, tmp_path):
    from playwright.sync_api import sync_playwright

    grpc_port, web_port = free_port(), free_port()
    bridge = start_bridge("-p", "rerun:=serve", "-p", f"serve.grpc_port:={grpc_port}",
                          "-p", f"serve.web_port:={web_port}")
    start_publisher(5000, rate=5.0)  # light enough for a software-rendered viewer on a busy machine
    assert bridge.wait_for_log("web viewer: http://127.0.0.1:", timeout=60), bridge.log()
    url = re.search(r"web viewer: (\S+)", bridge.log()).group(1)
    assert urllib.parse.urlsplit(url).hostname == "127.0.0.1"
    assert bridge.wait_for_log("receiving clouds", timeout=60), bridge.log()

    shot = tmp_path / "web_viewer.png"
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
            deadline = time.monotonic() + 150  # the wasm viewer and the software rasteriser take a while
            found = np.array([])
            while time.monotonic() < deadline:
                time.sleep(3)
                page.screenshot(path=str(shot), timeout=90_000)
                image = np.asarray(Image.open(shot).convert("RGB"))
                view = image[:, : int(0.55 * image.shape[1])]  # the 3D view is the left 3/5 of the viewport
                levels = colormap_pixels(view)
                found = levels[levels >= 0]
                if len(found) > 1500 and (found < 100).sum() > 200 and (found > 155).sum() > 200:
                    break
        finally:
            browser.close()

    if os.environ.get("FOUNTAIN_SAVE_SCREENSHOTS") == "1":
        (ROOT / "docs" / "images").mkdir(parents=True, exist_ok=True)
        (ROOT / "docs" / "images" / "web_viewer.png").write_bytes(shot.read_bytes())
    # The points are drawn in the map's colours, slow (dark) and fast (bright) ones both.
    assert len(found) > 1500, f"{len(found)} colormap pixels in the 3D view; screenshot {shot}"
    assert (found < 100).sum() > 200 and (found > 155).sum() > 200, f"levels {np.bincount(found // 32)}; {shot}"

    assert bridge.stop() == 0, bridge.log_path.read_text()
    deadline = time.monotonic() + 10
    while listening(web_port) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not listening(web_port) and not listening(grpc_port)  # the served viewer went with the bridge
    print("requests blocked (not 127.0.0.1):", sorted(set(blocked)))
