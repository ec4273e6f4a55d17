"""Two runs of one case side by side, with plain xarray: eta(x, t) of each and their difference.

    python postprocess/compare_backends.py plunging_2d_grid.nc plunging_2d_sph.nc [--out cmp.png]

b is interpolated onto a's frame times (and onto a's grid, if the grids differ).
``gridwaves compare`` does this and more (crest paths, breaking, gauges, a JSON of
the metrics); this script shows the few xarray lines it rests on.
"""

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # write files, open no window
import matplotlib.pyplot as plt
import numpy as np

import gridwaves.analysis as ga  # also registers ds.gridwaves
from gridwaves.errors import UserError


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", help="first output file (NetCDF)")
    parser.add_argument("b", help="second output file, of the same case")
    parser.add_argument("--out", help="PNG to write (default: <a>_vs_<b>.png beside a)")
    args = parser.parse_args()
    out = Path(args.out or Path(args.a).with_name(f"{Path(args.a).stem}_vs_{Path(args.b).stem}.png"))

    a, b = ga.open_output(args.a), ga.open_output(args.b)
    # eta along the middle of the tank (2D runs have a single y), b on a's times and x
    eta_a = a.eta.isel(y=a.sizes["y"] // 2)
    eta_b = b.eta.isel(y=b.sizes["y"] // 2).interp(time=eta_a.time, x=eta_a.x)
    diff = eta_b - eta_a
    print(f"eta: RMS difference {float(np.sqrt((diff**2).mean())):.4g} m, largest {float(abs(diff).max()):.4g} m")
    for i, wave in enumerate(a.gridwaves.waves):
        ca, cb = a.gridwaves.celerity(i).item(), b.gridwaves.celerity(i).item()
        print(f"{wave.name}: celerity {ca:.4g} m/s ({a.attrs['backend']}) vs {cb:.4g} m/s ({b.attrs['backend']})")

    fig, axes = plt.subplots(1, 3, figsize=(15, 5), sharey=True, layout="constrained")
    limit = float(max(abs(eta_a).max(), abs(eta_b).max()))
    for ax, eta, ds in ((axes[0], eta_a, a), (axes[1], eta_b, b)):
        ga.with_seconds(eta).plot(x="x", y="t", ax=ax, cmap="RdBu_r", vmin=-limit, vmax=limit)
        ax.set_title(f"{Path(ds.encoding['source']).name} ({ds.attrs['backend']})")
    ga.with_seconds(diff).plot(x="x", y="t", ax=axes[2], cmap="PuOr_r", center=0.0)
    axes[2].set_title("b - a")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    try:
        main()
    except UserError as exc:
        sys.exit(f"error: {exc}")
