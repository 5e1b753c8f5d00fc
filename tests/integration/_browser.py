"""Headless Chromium for the browser tests, driven over chromedriver's W3C WebDriver HTTP API (no selenium in
the install): Debian's ``chromium`` and ``chromium-driver`` (``make browser`` installs them; the tests that need
them are skipped where they are missing). Used by ``test_review.py`` (``berth review --web`` shows the map) and
``test_recording_render.py`` (the map is north up as Rerun draws it)."""
from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")

needs_browser = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER), reason="Debian's chromium and "
                                   "chromium-driver are not installed (make browser)")

ARGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--use-angle=swiftshader", "--enable-unsafe-swiftshader")
"""Chromium's flags here: no sandbox (root), Rerun's WebGL on SwiftShader, and no background connections (this
machine's closed network refuses them, many at a time; /work/.library/env/machines/python.md)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
        return True
    except OSError:
        return False


def wait_port(port: int, timeout: float = 30) -> None:
    deadline = time.monotonic() + timeout
    while not listening(port):
        assert time.monotonic() < deadline, f"nothing listens on 127.0.0.1:{port} after {timeout} s"
        time.sleep(0.2)


class Browser:
    """chromedriver on a free port and one headless Chromium session: ``get``, ``js``, ``screenshot``;
    a context manager that ends both."""

    def __init__(self, profile: Path, window: tuple[int, int] = (1280, 800)):
        self.port = free_port()
        self.driver = subprocess.Popen([CHROMEDRIVER, f"--port={self.port}"], stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL, start_new_session=True)
        self.session = None
        try:
            wait_port(self.port)
            caps = {"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
                "binary": CHROMIUM,
                "args": [*ARGS, f"--window-size={window[0]},{window[1]}", f"--user-data-dir={profile}"]}}}}
            self.session = self._call("POST", "/session", caps, timeout=120)["sessionId"]
        except BaseException:
            self.close()
            raise

    def _call(self, method: str, path: str, body: dict | None = None, timeout: float = 60):
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", method=method,
                                     data=None if body is None else json.dumps(body).encode(),
                                     headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return json.loads(r.read() or b"{}").get("value")
        except urllib.error.HTTPError as exc:
            raise AssertionError(f"webdriver {method} {path}: {exc.read()[:800]!r}") from None

    def get(self, url: str) -> None:
        self._call("POST", f"/session/{self.session}/url", {"url": url}, timeout=120)

    def js(self, script: str):
        return self._call("POST", f"/session/{self.session}/execute/sync", {"script": script, "args": []})

    def screenshot(self, path: Path) -> np.ndarray:
        """Write a screenshot to ``path`` and return it as an (h, w, 3) uint8 RGB array."""
        import matplotlib.image as mpimg

        path.write_bytes(base64.b64decode(self._call("GET", f"/session/{self.session}/screenshot")))
        return (mpimg.imread(path)[..., :3] * 255).round().astype(np.uint8)

    def close(self) -> None:
        if self.session:
            try:
                self._call("DELETE", f"/session/{self.session}", timeout=30)
            except (OSError, AssertionError):
                pass
            self.session = None
        if self.driver.poll() is None:
            os.killpg(self.driver.pid, signal.SIGTERM)
            self.driver.wait(10)

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
