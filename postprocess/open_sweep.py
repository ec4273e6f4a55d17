"""A folder of runs (a parameter sweep) opened as one Dataset with open_mfdataset, to PNG.

    python postprocess/open_sweep.py runs/ [--parameter wave.0.height] [--out sweep.png]

Each file becomes one entry along a new dimension ``run``, labelled by the case value
at ``--parameter`` (a dotted key, as for ``gridwaves run --set``). The figure shows
the highest eta in the tank against time for every run. open_mfdataset needs dask.
"""

import argparse
import sys
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # write files, open no window
import matplotlib.pyplot as plt
import xarray as xr

import gridwaves.analysis as ga
from gridwaves.errors import UserError


def case_value(ds, key):
    """The value at a dotted key ("wave.0.height") of the case stored in a file."""
    node = tomllib.loads(ds.attrs["case"])
    for part in key.split("."):
        try:
            node = node[int(part)] if part.isdigit() else node[part]
        except (KeyError, IndexError, TypeError):
            raise UserError(f"--parameter {key}: the case in {ds.encoding['source']} has no such key") from None
    return node


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", help="folder of gridwaves output files (*.nc)")
    parser.add_argument("--parameter", default="wave.0.height", help="case key that labels the runs")
    parser.add_argument("--out", help="PNG to write (default: sweep.png in the folder)")
    args = parser.parse_args()
    folder = Path(args.folder)
    files = sorted(folder.glob("*.nc"))
    if not files:
        raise UserError(f"no .nc files in {folder}")
    out = Path(args.out or folder / "sweep.png")

    def one_run(ds):
        # keep the surface only, on a new "run" dimension labelled by the sweep parameter
        label = Path(ds.encoding["source"]).stem
        ds = ds[["eta"]].expand_dims(run=[label])
        return ds.assign_coords({args.parameter: ("run", [case_value(ds, args.parameter)])})

    # every combine argument spelled out: xarray's defaults for them are changing
    sweep = xr.open_mfdataset(
        files,
        preprocess=one_run,
        combine="nested",
        concat_dim="run",
        data_vars="minimal",
        coords="minimal",
        compat="override",  # grid coordinates: taken from the first file
        join="outer",  # a run that stopped early is padded with missing frames
        combine_attrs="drop_conflicts",  # each file has its own case, history and backend
    )
    highest = ga.with_seconds(sweep.eta.max(["x", "y"]).compute())
    print(f"{sweep.sizes['run']} runs, {sweep.sizes['time']} frames")

    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    for run in highest.run.values:
        line = highest.sel(run=run)
        ax.plot(line.t, line, label=f"{args.parameter} = {line[args.parameter].item()} ({run})")
    ax.set(xlabel="t (s)", ylabel="highest eta in the tank (m)")
    ax.legend(fontsize="small")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    try:
        main()
    except UserError as exc:
        sys.exit(f"error: {exc}")
