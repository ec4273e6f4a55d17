"""``gridwaves run`` on every scene for a few frames at a coarse size, with previews,
mesh and particle export and live control; and its bad arguments."""

import numpy as np
import pytest
import xarray as xr
from PIL import Image

from gridwaves.cli import main
from gridwaves.output.meshes import read_ply
from tests.conftest import CASES

SCENES_2D = ["swell_2d", "plunging_2d", "plunging_fading_2d", "opposite_2d", "overtaking_2d"]
SCENES_3D = ["oblique_3d", "cross_sea_3d", "crossings_3d", "limited_width_3d", "blocks_3d"]
BRIEF = ["--set", "time.duration=0.1", "--set", "output.interval=0.05", "--set", "time.max_dt=0.01"]
COARSE = {2: ["--set", "domain.cell_size=0.04"], 3: ["--set", "domain.cell_size=0.1"]}


def run(tmp_path, scene, *extra):
    dim = 2 if scene.endswith("_2d") else 3
    out = tmp_path / f"{scene}.nc"
    status = main(["run", str(CASES / f"{scene}.toml"), "--device", "cpu", "--out", str(out), *COARSE[dim], *BRIEF,
                   *extra])  # fmt: skip
    return status, out


@pytest.mark.parametrize("scene", SCENES_2D + SCENES_3D)
def test_scene_runs_and_leaves_previews(scene, tmp_path, capsys):
    status, out = run(tmp_path, scene)
    assert status == 0, capsys.readouterr().err
    with xr.open_dataset(out) as ds:
        assert ds.sizes["time"] == 3 and np.isfinite(ds.eta.values).any()
    pngs = sorted((tmp_path / f"{scene}_preview").glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    with Image.open(tmp_path / f"{scene}.gif") as gif:
        assert gif.n_frames == 3
    assert f"{scene}.gif" in capsys.readouterr().out


# the scenes the physics tests do not already run on SPH (tests/physics/test_scenes.py)
SPH_ONLY_HERE = ["plunging_fading_2d", "overtaking_2d", "oblique_3d", "cross_sea_3d", "crossings_3d", "limited_width_3d"]


@pytest.mark.parametrize("scene", SPH_ONLY_HERE)
def test_scene_runs_on_the_sph_backend(scene, tmp_path, capsys):
    status, out = run(tmp_path, scene, "--backend", "sph", "--no-preview")
    assert status == 0, capsys.readouterr().err
    with xr.open_dataset(out) as ds:
        assert ds.backend == "sph" and ds.sizes["time"] == 3
        assert np.isfinite(ds.eta.values).any() and ds.particle_count.values[0] > 1000
        # incompressible to the solver's tolerance, and no water lost from the start
        assert np.all(ds.density_error.values < 1e-3)
        assert np.all(np.abs(ds.water_volume.values / ds.water_volume.values[0] - 1.0) < 0.01)


def test_both_backends_write_the_same_variables_on_the_same_grid(tmp_path, capsys):
    # comparing SPH and grid is a subtraction: same names, dimensions and coordinates
    files = {}
    for backend in ("grid", "sph"):
        (tmp_path / backend).mkdir()
        status, files[backend] = run(tmp_path / backend, "plunging_2d", "--backend", backend, "--no-preview")
        assert status == 0, capsys.readouterr().err
    with xr.open_dataset(files["grid"]) as grid, xr.open_dataset(files["sph"]) as sph:
        assert grid.backend == "grid" and sph.backend == "sph"
        assert set(grid.variables) == set(sph.variables)
        assert all(grid[name].dims == sph[name].dims for name in grid.variables)
        for name in ("x", "y", "z", "time"):
            np.testing.assert_array_equal(grid[name].values, sph[name].values)
    # the gauges: the same stations and variables (each backend steps at its own times)
    with xr.open_dataset(files["grid"], group="series") as grid, xr.open_dataset(files["sph"], group="series") as sph:
        assert set(grid.variables) == set(sph.variables)
        np.testing.assert_array_equal(grid["station"].values, sph["station"].values)


@pytest.mark.parametrize("scene", ["plunging_2d", "oblique_3d"])
def test_mesh_and_particle_export_every_frame(scene, tmp_path, capsys):
    status, _ = run(tmp_path, scene, "--no-preview", "--export-mesh", "--export-particles")
    assert status == 0, capsys.readouterr().err
    assert not (tmp_path / f"{scene}_preview").exists() and not (tmp_path / f"{scene}.gif").exists()
    for n in range(3):
        vertex, faces = read_ply(tmp_path / f"{scene}_mesh" / f"frame_{n:04d}.ply")
        assert faces is not None and len(faces) > 100 and np.all(np.isfinite(vertex["z"]))
        # the water never rises far above its still level in a tenth of a second
        assert 0.0 <= vertex["z"].min() and vertex["z"].max() < 0.35
        particles, none = read_ply(tmp_path / f"{scene}_particles" / f"frame_{n:04d}.ply")
        assert none is None and len(particles["x"]) > 100 and {"vx", "vy", "vz", "speed"} <= set(particles)


def test_control_file_changes_the_waves_and_a_bad_one_is_reported(tmp_path, capsys):
    control = tmp_path / "live.toml"
    control.write_text("[[wave]]\nheight = 0.3\ncelerity = 2.0\nx_shoal = 0.5\n")
    status, out = run(tmp_path, "plunging_2d", "--no-preview", "--control", str(control))
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "live control: t = 0 s" in captured.err and "height 0.24 -> 0.3" in captured.err
    replay = (tmp_path / "plunging_2d_replay.toml").read_text()
    assert "height = 0.3" in replay and "height = 0.24" not in replay  # replaced before the first step
    with xr.open_dataset(out) as ds:
        assert "live control: t = 0 s" in ds.history

    control.write_text("[[wave]]\nheight = 0.3\n")  # no speed: invalid
    status, _ = run(tmp_path, "plunging_2d", "--no-preview", "--control", str(control))
    err = capsys.readouterr().err
    assert status == 0
    lines = [line for line in err.splitlines() if "control file" in line]
    assert len(lines) == 1 and "wave[0]" in lines[0] and "celerity" in lines[0]
    assert "keeping the previous waves" in lines[0] and "Traceback" not in err


@pytest.mark.parametrize("args, needle", [
    (["--preview-every", "0"], "--preview-every 0: must be at least 1"),
    (["--control", "no/such/folder/live.toml"], "--control no/such/folder/live.toml: folder no/such/folder does not exist"),
])  # fmt: skip
def test_bad_run_arguments_exit_2_with_one_message(args, needle, tmp_path, capsys):
    status, _ = run(tmp_path, "plunging_2d", *args)
    err = capsys.readouterr().err
    assert status == 2 and needle in err and "Traceback" not in err
