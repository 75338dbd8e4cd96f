"""The teach page in a real headless Chromium: load, hold W, turn, stop, save (~30 s).

Needs Debian's chromium and chromium-driver (scripts/setup.sh installs them); nothing
downloads a browser. Skipped with the reason when they are missing.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from virtr.cli.main import main
from virtr.core import se3
from virtr.teach.pathfile import read_teach_path
from virtr.ui.app import build_drive_app
from virtr.ui.config import ServerConfig
from virtr.ui.server import start_in_thread

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
pytestmark = pytest.mark.skipif(
    not (Path(CHROMIUM).is_file() and Path(CHROMEDRIVER).is_file()),
    reason="needs Debian's chromium + chromium-driver (bash scripts/setup.sh installs them)",
)


def _driver():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--window-size=1280,800", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--ignore-gpu-blocklist", "--disable-background-timer-throttling",
              "--disable-renderer-backgrounding"):  # fmt: skip
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


def _wait(driver, js: str, timeout_s: float = 20.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        v = driver.execute_script(f"return {js};")
        if v:
            return v
        time.sleep(0.1)
    errors = driver.execute_script("return window.__virtr && window.__virtr.errors")
    raise AssertionError(f"timed out waiting for {js}; page errors: {errors}")


def test_hold_w_turn_stop_save_in_chromium(ui_site, tmp_path):
    app = build_drive_app(ui_site, "browser", server=ServerConfig(port=0))
    url, stop = start_in_thread(app)
    driver = _driver()
    try:
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By

        driver.get(url)
        _wait(driver, "window.__virtr.ready && window.__virtr.connected && window.__virtr.last")
        assert driver.execute_script("return window.__virtr.meshTriangles") > 1000
        driver.find_element(By.ID, "b-start").click()
        _wait(driver, "window.__virtr.last.rec === 'recording'")
        body = driver.find_element(By.TAG_NAME, "body")
        ActionChains(driver).move_to_element(body).key_down("w").perform()
        t_down = driver.execute_script("return window.__virtr.last.t")
        time.sleep(3.0)
        ActionChains(driver).key_down("a").perform()  # turn left while driving
        time.sleep(2.0)
        ActionChains(driver).key_up("a").key_up("w").perform()  # stop
        # the twin's time the keys were held: a busy machine runs it in slow motion
        hold_s = driver.execute_script("return window.__virtr.last.t") - t_down
        _wait(driver, "Math.abs(window.__virtr.last.v_mps) < 0.03", 10.0)
        st = driver.execute_script("return window.__virtr.last")
        hz = driver.execute_script("return window.__virtr.stateHz")
        fps = driver.execute_script("return window.__virtr.fps")
        driver.save_screenshot(str(tmp_path / "teach_drive.png"))
        if os.environ.get("VIRTR_DOCS_SCREENSHOT"):
            driver.save_screenshot(os.environ["VIRTR_DOCS_SCREENSHOT"])
        driver.find_element(By.ID, "b-save").click()
        saved = _wait(driver, "window.__virtr.saved", 15.0)
        # A gamepad (Gamepad API, stick forward) and the on-screen buttons (held) drive too.
        driver.execute_script(
            "navigator.getGamepads = () => [{id: 'test pad', axes: [0, -1], buttons: []}];"
        )
        _wait(driver, "window.__virtr.last.v_mps > 0.3", 10.0)
        driver.execute_script("navigator.getGamepads = () => [];")
        _wait(driver, "Math.abs(window.__virtr.last.v_mps) < 0.05", 10.0)
        down = driver.find_element(By.CSS_SELECTOR, "button.hold[data-key=down]")
        ActionChains(driver).click_and_hold(down).perform()
        _wait(driver, "window.__virtr.last.v_mps < -0.2", 10.0)
        ActionChains(driver).release(down).perform()
    finally:
        driver.quit()
        stop()
    assert (tmp_path / "teach_drive.png").stat().st_size > 10_000
    assert hz >= 30, f"state stream at {hz:.0f} Hz"
    assert fps > 0
    assert saved["route"] == "browser" and st["distance_m"] > 3.0
    tp = read_teach_path(ui_site / "routes" / "browser" / "teach_path.csv")
    dt = np.diff(tp.stamps_ns) * 1e-9
    np.testing.assert_allclose(dt, 0.05, atol=1e-9)  # 20 Hz
    xy = tp.xy_m
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    length = float(step.sum())
    # 3 s straight (1 m/s^2 ramp to 1.5 m/s), 2 s turning, ~1.5 s to stop: ~7.5 m in 5 s of
    # the twin's time (the ramp costs 0.75 s of full speed; the stop adds 1.1 m). On a busy
    # machine fewer twin seconds pass in the 5 s of wall time.
    assert 2.0 < hold_s < 6.0, hold_s
    expected = 1.5 * (hold_s - 0.75) + 1.125
    assert 0.8 * expected < length < 11.0, (length, hold_s)
    yaw = np.unwrap(np.asarray(se3.yaw_of(tp.T_map_base)))
    s = np.cumsum(np.r_[0, step])
    straight = s < 2.5
    assert np.ptp(yaw[straight]) < 0.05  # the first metres are straight
    assert 0.6 < yaw[-1] - yaw[0] < 2.5  # then a left turn (+ yaw), ~0.8 rad/s for ~2 s
    heading0 = np.array([np.cos(yaw[0]), np.sin(yaw[0])])
    assert (xy[-1] - xy[0]) @ heading0 > 3.0  # it went forward
    assert len(tp.stamps_ns) == saved["figures"]["num_poses"]
    assert (ui_site / "routes" / "browser" / "virtual_ruler.csv").is_file()
    # Ready for the teach map.
    assert main(["map", "--site", str(ui_site), "--route", "browser", "--voxel", "1.2"]) == 0
    assert (ui_site / "routes" / "browser" / "graph.sqlite").is_file()
