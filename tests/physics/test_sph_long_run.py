"""A long run keeps its water: the 2D plunging breaker for 60 s at reduced size (SPH backend).

The solver's ``water_volume`` (sum V0 / max(rho / rho0, 1)) cannot drift by more than the
mean density error, which ``health()`` already holds under 1 %; the volume checked here is
the one the output shows, the area under the written surface h.
"""

import numpy as np

from gridwaves.analysis import particle_frame
from gridwaves.sph.boundary import fluid_region_distance
from tests.conftest import case_with, run_to_file

SPACING = 0.03  # m: 7 particle rows over the 0.2 m depth, 1400 particles


def test_sixty_seconds_of_plunging_breaker_keep_the_volume(cpu, tmp_path):
    case = case_with("plunging_2d.toml", f"domain.cell_size={SPACING}", f"sph.spacing={SPACING}",
                     "time.duration=60.0", "time.max_dt=0.01", "output.interval=1.0",
                     'output.fields=["eta", "h", "particles"]', "output.gauges=[]")  # fmt: skip
    ds, solver = run_to_file(case, "sph", tmp_path / "long.nc", cpu)
    assert ds.sizes["time"] == 61
    # the area under h is the water's only where the surface is single-valued (no air
    # under an overturned crest, no drops above it)
    single = (ds.surface_crossings.values <= 1).all(axis=(1, 2))
    assert single[0] and single.sum() > 50
    area = ds.h.values[single, 0, :].sum(axis=1) * SPACING
    assert abs(area[0] / (ds.particle_count.values[0] * SPACING**2) - 1.0) < 0.01  # the surface sees the particles
    drift = np.abs(area / area[0] - 1.0).max()
    assert drift < 0.01, f"volume drift {100 * drift:.2f}%"
    # no particle inside the walls or the bed in any frame
    frames = [particle_frame(ds, k) for k in range(ds.sizes["time"])]
    x = np.concatenate([np.stack([p.particle_x.values, p.particle_y.values, p.particle_z.values], axis=1)
                        for p in frames])  # fmt: skip
    assert np.isfinite(x).all() and fluid_region_distance(case, x).min() >= 0.0
