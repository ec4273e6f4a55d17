"""Names of the dimensions and variables in gridwaves output files.

The writer (``netcdf.py``) and the readers (``gridwaves.analysis``) both use these, so
a rename happens in one place. docs/output_format.md describes each one.
"""

# dimensions and their coordinates; 2D cases have y of length 1
TIME = "time"
X = "x"
Y = "y"
Z = "z"
BOUNDS = "nv"
TIME_BOUNDS = "time_bnds"  # an averaged output's interval of each frame

# static fields
BED = "bed_elevation"
SOLID = "solid_mask"

# surface fields per frame, (time, y, x)
ETA = "eta"
H = "h"
CROSSINGS = "surface_crossings"

# volume fields per frame, (time, z, y, x)
U = "u"
V = "v"
W = "w"
PHI = "phi"
PRESSURE = "pressure"

# face velocities (MAC layout, SGRID): each component on the faces normal to its axis,
# along the face dimensions X_FACE ... (n + 1 faces, at i * cell_size)
X_FACE = "x_face"
Y_FACE = "y_face"
Z_FACE = "z_face"
U_FACE = "u_face"
V_FACE = "v_face"
W_FACE = "w_face"
GRID_TOPOLOGY = "grid"  # the SGRID topology variable

# time series sampled every step (gauges, probes), in the group SERIES of the field file,
# along its own time axis SERIES_TIME; a merged Dataset (analysis.open_merged) renames
# that axis to MERGED_SERIES_TIME, beside the frames' time
SERIES = "series"
SERIES_TIME = "time"
MERGED_SERIES_TIME = "series_time"
STATION = "station"
STATION_NAME = "station_name"
STATION_X = "station_x"
STATION_Y = "station_y"
GAUGE_ETA = "gauge_eta"
PROBE = "probe"
PROBE_NAME = "probe_name"
PROBE_POSITION = ("probe_x", "probe_y", "probe_z")
PROBE_VELOCITY = ("probe_u", "probe_v", "probe_w")
PROBE_PRESSURE = "probe_pressure"
BODY = "body"  # the blocks, then the mesh obstacles (gridwaves.loads)
BODY_NAME = "body_name"
BODY_CENTRE = ("body_x", "body_y", "body_z")
FORCE = ("force_x", "force_y", "force_z")
MOMENT = ("moment_x", "moment_y", "moment_z")

# particles: a file per frame beside the output, along obs; the output file counts them
OBS = "obs"
FRAME_COUNT = "frame_count"
PARTICLE_POSITION = ("particle_x", "particle_y", "particle_z")
PARTICLE_VELOCITY = ("particle_u", "particle_v", "particle_w")
