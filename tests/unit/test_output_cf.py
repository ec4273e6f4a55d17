"""The output files pass the IOOS compliance checker's CF suite.

The checker (PyPI: compliance-checker) runs offline with its own copy of the CF
standard-name table and UDUNITS; it checks Conventions, units, standard names,
coordinate axes and bounds, time units and calendar, fill values and the timeSeries
structure of the gauges. Its newest CF suite is 1.11 while the files say CF-1.12, so
the one finding allowed is that the Conventions attribute does not name 1.11.
"""

from pathlib import Path

import numpy as np
import pytest

from gridwaves.case import case_from_toml, load_case
from gridwaves.output.netcdf import particle_frame_path
from gridwaves.synthetic import solitary_surface, write_run

checker = pytest.importorskip("compliance_checker.suite", reason="the CF check needs compliance-checker")
from compliance_checker.cf.cf_1_11 import CF1_11Check  # noqa: E402  (only once the skip has passed)

CASES = Path(__file__).resolve().parents[2] / "cases"
SUITE = "cf:1.11"
VERSION_LAG = '§2.6.1 Conventions global attribute does not contain "CF-1.11"'
# face velocities bring SGRID's grid topology, whose cf_role the CF suite does not know
SGRID_ROLE = "grid_topology is not a valid cf_role value. It must be one of timeseries_id, profile_id, trajectory_id"


def cf_findings(path):
    """Every message of a failed CF check, errors and warnings alike."""
    suite = checker.CheckSuite()
    suite.checkers = {SUITE: CF1_11Check}  # this instance runs the CF suite alone
    results, errors = suite.run_all(suite.load_dataset(str(path)), [SUITE], skip_checks=[])[SUITE]
    assert not errors, errors
    return [msg for r in results if r.value[0] < r.value[1] for msg in r.msgs]


def test_2d_file_with_every_field_gauges_faces_and_particles_is_cf(tmp_path):
    fields = 'output.fields=["eta", "h", "velocity", "face_velocity", "phi", "pressure", "particles"]'
    case = load_case(CASES / "plunging_2d.toml", ["time.duration=0.1", fields])
    path = write_run(tmp_path / "a.nc", case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2), dt=0.01)
    assert cf_findings(path) == [VERSION_LAG, SGRID_ROLE]
    assert cf_findings(particle_frame_path(path, 2)) == [VERSION_LAG]  # a frame's particles, in a file of their own


def test_3d_file_over_a_dry_beach_is_cf(tmp_path):
    case = case_from_toml("""
        [domain]
        dimensions = 3
        length = 1.0
        width = 0.2
        height = 0.2
        cell_size = 0.02
        [water]
        level = 0.1
        [bed]
        profile = [[0.0, 0.0], [0.5, 0.0], [1.0, 0.15]]
        [time]
        duration = 0.05
        max_dt = 0.01
        [output]
        interval = 0.05
        fields = ["eta", "h", "velocity", "phi", "pressure"]
        gauges = [[0.3, 0.1], [0.95, 0.1]]
    """)
    path = write_run(tmp_path / "b.nc", case, lambda t, x, y, z: z - 0.1 + 0.0 * np.asarray(y), backend="sph")
    assert cf_findings(path) == [VERSION_LAG]
