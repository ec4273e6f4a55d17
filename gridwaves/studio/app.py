"""The studio's web page: a viser server showing a ``Session`` and steering it.

viser serves its own built web client (from the wheel, no internet needed), a 3D scene
with an orbit camera and GUI controls; every browser tab that opens the address sees
the same scene and controls. A view thread redraws the scene from the session's latest
frame at most ``MAX_VIEW_RATE`` times a second and skips frames it had no time for; the
solver thread never waits for it.
"""

from __future__ import annotations

import math
import threading
import time as _time
from collections import deque
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..logs import LOG
from .panels import WavePanel
from .scene import TankScene

MAX_VIEW_RATE = 20.0  # scene redraws per second at most
READOUT_EVERY = 0.25  # s of wall time between updates of the readout line
FORCE_DPI = 55


class Studio:
    """The page of one session.

    Args:
        session: the ``gridwaves.studio.session.Session``.
        host: the address to listen on (127.0.0.1: this machine only; reach it from
            elsewhere through an SSH port forward).
        port: the port; the next free one is taken when it is busy.
    """

    def __init__(self, session, host="127.0.0.1", port=8080):
        import viser

        self.session = session
        self.host = host
        self.server = viser.ViserServer(host=host, port=port, label="gridwaves studio", verbose=False)
        self.scene = TankScene(self.server.scene, session.case)
        position, look_at = self.scene.camera()
        self.server.initial_camera.position = position
        self.server.initial_camera.look_at = look_at
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self._draws = deque(maxlen=200)
        self._closed = threading.Event()
        self._forces_wanted = threading.Event()
        self.panels = []
        self.shown = None  # the Snapshot the scene shows
        self._build_gui()
        self._thread = threading.Thread(target=self._view_loop, name="gridwaves-view", daemon=True)
        self._thread.start()
        self._forces = threading.Thread(target=self._forces_loop, name="gridwaves-forces", daemon=True)
        self._forces.start()

    @property
    def url(self):
        return f"http://{self.host}:{self.server.get_port()}"

    def close(self):
        self._closed.set()
        self._forces_wanted.set()
        self._thread.join(timeout=10)
        self._forces.join(timeout=10)
        self.server.stop()

    # ---- the GUI ---------------------------------------------------------------------

    def _build_gui(self):
        gui, session = self.server.gui, self.session
        case = session.case
        gui.configure_theme(control_width="large")
        gui.add_markdown(f"**{case.spec.title or case.name}** · {session.backend} backend on {session.device_name}")
        self.readout = gui.add_markdown(self._readout_text())
        with gui.add_folder("Run"):
            buttons = gui.add_button_group("control", ("play", "pause", "step frame", "restart"))
            self.particles = gui.add_checkbox("show particles", False, hint="the solver's particles, a copy a frame")
            gui.add_markdown(f"Colour: speed, 0 to {self.scene.vmax:.3g} m/s (viridis)")
        buttons.on_click(lambda event: self._control(event.target.value))
        self.particles.on_update(lambda _: setattr(session, "show_particles", self.particles.value))
        with gui.add_folder("Files"):
            stem = case.name
            self.export_path = gui.add_text("export to", f"{stem}_studio.toml",
                                            hint="the case with every applied change, for gridwaves run")  # fmt: skip
            export = gui.add_button("export case")
            self.record_path = gui.add_text("record to", f"{stem}_studio.nc",
                                            hint="NetCDF as gridwaves run writes it, from the next step")  # fmt: skip
            self.record_button = gui.add_button("start recording")
            self.files_message = gui.add_markdown("")
        export.on_click(lambda _: self._export())
        self.record_button.on_click(lambda _: self._record())
        self.waves_folder = gui.add_folder("Waves")
        with self.waves_folder:
            add = gui.add_button("add wave", hint="a copy of the last wave, starting now")
            self.waves_message = gui.add_html("", visible=False)
        add.on_click(lambda _: self._add_wave())
        with gui.add_folder("Forces", expand_by_default=False):
            self.force_wave = gui.add_dropdown("wave", self._wave_names())
            draw = gui.add_button("draw at the current time", hint="the figure of gridwaves forces, for this wave")
            self.force_image = gui.add_image(np.full((8, 8, 3), 255, np.uint8), label="force profile", format="png")
        draw.on_click(lambda _: self._draw_forces())
        self.force_wave.on_update(lambda _: self._draw_forces())
        self._rebuild_panels()

    def _wave_names(self):
        names = [f"{i}: {t.get('name') or 'wave'}" for i, t in enumerate(self.session.waves)]
        return names or ["(no waves)"]

    def _rebuild_panels(self):
        for panel in self.panels:
            panel.remove()
        with self.waves_folder:
            self.panels = [WavePanel(self.server.gui, self.session, i, t, self._applied, expand=i == 0)
                           for i, t in enumerate(self.session.waves)]  # fmt: skip
        self.force_wave.options = self._wave_names()

    def _applied(self, index):
        """After an accepted edit: None for one that changed the wave list itself."""
        if index is None:
            self._rebuild_panels()
        elif self.force_wave.value.startswith(f"{index}:"):
            self._draw_forces()

    def _control(self, which):
        actions = {"play": self.session.play, "pause": self.session.pause, "step frame": self.session.step_frame,
                   "restart": self.session.reset}  # fmt: skip
        actions[which]()
        if which == "restart" and not self.session.recording:
            self.record_button.label = "start recording"

    def _add_wave(self):
        try:
            self.session.add_wave()
        except UserError as exc:
            self.waves_message.content = str(exc)
            self.waves_message.visible = True
            return
        self.waves_message.visible = False
        self._rebuild_panels()

    def _export(self):
        try:
            path = self.session.export(Path(self.export_path.value))
        except UserError as exc:
            self.files_message.content = f"export failed: {exc}"
            return
        self.files_message.content = f"wrote {path} ({len(self.session.control.changes)} change(s))"

    def _record(self):
        if self.session.recording:
            path = self.session.stop_recording()
            self.record_button.label = "start recording"
            self.files_message.content = f"recording stopped: {path}"
            return
        try:
            self.session.record(Path(self.record_path.value))
        except UserError as exc:
            self.files_message.content = f"cannot record: {exc}"
            return
        self.record_button.label = "stop recording"
        self.files_message.content = f"recording to {self.record_path.value} from the next step"

    def _draw_forces(self):
        """Ask for the force figure; asks made while one is drawn give one more drawing, not one each."""
        self._forces_wanted.set()

    def _forces_loop(self):
        while True:
            self._forces_wanted.wait()
            if self._closed.is_set():
                return
            self._forces_wanted.clear()
            self._render_forces()

    def _render_forces(self):
        """The figure of ``gridwaves forces`` for the chosen wave, as edited, at the current time."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..figures.forces import forces_figure

        choice = self.force_wave.value
        if not choice[:1].isdigit():
            return
        index = int(choice.split(":")[0])
        waves = self.session.control.validate(self.session.waves)[1]  # as edited, in force from the next step
        if index >= len(waves):
            return
        fig = forces_figure(self.session.case, self.session.time, [waves[index]], resolution=200)
        fig.set_dpi(FORCE_DPI)
        fig.canvas.draw()
        self.force_image.image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)

    # ---- the view --------------------------------------------------------------------

    def view_rate(self):
        """Scene redraws per second over the last two seconds."""
        now = _time.perf_counter()
        recent = [t for t in self._draws if now - t <= 2.0]
        return len(recent) / 2.0

    def _readout_text(self, snapshot=None):
        session = self.session
        t = 0.0 if snapshot is None else snapshot.time
        steps = 0 if snapshot is None else snapshot.step_index
        rate = session.steps_per_second()
        rate = "-" if math.isnan(rate) else f"{rate:.1f}"
        recording = " · recording" if session.recording else ""
        return (f"**t = {t:.3f} s** · step {steps} · {rate} steps/s · {self.view_rate():.1f} view updates/s · "
                f"{session.status}{recording}")  # fmt: skip

    def _view_loop(self):
        last_readout = 0.0
        while not self._closed.is_set():
            began = _time.perf_counter()
            snapshot = self.session.latest
            if snapshot is not None and snapshot is not self.shown:
                self.scene.draw(snapshot, self.session.show_particles)
                self.shown = snapshot
                self._draws.append(_time.perf_counter())
            if began - last_readout >= READOUT_EVERY:
                self.readout.content = self._readout_text(self.shown)
                last_readout = began
            self._closed.wait(max(0.0, 1.0 / MAX_VIEW_RATE - (_time.perf_counter() - began)))


def serve(case, backend="grid", device=None, host="127.0.0.1", port=8080):
    """``gridwaves studio``: run ``case`` under the studio until Ctrl-C."""
    from .session import Session

    session = Session(case, backend, device)
    studio = Studio(session, host, port)
    LOG.info(f"studio of {case.path or case.name} ({backend} backend on {session.device_name}) at {studio.url}")
    LOG.info("paused at t = 0; press play in the page. Ctrl-C stops the studio.")
    try:
        while True:
            _time.sleep(3600)
    except KeyboardInterrupt:
        LOG.info("studio stopped")
    finally:
        studio.close()
        session.close()
