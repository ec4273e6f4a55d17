"""``gridwaves run --export usd``: one animated USD stage, opened with pxr (usd-core)."""

import numpy as np
import pytest
import xarray as xr
from pxr import Usd, UsdGeom

from gridwaves.cli import main
from tests.conftest import CASES


def run(tmp_path, case, backend, *sets):
    out = tmp_path / f"{case}_{backend}.nc"
    args = ["run", case, "--backend", backend, "--device", "cpu", "--out", str(out), "--no-preview", "-q",
            "--export", "usd", *(a for s in sets for a in ("--set", s))]  # fmt: skip
    assert main(args) == 0
    return xr.open_dataset(out), Usd.Stage.Open(str(out.with_suffix(".usdc")))


def samples(attr):
    return [float(t) for t in attr.GetTimeSamples()]


def check_stage(ds, stage, interval):
    frames = ds.sizes["time"]
    assert stage.GetFramesPerSecond() == pytest.approx(1.0 / interval)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetEndTimeCode() == frames - 1
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/root/surface"))
    for attr in (mesh.GetPointsAttr(), mesh.GetVelocitiesAttr(), mesh.GetFaceVertexIndicesAttr()):
        assert samples(attr) == list(range(frames))  # one sample per frame of the NetCDF file
    for k in range(frames):
        points, vel = np.array(mesh.GetPointsAttr().Get(k)), np.array(mesh.GetVelocitiesAttr().Get(k))
        colours = np.array(mesh.GetDisplayColorAttr().Get(k))
        assert len(points) > 100 and vel.shape == points.shape == colours.shape
        assert np.all(np.isfinite(vel)) and np.linalg.norm(vel, axis=1).max() <= float(ds.max_speed[k]) + 1e-5
        assert colours.min() >= 0.0 and colours.max() <= 1.0  # 0-1 floats, as renderers read them
    # at t = 0 the surface is the still water: its top at the still-water level, to a tenth of a cell
    top = np.array(mesh.GetPointsAttr().Get(0))[:, 2].max()
    assert abs(top - float(ds.attrs["still_water_level"])) < 0.1 * float(ds.x[1] - ds.x[0])
    return mesh


def check_persistent_ids(ds, points, interval):
    """Each frame's ids are unique, and a particle found by its id in the next frame has moved
    no further than the fastest speed allows: the id follows the particle."""
    frames = ds.sizes["time"]
    assert samples(points.GetIdsAttr()) == list(range(frames))
    by_id = []
    for k in range(frames):
        ids, x = np.array(points.GetIdsAttr().Get(k)), np.array(points.GetPointsAttr().Get(k))
        v = np.array(points.GetVelocitiesAttr().Get(k))
        assert len(ids) == len(x) == len(v) == int(ds.particle_count[k]) and len(np.unique(ids)) == len(ids)
        by_id.append(dict(zip(ids, x)))
    for k in range(1, frames):
        common = sorted(set(by_id[k - 1]) & set(by_id[k]))
        assert len(common) > 0.9 * len(by_id[k])
        step = np.linalg.norm([by_id[k][i] - by_id[k - 1][i] for i in common], axis=1)
        assert step.max() <= float(max(ds.max_speed[k - 1], ds.max_speed[k])) * interval + 1e-4


def test_2d_grid_run(tmp_path):
    ds, stage = run(tmp_path, "plunging_2d", "grid", "domain.cell_size=0.04", "time.duration=0.3",
                    "output.interval=0.1")  # fmt: skip
    check_stage(ds, stage, 0.1)
    # the wave force has set the water moving by the last frame: motion blur has something to blur
    last = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/root/surface")).GetVelocitiesAttr().Get(3))
    assert np.linalg.norm(last, axis=1).max() > 0.05
    points = UsdGeom.Points(stage.GetPrimAtPath("/root/particles"))
    assert samples(points.GetPointsAttr()) == [0.0, 1.0, 2.0, 3.0]
    assert len(points.GetPointsAttr().Get(3)) == int(ds.particle_count[3])
    check_persistent_ids(ds, points, 0.1)
    bed = UsdGeom.Mesh(stage.GetPrimAtPath("/root/bed"))
    assert np.array(bed.GetPointsAttr().Get(0))[:, 0].max() == pytest.approx(6.0)


def test_3d_sph_run_with_blocks_and_a_mesh_obstacle(tmp_path):
    ds, stage = run(tmp_path, "blocks_3d", "sph", "domain.cell_size=0.1", "time.duration=0.2",
                    "output.interval=0.1", "time.max_dt=0.01",
                    f"obstacle=[{{mesh = \"{CASES / 'meshes' / 'breakwater.stl'}\"}}]")  # fmt: skip
    check_stage(ds, stage, 0.1)
    check_persistent_ids(ds, UsdGeom.Points(stage.GetPrimAtPath("/root/particles")), 0.1)
    # the three blocks, as cubes where the case puts them
    cube = UsdGeom.Cube(stage.GetPrimAtPath("/root/block_0"))
    box = cube.ComputeWorldBound(0, UsdGeom.Tokens.default_).ComputeAlignedRange()
    np.testing.assert_allclose(box.GetMin(), [2.6, 0.3, 0.0], atol=1e-6)
    np.testing.assert_allclose(box.GetMax(), [2.9, 0.8, 0.45], atol=1e-6)
    assert stage.GetPrimAtPath("/root/block_2").IsValid()
    breakwater = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/root/obstacle_0")).GetPointsAttr().Get(0))
    np.testing.assert_allclose(breakwater.min(axis=0), [2.9739, 0.1789, -0.05], atol=1e-4)  # as in the STL


def test_a_resumed_run_adds_to_the_stage(tmp_path):
    """Ctrl-C, then --resume: the stage keeps the frames before and gains the rest."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "dam.nc"
    args = ["run", "dam_break_2d", "--device", "cpu", "--out", str(out), "--no-preview", "-q", "--export", "usd",
            "--set", "domain.cell_size=0.02", "--set", "time.duration=0.3", "--set", "output.interval=0.01"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "gridwaves", *args, "--checkpoint-every", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    checkpoint = tmp_path / "dam.checkpoint.npz"
    deadline = time.time() + 300
    while not checkpoint.exists():
        assert proc.poll() is None and time.time() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=300) == 130
    stage = Usd.Stage.Open(str(tmp_path / "dam.usdc"))
    before = samples(UsdGeom.Mesh(stage.GetPrimAtPath("/root/surface")).GetPointsAttr())
    del stage
    assert 1 < len(before) < 31
    assert main([*args, "--resume", str(checkpoint)]) == 0
    stage = Usd.Stage.Open(str(tmp_path / "dam.usdc"))
    assert samples(UsdGeom.Mesh(stage.GetPrimAtPath("/root/surface")).GetPointsAttr()) == list(range(31))
    assert stage.GetEndTimeCode() == 30
