"""The north-up map as Rerun draws it: a recording with the map frame (``log_map_frame``) and the default
blueprint, a red mark 40 m north of the origin and a blue one 40 m east, opened in Rerun's web viewer in headless
Chromium (driven over the WebDriver protocol by chromedriver, no selenium); in the screenshot the red mark is above
the origin's and the blue one to its right. Skipped without Debian's chromium and chromium-driver."""
from __future__ import annotations

import os
import subprocess
import time

import numpy as np
import pytest

from _browser import Browser, free_port, needs_browser, wait_port

pytestmark = [pytest.mark.integration, pytest.mark.slow,
              pytest.mark.serial]  # a browser with a software GPU on 2 cores: nothing beside it

RED, BLUE, GREEN = [255, 0, 0], [0, 0, 255], [0, 255, 0]


def centroid(img: np.ndarray, color) -> np.ndarray | None:
    """(column, row) mean of the pixels within 60 of ``color`` (RGB), or None."""
    near = np.abs(img[:, :, :3].astype(int) - np.asarray(color)).sum(axis=2) < 60
    rows, cols = np.nonzero(near)
    return np.array([cols.mean(), rows.mean()]) if len(rows) > 20 else None


@needs_browser
def test_north_is_up_and_east_right_in_the_viewer(tmp_path):
    import rerun as rr

    from messages.recording import APP_ID, default_blueprint, log_map_frame, rerun_cli

    rec = rr.RecordingStream(APP_ID, recording_id="render")
    path = tmp_path / "map.rrd"
    rec.save(path, default_blueprint=default_blueprint())
    log_map_frame(rec)
    rec.log("world/origin", rr.Points2D([[0.0, 0.0]], colors=[GREEN], radii=[3.0]), static=True)
    rec.log("world/north", rr.Points2D([[40.0, 0.0]], colors=[RED], radii=[3.0]), static=True)
    rec.log("world/east", rr.Points2D([[0.0, 40.0]], colors=[BLUE], radii=[3.0]), static=True)
    rec.flush()
    rec.disconnect()
    web, grpc = free_port(), free_port()
    viewer = subprocess.Popen([*rerun_cli(), "--web-viewer", "--web-viewer-port", str(web), "--port", str(grpc),
                               "--bind", "127.0.0.1", str(path)], stdout=open(tmp_path / "viewer.log", "w"),
                              stderr=subprocess.STDOUT, start_new_session=True, env={**os.environ, "BROWSER": "true"})
    try:
        wait_port(web)
        with Browser(tmp_path / "profile", window=(1600, 1000)) as browser:
            browser.get(f"http://127.0.0.1:{web}?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy")
            found = None
            deadline = time.monotonic() + 120  # the wasm viewer takes ~30 s to start here
            while time.monotonic() < deadline:
                time.sleep(5)
                img = browser.screenshot(tmp_path / "shot.png")
                found = [centroid(img, c) for c in (GREEN, RED, BLUE)]
                if all(c is not None for c in found):
                    break
    finally:
        from berth.review import stop

        stop(viewer)  # the viewer's whole process group, until none of it is left
    assert found is not None and all(c is not None for c in found), f"the marks were not drawn: {found}"
    origin, north, east = found
    up, right = origin - north, east - origin  # screen rows grow downwards
    assert up[1] > 50 and abs(up[0]) < 0.2 * up[1], (origin, north)  # north: straight up the screen
    assert right[0] > 50 and abs(right[1]) < 0.2 * right[0], (origin, east)  # east: straight to the right
