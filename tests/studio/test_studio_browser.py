"""The studio in a real browser: headless Chromium from the system's packages, driven by
Playwright, against a coarse 2D plunging breaker on the CPU, in one browser session.

It checks what a user does: the page loads and its view follows the run; typing a new
height changes the solver's wave from the next step and the surface the page shows; an
invalid height shows the schema's message beside the control and changes nothing; a
second tab shows the same run; the force profile is drawn; the exported case passes
``gridwaves check`` and ``gridwaves run`` of it reproduces the frames the studio recorded.
"""

import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from gridwaves.analysis import seconds
from gridwaves.case import load_case, validate_raw
from gridwaves.errors import UserError
from gridwaves.simulation import Simulation
from tests.conftest import CASES

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["domain.cell_size=0.04", "time.duration=1.0"]
CHROMIUM_FLAGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
NEW_HEIGHT = 0.3625  # m, from the case's 0.24; four decimals, kept as typed
PANEL = 440  # px of the control panel at the right of the page; the scene is left of it


def _chromium():
    """The system's Chromium, installed through .ci/browser when missing; skips when it cannot be."""
    if shutil.which("chromium") is None:
        proc = subprocess.run([str(ROOT / ".ci" / "browser")], check=False, capture_output=True, text=True, timeout=900)
        if proc.returncode != 0 or shutil.which("chromium") is None:
            why = proc.stderr.strip()[-300:]
            pytest.skip(f"no Chromium for the browser test: .ci/browser could not install it ({why})")
    return shutil.which("chromium")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(*args):
    proc = subprocess.run([sys.executable, "-m", "gridwaves", *args], check=False, capture_output=True, text=True,
                          timeout=600, cwd=ROOT)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def _text_input(page, label):
    """The text input of the GUI row labelled ``label``."""
    return page.locator(f"xpath=//label[normalize-space(text())='{label}']/ancestor::div[contains(@class,"
                        f"'mantine-Flex-root')][1]//input").first  # fmt: skip


def _shown_time(page):
    """The simulated time the page shows (its readout line, 't = 0.123 s')."""
    text = page.get_by_text("t = ", exact=False).first.inner_text()
    return float(text.split("t = ")[1].split(" s")[0])


def _scene(page):
    """A picture of the scene part of the page, as an array."""
    import io

    from PIL import Image

    size = page.viewport_size
    png = page.screenshot(clip={"x": 0, "y": 0, "width": size["width"] - PANEL, "height": size["height"]})
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _wait(page, condition, what, timeout_s=120):
    for _ in range(int(timeout_s * 10)):
        if condition():
            return
        page.wait_for_timeout(100)
    raise AssertionError(f"timed out waiting for {what}")


def _plain_eta(case, until):
    """eta (nx, ny) of the case as written, without the studio's edit, at ``until`` (s)."""
    sim = Simulation(case, "grid", "cpu")
    sim.run(until=until, load=False)
    return sim.eta()


def test_the_studio_in_a_browser_edits_a_running_wave_and_exports_a_replayable_case(tmp_path):
    executable = _chromium()
    from playwright.sync_api import sync_playwright

    from gridwaves.studio.app import Studio
    from gridwaves.studio.session import Session

    case = load_case(CASES / "plunging_2d.toml", SMALL)
    session = Session(case, "grid", "cpu")
    studio = Studio(session, port=_free_port())
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1100, "height": 700})
            page.goto(studio.url)
            # the page loads, paused at t = 0
            page.get_by_text("t = 0.000 s").wait_for(timeout=60_000)
            page.wait_for_timeout(1500)  # the first frame drawn
            at_start = _scene(page)

            record = tmp_path / "studio.nc"
            _text_input(page, "record to").fill(str(record))
            _wait(page, lambda: studio.record_path.value == str(record), "the record path to reach the server")
            page.get_by_role("button", name="start recording").click()
            _wait(page, lambda: session.recording, "recording to start")

            # the view follows the run; paused by the solver's time, not the page's (which lags under
            # load), so that two frames are left to step before the end
            page.get_by_role("button", name="play", exact=True).click()
            _wait(page, lambda: session.time >= 0.3, "the solver to reach t >= 0.3 s")
            page.get_by_role("button", name="pause", exact=True).click()
            _wait(page, lambda: session.status == "paused", "the run to pause")
            _wait(page, lambda: _shown_time(page) >= 0.3, "the page to show t >= 0.3 s")
            assert session.time < 0.8
            page.wait_for_timeout(1000)
            assert np.abs(_scene(page) - at_start).sum(axis=2).astype(bool).mean() > 0.002  # the water moved on screen

            # a new height: the solver's wave changes from the next step
            height = page.get_by_label("height (m, > 0)").first
            height.fill(str(NEW_HEIGHT))
            height.press("Tab")
            _wait(page, lambda: session.waves[0]["height"] == NEW_HEIGHT, "the edit to reach the session")
            assert session.solver_waves[0].height == pytest.approx(0.24)  # not before the next step
            page.get_by_role("button", name="step frame").click()
            _wait(page, lambda: session.status == "paused" and session.solver_waves[0].height == NEW_HEIGHT,
                  "a frame stepped with the new wave")  # fmt: skip
            edited_at = session.control.changes[0][0].time

            # an invalid height: the schema's message beside the control, and nothing changes
            with pytest.raises(UserError) as schema:
                validate_raw({**case.spec.model_dump(mode="json", exclude_none=True),
                              "wave": [{**session.waves[0], "height": -0.1}]})  # fmt: skip
            message = next(line.strip() for line in str(schema.value).splitlines() if "wave[0].height" in line)
            height.fill("-0.1")
            height.press("Tab")
            page.get_by_text(message).wait_for(timeout=30_000)
            before_step = session.time
            page.get_by_role("button", name="step frame").click()
            _wait(page, lambda: session.status == "paused" and session.time > before_step,
                  "a frame stepped after the bad value")  # fmt: skip
            assert session.waves[0]["height"] == NEW_HEIGHT and session.solver_waves[0].height == NEW_HEIGHT
            assert len(session.control.changes) == 1
            height.fill(str(NEW_HEIGHT))
            height.press("Tab")
            page.get_by_text(message).wait_for(state="hidden", timeout=30_000)

            # run to the end; the page's surface is the solver's, which the edit changed
            page.get_by_role("button", name="play", exact=True).click()
            _wait(page, lambda: session.status.startswith("finished"), "the run to finish")
            page.wait_for_timeout(1000)
            shown = studio.shown
            assert _shown_time(page) == pytest.approx(shown.time, abs=1e-3) == pytest.approx(1.0)
            assert np.nanmax(np.abs(shown.eta - _plain_eta(case, shown.time))) > 0.005

            # a second tab watches the same run; the force profile of the wave is drawn on request
            other = browser.new_page(viewport={"width": 1100, "height": 700})
            other.goto(studio.url)
            other.get_by_text(f"t = {shown.time:.3f} s").wait_for(timeout=60_000)
            other.close()
            before = studio.force_image.image  # (each accepted edit of the chosen wave redrew it too)
            page.get_by_text("Forces", exact=True).click()
            page.get_by_role("button", name="draw at the current time").click()
            _wait(page, lambda: studio.force_image.image is not before, "the force profile")
            assert studio.force_image.image.shape[0] > 200

            export = tmp_path / "studio.toml"
            _text_input(page, "export to").fill(str(export))
            _wait(page, lambda: studio.export_path.value == str(export), "the export path to reach the server")
            page.get_by_role("button", name="export case").click()
            page.get_by_text(f"wrote {export}").wait_for(timeout=30_000)
            browser.close()
    finally:
        studio.close()
        session.close()

    _cli("check", str(export))
    _cli("run", str(export), "--device", "cpu", "--out", str(tmp_path / "replay.nc"), "--no-preview")
    recorded, replayed = xr.open_dataset(record), xr.open_dataset(tmp_path / "replay.nc")
    t_recorded, t_replayed = seconds(recorded), seconds(replayed)
    assert len(t_recorded) >= 10 and t_recorded[0] < edited_at < t_recorded[-1]
    same = [int(np.argmin(np.abs(t_replayed - t))) for t in t_recorded]
    np.testing.assert_allclose(t_replayed[same], t_recorded, rtol=0, atol=1e-6)
    eta_replayed, eta_recorded = replayed.eta.values[same], recorded.eta.values
    np.testing.assert_allclose(eta_replayed, eta_recorded, rtol=0, atol=1e-6)
    assert np.array_equal(np.isnan(eta_replayed), np.isnan(eta_recorded))
