"""A real browser for the tests of the live view: Debian's headless Chromium, driven over
the DevTools protocol (a WebSocket; the `websockets` package comes with MuJoCo's viewer).

    with Browser() as b:             # pytest.skip()s, saying so, where no Chromium exists
        b.open("http://127.0.0.1:8080/")
        png = b.screenshot()          # PNG bytes of what the page shows now

`--screenshot` alone takes its picture at the page's load event, before the viewer's
WebAssembly has drawn anything; the DevTools protocol takes it when asked. WebGL is
rendered in software (SwiftShader): no GPU or display needed.
"""

from __future__ import annotations

import base64
import io
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

#: The browsers tried, in order (Debian's package installs `chromium`).
NAMES = ("chromium", "chromium-browser", "google-chrome")
FLAGS = (
    "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-gpu", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--remote-debugging-address=127.0.0.1",
    "--remote-debugging-port=0",
)  # fmt: skip


def chromium() -> str | None:
    """The path of a Chromium on this machine, or None."""
    for name in NAMES:
        if path := shutil.which(name):
            return path
    return None


def chromium_or_skip() -> str:
    path = chromium()
    if path is None:
        pytest.skip(
            f"no Chromium on this machine (none of {', '.join(NAMES)} on PATH; "
            "apt-get install chromium): the live view cannot be tested in a real browser"
        )
    return path


class Browser:
    """One headless Chromium with one page (a context manager)."""

    def __init__(self, width: int = 800, height: int = 600, timeout: float = 60.0):
        from websockets.sync.client import connect

        self._profile = tempfile.mkdtemp(prefix="rlsnac-chromium-")
        self.proc = subprocess.Popen(
            [chromium_or_skip(), *FLAGS, f"--user-data-dir={self._profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        active = Path(self._profile) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout
        while not (active.is_file() and len(active.read_text().split()) >= 2):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise AssertionError("Chromium did not open its DevTools port")
            time.sleep(0.1)
        port = active.read_text().split()[0]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            pages = [t for t in json.load(r) if t["type"] == "page"]
        self._ctx = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=30)
        self._ws = self._ctx.__enter__()
        self._id = 0

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._ws.recv(timeout=120))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise AssertionError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def open(self, url: str) -> None:
        self.call("Page.enable")
        self.call("Page.navigate", url=url)

    def screenshot(self, timeout: float = 60.0) -> bytes:
        """What the page shows now (while it loads or reloads itself, once it can)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
            except AssertionError:  # "Not attached to an active page": mid-(re)load
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)

    def close(self) -> None:
        if getattr(self, "_ws", None) is not None:
            self._ctx.__exit__(None, None, None)
            self._ws = None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def pixels(png: bytes) -> np.ndarray:
    """The (H, W, 3) uint8 pixels of a PNG."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def robot_pixels(img: np.ndarray) -> np.ndarray:
    """(H, W) bool: the crawler's colours (its orange body, blue arm, red tip), not the
    blue-grey floor and sky or the grey/white UI."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    orange = (r > 150) & (r - b > 60) & (g > 80)
    red = (r > 180) & (r - g > 90) & (r - b > 80)
    arm = (b > 170) & (b - r > 70) & (g > 120)  # the light-blue links, brighter than the floor
    return orange | red | arm
