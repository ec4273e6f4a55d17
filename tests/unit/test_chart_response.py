"""Response maps: layout, the measures of each member, the Froude and H / d labels and the
convergence table, from sweep folders whose member files the real writer made of prescribed
surfaces (their records hold no response, so the chart measures the files itself)."""

import math

import pandas as pd
import pytest
import xarray as xr

from gridwaves.analysis.response import measure_response
from gridwaves.charts.response import chart_response, map_layout
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface
from gridwaves.sweep.summary import open_summary
from tests.unit.test_analysis_response import LEVEL, with_lip
from tests.unit.test_charts import make_sweep

G, D = 9.81, 0.2
# crest speed (m/s) of each member's prescribed surface, by (cell size, omega)
SPEEDS = {(0.04, 0.0014): 1.2, (0.04, 0.0028): 1.5, (0.02, 0.0014): 1.3, (0.02, 0.0028): 1.55}


def test_maps_measure_each_member_and_compare_two_cell_sizes(tmp_path):
    def surfaces(m):
        cell, omega = m.case.spec.domain.cell_size, m.case.spec.wave[0].omega
        if (cell, omega) == (0.02, 0.0028):  # the finer run of the fast forcing plunges
            return with_lip(0.1), 0.0
        return solitary_surface(LEVEL, 0.08, LEVEL, SPEEDS[(cell, omega)], 0.5), 0.0

    out = make_sweep(tmp_path, """
[set]
"time.duration" = 1.0
"time.max_dt" = 0.01
"output.interval" = 0.05
"output.fields" = ["eta"]
"output.gauges" = []
[[axis]]
key = "wave.0.omega"
values = [0.0014, 0.0028]
[[axis]]
key = "domain.cell_size"
values = [0.04, 0.02]
""", "plunging_2d.toml", surfaces)
    assert map_layout(open_summary(out)) == ("wave.0.omega", None, ["domain.cell_size"])
    png = chart_response(out)
    assert png == out / "response.png" and png.stat().st_size > 10_000
    data = pd.read_csv(out / "response.csv").set_index(["domain.cell_size", "wave.0.omega"])
    for (cell, omega), row in data.iterrows():
        with xr.open_dataset(out / row["file"]) as ds:
            truth = measure_response(ds)
        assert row["crest_speed"] == pytest.approx(truth.crest_speed, rel=1e-5)  # the CSV keeps 6 digits
        assert row["breaker_type"] == truth.breaker_type
        assert row["celerity"] == pytest.approx(omega / 0.001)
        assert row["froude"] == pytest.approx(omega / 0.001 / math.sqrt(G * D))
        assert row["height_ratio"] == pytest.approx(0.24 / D)
    assert data.loc[(0.02, 0.0028), "breaker_type"] == "plunging"
    assert data.loc[(0.04, 0.0028), "breaker_type"] == "none"
    assert data.loc[(0.04, 0.0014), "crest_speed"] == pytest.approx(1.2, rel=0.02)
    conv = pd.read_csv(out / "response_convergence.csv")
    assert len(conv) == 1 and conv.loc[0, "cell_size"] == 0.04 and conv.loc[0, "finer_cell_size"] == 0.02
    assert conv.loc[0, "cells"] == 2 and conv.loc[0, "type_changes"] == 1
    # the surfaces' speeds differ by 0.1 (slow) and 0.05 (fast) m/s between the sizes
    assert conv.loc[0, "max_abs_crest_speed"] == pytest.approx(0.1, abs=0.02)


def test_a_sweep_without_a_varied_parameter_is_refused(tmp_path):
    out = make_sweep(tmp_path, """
[set]
"time.duration" = 0.1
"output.fields" = ["eta"]
"output.gauges" = []
[[axis]]
key = "wave.0.height"
values = [0.2]
""", "plunging_2d.toml", lambda m: (solitary_surface(LEVEL, 0.08, LEVEL, 1.5, 0.5), 0.0))
    with pytest.raises(UserError, match="varies no parameter besides the backend"):
        chart_response(out)
