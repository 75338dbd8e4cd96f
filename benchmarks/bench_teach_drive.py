"""Frame rate and state-stream rate of the browser teach app with a ~1 M-triangle mesh.

Copies SITE (a site with SITE/recon, e.g. ``virtr world --preset parking --out S && virtr
reconstruct --site S --backend model``), replaces its mesh by a full-resolution grid mesh of
the DSM coloured from the orthophoto (722 x 802 cells at 0.2 m on parking: 1.16 M
triangles), then for each display budget serves the app, opens it in headless Chromium
(Debian's, SwiftShader software WebGL on this machine's CPU), drives forward for a few seconds
and prints the page's own frames per second and state messages per second, and the time to
prepare (decimate) the display mesh. ``--screenshot F`` saves the page as drawn (the site
itself, not the 1 M copy) for the docs.

Run: ``python benchmarks/bench_teach_drive.py --site S [--budgets 1200000 300000 100000]``
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from virtr.io.meshops import grid_mesh, orthophoto_colors
from virtr.io.orthophoto import load_orthophoto
from virtr.io.ply import write_mesh_ply
from virtr.ui.app import build_drive_app
from virtr.ui.config import ServerConfig
from virtr.ui.server import start_in_thread


def one_million_site(site: Path, out: Path) -> int:
    """Copy ``site`` to ``out`` with a full-resolution DSM grid mesh; returns its triangles."""
    import numpy as np

    shutil.copytree(site, out, ignore=shutil.ignore_patterns("routes", "images", "export", "cache"))
    with np.load(out / "recon" / "heightfield.npz") as z:
        v, f = grid_mesh(z["origin_xy_m"], float(z["resolution_m"]), z["surface_z_m"])
    o = load_orthophoto(out / "recon")
    c = orthophoto_colors(v[:, :2], o.rgba, o.x0_m, o.y_top_m, o.res_m) if o else None
    write_mesh_ply(out / "recon" / "mesh.ply", v, f, c)
    return len(f)


def browse(url: str, seconds: float, screenshot: Path | None = None) -> dict:
    """Open ``url`` in headless Chromium, hold W for ``seconds``, return the page's figures."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--window-size=1280,800", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--ignore-gpu-blocklist", "--disable-background-timer-throttling"):  # fmt: skip
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    try:
        t0 = time.monotonic()
        d.get(url)
        while not d.execute_script("return window.__virtr.connected && window.__virtr.last"):
            time.sleep(0.1)
        load_s = time.monotonic() - t0
        d.find_element(By.ID, "b-start").click()
        ActionChains(d).key_down("w").perform()
        time.sleep(seconds / 2)
        f0, s0, t1 = *d.execute_script("return [window.__virtr.frames, window.__virtr.states]"), \
            time.monotonic()  # fmt: skip
        time.sleep(seconds / 2)
        f1, s1 = d.execute_script("return [window.__virtr.frames, window.__virtr.states]")
        dt = time.monotonic() - t1
        ActionChains(d).key_down("a").perform()
        time.sleep(1.5)
        ActionChains(d).key_up("a").key_up("w").perform()
        time.sleep(1.5)
        if screenshot is not None:
            d.save_screenshot(str(screenshot))
        tris = d.execute_script("return window.__virtr.meshTriangles")
    finally:
        d.quit()
    return {"fps": (f1 - f0) / dt, "state_hz": (s1 - s0) / dt, "load_s": load_s, "tris": tris}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", type=Path, required=True)
    ap.add_argument("--budgets", type=int, nargs="+", default=[1_200_000, 300_000, 100_000])
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--screenshot", type=Path, default=None)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if a.screenshot is not None:
            app = build_drive_app(a.site, "demo", server=ServerConfig(port=0))
            url, stop = start_in_thread(app)
            try:
                browse(url, 4.0, a.screenshot)
            finally:
                stop()
            print(f"screenshot -> {a.screenshot}")
        big = Path(tmp) / "site"
        n = one_million_site(a.site, big)
        print(f"source mesh: {n:,} triangles (full-resolution DSM grid of {a.site})")
        for budget in a.budgets:
            app = build_drive_app(big, "bench", server=ServerConfig(port=0,
                                  display_max_triangles=budget))  # fmt: skip
            m = app.site_info["mesh"]
            url, stop = start_in_thread(app)
            try:
                r = browse(url, a.seconds)
            finally:
                stop()
            print(f"display budget {budget:>9,}: drawn {r['tris']:>9,} triangles, prepared in "
                  f"{m['prepare_s']:5.1f} s, page load {r['load_s']:4.1f} s, "
                  f"{r['fps']:5.1f} fps, state stream {r['state_hz']:5.1f} Hz")  # fmt: skip


if __name__ == "__main__":
    main()
