"""The series kept on the device between frames (gridwaves.output.series_rows) hold what
sampling the simulation on the host after every step gives: the gauges' eta, the probes'
velocity and step pressure, the bodies' loads; rows not yet written are in a checkpoint's
writer position."""

import numpy as np
import pytest

from gridwaves.output import names as N
from gridwaves.output.series import StepPressure, probe_points, sample_at
from gridwaves.simulation import Simulation

CASE_2D = ("swell_2d", ["wave=[]", "domain.cell_size=0.04", "time.duration=0.1", "output.interval=0.1",
            'output.fields=["eta", "pressure"]', "output.gauges=[[1.0], [2.5]]",
            # in the water; beside the block and below the surface (dry centres around them); in the air
            "output.probes=[[1.0, 0.05], [2.21, 0.13], [1.5, 0.19], [2.5, 0.45]]",
            "block=[{min = [2.0, 0.04], max = [2.4, 0.12]}]"])  # fmt: skip
CASE_3D = ("bench_3d", ["domain.cell_size=0.0625", "time.duration=0.1", "output.interval=0.1",
            'output.fields=["eta", "pressure"]', "output.gauges=[[0.3, 0.5]]",
            "output.probes=[[0.3, 0.5, 0.2], [0.52, 0.44, 0.36], [0.5, 0.5, 0.8]]",
            "block=[{min = [0.6, 0.25, 0.0], max = [0.75, 0.5, 0.25]}]"])  # fmt: skip


def host_samples(sim, output, rows):
    """Read the series from the simulation on the host at each of the output's samples
    (after every step and at t = 0, before any frame is written), as well as the output."""
    points, dom = probe_points(sim.case), sim.case.spec.domain
    step_pressure = StepPressure()
    on_device = output.sample_series

    def sample(sim):
        row = {name: sample_at(c, points, dom.cell_size, dom.dimensions)
               for name, c in zip(N.PROBE_VELOCITY, sim.velocity())}  # fmt: skip
        mean = sample_at(sim.pressure(), points, dom.cell_size, dom.dimensions)
        row[N.PROBE_PRESSURE] = step_pressure(sim.time, sim.frame_started, mean)
        row[N.GAUGE_ETA] = sim.gauge_eta()
        loads = sim.obstacle_loads()
        for k in range(3):
            row[N.FORCE[k]], row[N.MOMENT[k]] = loads[:, 0, k], loads[:, 1, k]
        rows.append((sim.time, row))
        on_device(sim)

    output.sample_series = sample


@pytest.mark.parametrize("backend, case", [("grid", CASE_2D), ("sph", CASE_2D), ("grid", CASE_3D)])
def test_device_series_equal_host_sampling(backend, case, tmp_path):
    name, overrides = case
    sim = Simulation(f"cases/{name}.toml", backend=backend, device="cpu", overrides=overrides)
    expected = []
    host_samples(sim, sim.add_output(tmp_path / "run.nc"), expected)
    ds = sim.run().rename(series_time="t")
    assert len(expected) == ds.sizes["t"] == int(ds.steps[-1]) + 1 > 16  # more steps than the buffer's first rows
    np.testing.assert_allclose(ds.t.values.astype(float) - ds.t.values[0].astype(float),
                               1e9 * np.array([t for t, _ in expected]), atol=1e3)  # ns  # fmt: skip
    checked = [(N.GAUGE_ETA, 1e-6), (N.PROBE_PRESSURE, 0.05), (N.FORCE[0], 0.01), (N.FORCE[2], 0.01),
               (N.MOMENT[1], 0.01)] + [(v, 1e-6) for v in N.PROBE_VELOCITY]  # fmt: skip
    for variable, tolerance in checked:
        host = np.array([row[variable] for _, row in expected])
        assert np.isfinite(host).any(), variable
        np.testing.assert_allclose(ds[variable].values, host, rtol=1e-5, atol=tolerance, err_msg=variable)

    # steps between frames: their rows are handed to the writer with a checkpoint's state
    for _ in range(3):
        sim.step()
    pending = sim.driver_state()["outputs"][0]["position"]["pending_series"]
    assert [t for t, _ in pending] == pytest.approx([t for t, _ in expected[-3:]], abs=1e-12)
    np.testing.assert_allclose([row[N.FORCE[2]] for _, row in pending], [r[N.FORCE[2]] for _, r in expected[-3:]],
                               rtol=1e-5)  # fmt: skip
