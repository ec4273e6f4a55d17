"""What the studio costs the solver: ``python -m gridwaves.studio.bench CASE``.

Plays the case in the studio for ``--seconds`` of wall time with a client connected,
then runs the same case as ``gridwaves run --no-preview`` does (a Simulation writing
its NetCDF file) to the simulated time the studio reached, and prints both speeds as
JSON: solver steps per second in each and the studio's view updates per second.

The client is headless Chromium (the system's, through Playwright) when there is one,
else a websocket client that takes every message as a browser would, without drawing
(a GPU machine reached over SSH has no browser). ``--screenshot`` saves the page.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

CHROMIUM_FLAGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]


class _WebsocketClient:
    """A viser client that receives everything and draws nothing."""

    def __init__(self, url):
        import viser
        from websockets.sync.client import connect

        self.connection = connect(url.replace("http://", "ws://"), subprotocols=[f"viser-v{viser.__version__}"],
                                  max_size=None)  # fmt: skip
        self.received = 0
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self):
        from websockets.exceptions import ConnectionClosed

        with contextlib.suppress(ConnectionClosed):  # closed under it at the end
            for message in self.connection:
                self.received += len(message)

    def close(self):
        self.connection.close()


class _Chromium:
    def __init__(self, url, executable):
        from playwright.sync_api import sync_playwright

        self._playwright = sync_playwright().start()
        self.browser = self._playwright.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
        self.page = self.browser.new_page(viewport={"width": 1400, "height": 800})
        self.page.goto(url)
        self.page.get_by_text("t = ", exact=False).first.wait_for(timeout=120_000)

    def screenshot(self, path):
        close = self.page.locator(".mantine-Notification-closeButton")  # viser's notice of software WebGL
        if close.count():
            close.first.click()
            self.page.wait_for_timeout(500)
        self.page.screenshot(path=str(path))

    def close(self):
        self.browser.close()
        self._playwright.stop()


def bench(case, backend, device, seconds, screenshot=None, port=8090, particles=False, client="auto"):
    from ..errors import UserError
    from ..simulation import Simulation
    from .app import Studio
    from .session import Session

    session = Session(case, backend, device)
    session.show_particles = particles
    studio = Studio(session, port=port)
    executable = shutil.which("chromium") if client != "websocket" else None
    if client == "chromium" and executable is None:
        raise UserError("--client chromium: no chromium here (.ci/browser installs it)")
    client = _Chromium(studio.url, executable) if executable else _WebsocketClient(studio.url)
    try:
        time.sleep(2.0)  # the page takes the scene
        session.play()
        start_step, start = session.step_index, time.perf_counter()
        time.sleep(seconds)
        steps, wall = session.step_index - start_step, time.perf_counter() - start
        studio_rate, view_rate = session.steps_per_second(), studio.view_rate()
        session.pause()
        reached = session.time
        if screenshot is not None and executable:
            time.sleep(1.0)
            client.screenshot(screenshot)
    finally:
        client.close()
        studio.close()
        session.close()
    with tempfile.TemporaryDirectory() as folder:
        sim = Simulation(case, backend, device)
        sim.add_output(Path(folder) / "run.nc")
        began = time.perf_counter()
        sim.run(until=reached, load=False)
        run_wall = time.perf_counter() - began
        run_steps = sim.step_index
    return {
        "case": str(case.path or case.name), "backend": backend, "device": session.device_name,
        "client": "chromium" if executable else "websocket", "studio_seconds": round(wall, 2),
        "studio_sim_time": round(reached, 4),
        "studio_steps_per_second": round(studio_rate, 2),
        "studio_steps_per_second_overall": round(steps / wall, 2),
        "view_updates_per_second": round(view_rate, 2),
        "run_steps": run_steps, "run_seconds": round(run_wall, 2),
        "run_steps_per_second": round(run_steps / run_wall, 2),
    }  # fmt: skip


def main(argv=None):
    from ..case import load_case
    from ..errors import UserError

    p = argparse.ArgumentParser(prog="python -m gridwaves.studio.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("case")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--backend", choices=("grid", "sph"), default="grid")
    p.add_argument("--device", default=None)
    p.add_argument("--seconds", type=float, default=20.0, help="wall-clock seconds of play in the studio")
    p.add_argument("--particles", action="store_true", help="show the particles in the studio")
    p.add_argument("--client", choices=("auto", "chromium", "websocket"), default="auto",
                   help="the page's client: headless Chromium, or a websocket client that draws nothing "
                        "(auto: Chromium when installed)")  # fmt: skip
    p.add_argument("--screenshot", default=None, help="PNG of the page at the end (needs Chromium)")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    try:
        case = load_case(args.case, args.overrides)
        result = bench(case, args.backend, args.device, args.seconds, args.screenshot, particles=args.particles,
                       client=args.client)  # fmt: skip
    except UserError as exc:
        print(f"gridwaves: error: {exc}", file=sys.stderr)
        return exc.exit_status
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
