"""A dam-break surge against a mesh obstacle (an STL file): no water enters it, on either backend.

The same guarantee as the boxes' (tests/physics/test_scenes.py): no SPH particle inside
the obstacle, no FLIP particle deeper than half a cell (the grid resolves a solid face to
within that). Inside is decided from the shapes' own half-spaces, not from the code under test.
"""

import numpy as np
import pytest

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.case import load_case
from tests.conftest import CASES, run_to_file
from tests.meshes import depth_in_polygon, depth_in_rotated_box, prism, rotated_box

BREAKWATER = [[0.25, 0.0], [0.40, 0.0], [0.35, 0.07], [0.30, 0.07]]  # (x, z), m: a trapezoid, 7 cm high
CENTRE, HALF, ANGLE = np.array([0.36, 0.15, 0.06]), np.array([0.04, 0.07, 0.06]), 35.0


def run(tmp_path, backend, device, case_text, mesh, cell, duration):
    mesh.export(tmp_path / "obstacle.stl")
    path = tmp_path / "case.toml"
    path.write_text(case_text + '\n[[obstacle]]\nmesh = "obstacle.stl"\n')
    case = load_case(path, [f"domain.cell_size={cell}", f"time.duration={duration}", "output.interval=0.05",
                            "time.max_dt=0.005", 'output.fields=["eta", "particles"]'])  # fmt: skip
    ds, _ = run_to_file(case, backend, tmp_path / f"{backend}.nc", device)
    return ds.load()


def particle_points(ds, k):
    p = ds.gridwaves.particles(k)
    return np.stack([p.particle_x.values, p.particle_y.values, p.particle_z.values], axis=1)


@pytest.mark.parametrize("backend", ["grid", "sph"])
def test_2d_surge_over_a_mesh_breakwater(backend, cpu, tmp_path):
    cell = 0.01
    ds = run(tmp_path, backend, cpu, (CASES / "dam_break_2d.toml").read_text(), prism(BREAKWATER, -0.5, 0.5),
             cell, 0.5)  # fmt: skip
    allowed = {"grid": 0.5 * cell, "sph": 0.0}[backend]
    reached = False
    for k in range(ds.sizes["time"]):
        x = particle_points(ds, k)
        depth = depth_in_polygon(BREAKWATER, x[:, 0], x[:, 2])
        assert depth.max() <= allowed, f"frame {k}: a particle {depth.max():.4f} m inside the breakwater"
        reached |= bool(np.any((x[:, 0] > 0.40) & (x[:, 2] < 0.05)))  # water got past it, over the crest
    assert reached


@pytest.mark.parametrize("backend", ["grid", "sph"])
def test_3d_surge_against_a_turned_box(backend, cpu, tmp_path):
    text = (CASES / "dam_break_2d.toml").read_text().replace("dimensions = 2", "dimensions = 3\nwidth = 0.3")
    text = text.replace("min = [0.0, 0.0]", "min = [0.0, 0.0, 0.0]").replace("max = [0.1, 0.2]", "max = [0.1, 0.3, 0.2]")
    cell = 0.03
    ds = run(tmp_path, backend, cpu, text, rotated_box(CENTRE, HALF, ANGLE), cell, 0.4)
    allowed = {"grid": 0.5 * cell, "sph": 0.0}[backend]
    touched = False
    for k in range(ds.sizes["time"]):
        x = particle_points(ds, k)
        depth = depth_in_rotated_box(x, CENTRE, HALF, ANGLE)
        assert depth.max() <= allowed, f"frame {k}: a particle {depth.max():.4f} m inside the box"
        touched |= bool(np.any(depth > -cell))  # the surge reaches the box's faces
    assert touched
