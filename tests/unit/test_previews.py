"""Previews: the views put water, solids and air where a prescribed scene has them, and
a run writes a PNG every N frames and an animation of them."""

import numpy as np
import pytest
from PIL import Image

from gridwaves.case import load_case
from gridwaves.output.previews import AIR, SOLID, WATER, Previews, solid_cells, view
from gridwaves.synthetic import cell_centres, solitary_surface, write_run
from tests.conftest import CASES

LEVEL, HEIGHT = 0.2, 0.08
BLOCK = ([1.0, 0.4, 0.0], [1.4, 0.8, 0.3])  # (x, y, z) corners, m: it stands out of the water


def three_d_case(*overrides):
    """The plunging scene made 3D on a quick grid, with one block standing in it."""
    return load_case(CASES / "plunging_2d.toml", [
        "domain.dimensions=3", "domain.length=2.0", "domain.width=1.2", "domain.height=0.4",
        "domain.cell_size=0.05", "sponge=[]", "output.gauges=[]", f"block=[{{min = {BLOCK[0]}, max = {BLOCK[1]}}}]",
        "time.duration=0.2", "time.max_dt=0.01", "output.interval=0.05", *overrides])  # fmt: skip


def prescribed_views(case, t=0.1):
    """Side and top views of a solitary wave at time t, as the previews compute them."""
    indicator = solitary_surface(LEVEL, HEIGHT, 0.2, 1.5, 0.6)
    x, y, z = cell_centres(case)
    phi = np.broadcast_to(indicator(t, x[:, None, None], y[None, :, None], z[None, None, :]), case.spec.domain.shape)
    solid = solid_cells(case)
    wet = (phi < 0) & ~solid
    speed = np.where(wet, x[:, None, None], np.nan)  # a speed we can recognise: x itself
    return view(speed, wet, solid, axis=1), view(speed, wet, solid, axis=2, reverse=True), (x, y, z)


def test_side_view_shows_the_water_up_to_its_surface_and_the_block_in_front():
    case = three_d_case()
    (kind, speed), _, (x, _, z) = prescribed_views(case)
    eta = HEIGHT / np.cosh(np.sqrt(3 * HEIGHT / (4 * 0.2**3)) * (x - 0.6 - 1.5 * 0.1)) ** 2
    top_of_water = np.array([z[kind[i] == WATER].max() for i in range(x.size)])
    h = case.spec.domain.cell_size
    # the highest water pixel of each column lies within a cell below the surface
    assert np.all(top_of_water <= LEVEL + eta + 1e-9)
    assert np.all(top_of_water > LEVEL + eta - h)
    # the block stands behind the water at y = 0: seen above the water, up to its top
    block_x = (x > BLOCK[0][0]) & (x < BLOCK[1][0])
    above_water = (z[None, :] > LEVEL + eta[:, None]) & (z[None, :] < BLOCK[1][2])
    assert np.all(kind[block_x][above_water[block_x]] == SOLID)
    assert np.all(kind[block_x][:, z > BLOCK[1][2] + h] == AIR)
    assert not np.any(kind[~block_x] == SOLID)
    # water pixels carry the speed of the cell they show (here its x)
    water = kind == WATER
    np.testing.assert_allclose(speed[water], np.broadcast_to(x[:, None], kind.shape)[water])
    assert np.all(np.isnan(speed[~water]))


def test_top_view_sees_the_block_top_and_water_everywhere_else():
    case = three_d_case()
    _, (kind, _), (x, y, _) = prescribed_views(case)
    inside = ((x[:, None] > BLOCK[0][0]) & (x[:, None] < BLOCK[1][0])
              & (y[None, :] > BLOCK[0][1]) & (y[None, :] < BLOCK[1][1]))  # fmt: skip
    assert np.all(kind[inside] == SOLID)
    assert np.all(kind[~inside] == WATER)


def test_previews_every_n_frames_and_an_animation_of_them(tmp_path):
    case = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.04", "time.duration=0.45", "time.max_dt=0.01"])
    previews = Previews(case, tmp_path / "run_preview", tmp_path / "run", every=3)
    write_run(tmp_path / "run.nc", case, solitary_surface(LEVEL, HEIGHT, 0.2, 1.5, 1.0), on_frame=previews)
    movie = previews.close()
    names = sorted(p.name for p in (tmp_path / "run_preview").iterdir())
    assert names == ["frame_0000.png", "frame_0003.png", "frame_0006.png", "frame_0009.png"]  # 10 frames
    sizes = {Image.open(tmp_path / "run_preview" / n).size for n in names}
    assert len(sizes) == 1
    with Image.open(movie) as gif:
        assert movie == tmp_path / "run.gif" and gif.n_frames == len(names) and gif.size == sizes.pop()
        # real time: a preview every 3 frames of 0.05 s
        assert gif.info["duration"] == pytest.approx(150, abs=1)


def test_three_d_previews_have_a_side_and_a_top_view(tmp_path):
    case = three_d_case("block=[]")
    previews = Previews(case, tmp_path / "p", tmp_path / "p", every=1)
    write_run(tmp_path / "p.nc", case, solitary_surface(LEVEL, HEIGHT, 0.2, 1.5, 0.6), on_frame=previews)
    previews.close()
    with Image.open(tmp_path / "p" / "frame_0000.png") as png:
        width, height = png.size
    flat = load_case(CASES / "plunging_2d.toml", ["domain.cell_size=0.05", "domain.length=2.0", "domain.height=0.4",
                                                  "sponge=[]", "output.gauges=[]", "time.duration=0.2"])  # fmt: skip
    side_only = Previews(flat, tmp_path / "q", tmp_path / "q", every=1)
    write_run(tmp_path / "q.nc", flat, solitary_surface(LEVEL, HEIGHT, 0.2, 1.5, 0.6), on_frame=side_only)
    with Image.open(tmp_path / "q" / "frame_0000.png") as png:
        # the top view of a 1.2 m wide tank adds more than a third to the picture's height
        assert png.size[0] == width and height > 1.3 * png.size[1]
