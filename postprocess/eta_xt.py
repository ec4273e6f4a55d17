"""eta(x, t) of one run as a PNG, with the tracked crest of each wave and the breaking onset.

    python postprocess/eta_xt.py plunging_2d_grid.nc [--out eta.png] [--forcing] [--no-tracks]

--forcing draws each wave's forcing crest x_c(t) as well; --no-tracks leaves out the
tracked crests, which follow the higher crest where two waves' crests meet (overtaking).

3D runs are drawn along the middle of the tank (2D runs have a single y).
"""

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # write files, open no window
import matplotlib.pyplot as plt

import gridwaves.analysis as ga  # also registers ds.gridwaves
from gridwaves.errors import UserError


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", help="a gridwaves output file (NetCDF)")
    parser.add_argument("--out", help="PNG to write (default: <file>_eta_xt.png beside the file)")
    parser.add_argument("--forcing", action="store_true", help="draw each wave's forcing crest x_c(t)")
    parser.add_argument("--no-tracks", action="store_true", help="leave out the tracked crests")
    args = parser.parse_args()
    out = Path(args.out or Path(args.file).with_name(Path(args.file).stem + "_eta_xt.png"))

    ds = ga.open_output(args.file)
    eta = ga.with_seconds(ds.eta.isel(y=ds.sizes["y"] // 2))

    fig, ax = plt.subplots(figsize=(9, 6), layout="constrained")
    eta.plot(x="x", y="t", ax=ax, cmap="RdBu_r", center=0.0, cbar_kwargs={"label": "eta (m)"})
    for i, wave in enumerate(ds.gridwaves.waves):
        along = math.cos(math.radians(wave.direction))  # crest positions are along the wave's direction: back to x
        if args.forcing:
            ax.plot(wave.origin[0] + wave.crest_position(eta.t.values) * along, eta.t, ":", color=f"C{i}",
                    label=f"{wave.name} forcing crest")  # fmt: skip
        if not args.no_tracks:
            path = ds.gridwaves.crest_path(i)
            ax.plot(wave.origin[0] + path * along, path.t, "k--", label=f"{wave.name} crest")
    onset = ds.gridwaves.breaking_onset() if "surface_crossings" in ds else None
    if onset is not None:
        ax.plot(onset.x, onset.time, "y*", ms=14, mec="k", label=f"breaking onset, t = {onset.time:.2f} s")
    if ds.gridwaves.waves or onset is not None:
        ax.legend(loc="upper left")
    ax.set(xlabel="x (m)", ylabel="t (s)", title=f"{ds.attrs['case_name']} ({ds.attrs['backend']})")
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    try:
        main()
    except UserError as exc:
        sys.exit(f"error: {exc}")
