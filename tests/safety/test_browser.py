"""The interactive plan page in a real browser: headless Chromium renders it offline.

`mctp plot ... --kind map3d -o FIG.html` is opened in Debian's Chromium (``.ci/run``
installs it when missing); its screenshot must show the page (not blank) with the drones'
trace colours, and its network log must hold no request made by the page to anything but
``file:`` or ``data:`` URLs. Every host name resolves to nothing
(``--host-resolver-rules``), so even Chromium's own background requests stay on the
machine; those carry no page origin (initiator ``not an origin``) and are left out.

A control page that links a remote image and script checks that the log check sees such
requests.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium is not installed and could not be (.ci/run installs "
                             "Debian's 'chromium' with apt-get; here: apt-get install chromium)")

#: Schemes a self-contained page may load.
LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:", "chrome:", "chrome-extension:",
                 "devtools:")


def screenshot(page, out_dir, size=(1200, 900)):
    """Open ``page`` in headless Chromium; return (screenshot array, net log dict)."""
    from matplotlib.image import imread

    png, log = out_dir / "shot.png", out_dir / "net.json"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={out_dir / 'profile'}",
           f"--log-net-log={log}", "--host-resolver-rules=MAP * ~NOTFOUND",
           f"--window-size={size[0]},{size[1]}", "--virtual-time-budget=15000",
           "--hide-scrollbars", f"--screenshot={png}", page.resolve().as_uri()]
    subprocess.run(cmd, capture_output=True, timeout=120, check=False)
    assert png.exists(), "Chromium wrote no screenshot"
    return imread(png)[:, :, :3], json.loads(log.read_text())


def page_requests(net_log: dict) -> list[str]:
    """URLs the page itself asked for that are not local (file:, data:, ...)."""
    names = {v: k for k, v in net_log["constants"]["logEventTypes"].items()}
    out = []
    for event in net_log["events"]:
        params = event.get("params") or {}
        url = params.get("url")
        if (names.get(event["type"]) == "URL_REQUEST_START_JOB" and url
                and params.get("initiator") != "not an origin"
                and not url.startswith(LOCAL_SCHEMES)):
            out.append(url)
    return out


def colour_pixels(image: np.ndarray, rgb: tuple[int, int, int], tol: float = 12.0) -> int:
    """How many pixels are within ``tol`` (0-255 units) of ``rgb``."""
    return int((np.abs(image * 255.0 - np.array(rgb)).max(axis=2) <= tol).sum())


def test_plan_page_renders_offline(tiny, tmp_path):
    """The page draws the city and both drones' traces, and asks for nothing remote."""
    from matplotlib.colors import to_rgb

    from mctp.cli import main
    from mctp.figures.canvas import uav_colours
    from mctp.plans.plan_file import read_plan_file as load_schedule

    _, folder = tiny
    page = tmp_path / "plan.html"
    assert main(["plot", str(folder / "plan.json"), "--scenario", str(folder / "scenario.toml"),
                 "--kind", "map3d", "-o", str(page)]) == 0
    image, log = screenshot(page, tmp_path)
    assert page_requests(log) == []
    white = (image > 0.97).all(axis=2).mean()
    assert white < 0.97, "the page looks blank"
    assert len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
    n_uavs = len(load_schedule(folder / "plan.json").uavs)
    for colour in uav_colours(n_uavs):
        rgb = tuple(int(round(255 * c)) for c in to_rgb(colour))
        assert colour_pixels(image, rgb) > 150, f"no pixels of trace colour {rgb}"


def test_net_log_check_sees_remote_requests(tmp_path):
    """Control: a page linking a remote image and script is caught by the log check."""
    page = tmp_path / "remote.html"
    page.write_text('<html><body><img src="https://example.org/x.png">'
                    '<script src="http://cdn.example.net/a.js"></script>hello</body></html>')
    _, log = screenshot(page, tmp_path, size=(400, 300))
    assert set(page_requests(log)) == {"https://example.org/x.png",
                                       "http://cdn.example.net/a.js"}
