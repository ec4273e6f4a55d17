"""Dam-break front Z(T) of one run against Martin & Moyce (1952), as a PNG.

    python postprocess/dam_break.py dam_break_2d_grid.nc [--out front.png] [--threshold 0.0025]

Z = x_front / a and T = n t sqrt(g / a), with the column's base a and height n^2 a
taken from the case stored in the file; the measurements are Table 2 of the paper
(n^2 = 2), kept in gridwaves.analysis.validation.
"""

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # write files, open no window
import matplotlib.pyplot as plt
import numpy as np

import gridwaves.analysis as ga  # also registers ds.gridwaves
from gridwaves.analysis.validation import MARTIN_MOYCE_1952, column_scales, nondimensional_front
from gridwaves.errors import UserError


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", help="a gridwaves output file of a dam-break case (NetCDF)")
    parser.add_argument("--out", help="PNG to write (default: <file>_front.png beside the file)")
    parser.add_argument("--threshold", type=float, default=None, help="least water height at the front (m); "
                        "default half a cell")  # fmt: skip
    args = parser.parse_args()
    out = Path(args.out or Path(args.file).with_name(Path(args.file).stem + "_front.png"))

    ds = ga.open_output(args.file)
    case = ds.gridwaves.case
    _, a, n = column_scales(case)
    front = ds.gridwaves.dam_break_front(threshold=args.threshold)
    T, Z = nondimensional_front(front, case)

    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    ax.plot(T, Z, "-", label=f"{ds.attrs['backend']} (a = {a:g} m, n$^2$ = {n * n:.3g})")
    ax.plot(MARTIN_MOYCE_1952["T"], MARTIN_MOYCE_1952["Z"], "ko", mfc="none",
            label=f"Martin & Moyce (1952), n$^2$ = {MARTIN_MOYCE_1952['n2']:g}")  # fmt: skip
    ax.set(xlabel="T = n t sqrt(g / a)", ylabel="Z = x_front / a", title=ds.attrs["title"],
           xlim=(0, max(np.nanmax(T), MARTIN_MOYCE_1952["T"][-1]) * 1.05))  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    ax.annotate(MARTIN_MOYCE_1952["citation"], (0.01, 0.01), xycoords="figure fraction", fontsize=6, wrap=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    try:
        main()
    except UserError as exc:
        sys.exit(f"error: {exc}")
