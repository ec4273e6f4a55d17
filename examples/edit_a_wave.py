"""A notebook session as a script: run a case, make its wave higher, run on, draw eta(x, t).

    python examples/edit_a_wave.py [--out edit_a_wave.png] [--device cpu] [--set domain.cell_size=0.04]

The plunging breaker runs for 0.8 s with the case's wave (H = 0.24 m), then the same
wave goes on at H = 0.3 m until 1.6 s. The figure shows eta(x, t) over both parts with
the time of the edit marked; the crest that runs to the right grows after it.
docs/python_api.md walks through the same steps.
"""

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # write files, open no window
import matplotlib.pyplot as plt

import gridwaves
import gridwaves.analysis as ga
from gridwaves.errors import UserError

ROOT = Path(__file__).resolve().parents[1]
EDIT_AT = 0.8  # s
UNTIL = 1.6  # s


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="edit_a_wave.png", help="PNG to write (default: edit_a_wave.png here)")
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the first GPU, else the CPU)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a case value, as gridwaves run --set does")  # fmt: skip
    args = parser.parse_args(argv)

    sim = gridwaves.Simulation(ROOT / "cases" / "plunging_2d.toml", backend="grid", device=args.device,
                               overrides=args.overrides)  # fmt: skip
    sim.run(until=EDIT_AT)
    print(f"t = {sim.time:.2f} s: wave height {sim.waves[0].height} m, largest eta {sim.eta().max():.3f} m")
    sim.edit_wave(0, height=0.3)  # validated like the case file; applies from the next step
    ds = sim.run(until=UNTIL)
    print(f"t = {sim.time:.2f} s: wave height {sim.waves[0].height} m, largest eta {sim.eta().max():.3f} m")

    eta = ga.with_seconds(ds.eta.isel(y=0))
    fig, ax = plt.subplots(figsize=(9, 6), layout="constrained")
    eta.plot(x="x", y="t", ax=ax, cmap="RdBu_r", center=0.0, cbar_kwargs={"label": "eta (m)"})
    ax.axhline(EDIT_AT, color="k", ls="--", label="height 0.24 -> 0.3 m")
    ax.set(xlabel="x (m)", ylabel="t (s)", title=f"{ds.title}: a wave edited at t = {EDIT_AT} s")
    ax.legend(loc="upper left")
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")
    return ds


if __name__ == "__main__":
    try:
        main()
    except UserError as exc:  # a bad --set or --device: its message, no traceback
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_status)
