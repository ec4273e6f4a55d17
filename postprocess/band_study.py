"""The narrow band against full FLIP on the grid backend: each scene twice, band on and off.

    python postprocess/band_study.py --out band_study [--scenes oblique_3d blocks_3d ...] [--device cuda] [--reseeded]

Per scene and mode it records, every output interval: the water volume's drift from the
start, the particle count and eta. It writes ``band_study.json`` and ``band_study.md``
(the table docs/grid_solver.md shows) into --out: particles, largest volume drift, eta RMS
of the band run against the full-FLIP run (largest and mean over frames), wall seconds.
With --reseeded, a third run per scene (full FLIP, the case's seed + 1) gives the eta RMS
that particle noise alone makes, the yardstick for the band's.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gridwaves.case import load_case
from gridwaves.simulation import Simulation

CASES = Path(__file__).resolve().parents[1] / "cases"
SCENES = ("oblique_3d", "blocks_3d", "limited_width_3d", "cross_sea_3d", "crossings_3d")


def run(scene, mode, device, overrides, until=None):
    """One run: per frame the volume drift (%), the particle count and eta; and its wall seconds."""
    sim = Simulation(CASES / f"{scene}.toml", device=device, overrides=[f'grid.narrow_band="{mode}"', *overrides])
    interval = sim.case.spec.output.interval
    until = sim.case.spec.time.duration if until is None else until
    start = time.perf_counter()
    v0 = sim.diagnostics()["water_volume"]
    drift, counts, etas = [], [], []
    for n in range(1, int(round(until / interval)) + 1):
        while sim.time < n * interval - 1e-9:
            sim.step(towards=n * interval)
        d = sim.diagnostics()
        drift.append(100.0 * (d["water_volume"] / v0 - 1.0))
        counts.append(d["particle_count"])
        etas.append(np.asarray(sim.eta(), dtype=np.float64))
    return {"drift": drift, "counts": counts, "eta": etas, "wall_s": time.perf_counter() - start,
            "device": str(sim.device)}  # fmt: skip


def eta_rms_mm(a, b):
    """RMS difference of eta between two runs, frame by frame: largest and mean over frames (mm)."""
    rms = [float(np.sqrt(np.nanmean((x - y) ** 2))) for x, y in zip(a["eta"], b["eta"])]
    return {"max": 1e3 * max(rms), "mean": 1e3 * float(np.mean(rms))}


def compare(scene, device, overrides, until, reseeded=False):
    """Band against full FLIP; with ``reseeded``, also full FLIP against itself seeded anew
    (the case's seed + 1), the difference that FLIP's own particle noise makes."""
    full = run(scene, "off", device, overrides, until)
    band = run(scene, "on", device, overrides, until)
    row = {"scene": scene, "device": full["device"]}
    for name, r in (("full", full), ("band", band)):
        worst = max(r["drift"], key=abs)
        row[name] = {"particles": [min(r["counts"]), max(r["counts"])], "volume_drift_pct": worst,
                     "wall_s": round(r["wall_s"], 1)}  # fmt: skip
    row["eta_rms_mm"] = eta_rms_mm(band, full)
    if reseeded:
        seed = load_case(CASES / f"{scene}.toml", list(overrides)).spec.seed
        other = run(scene, "off", device, [*overrides, f"seed={seed + 1}"], until)
        row["eta_rms_reseeded_mm"] = eta_rms_mm(other, full)
    return row


def markdown(rows):
    reseeded = any("eta_rms_reseeded_mm" in r for r in rows)
    lines = ["| scene | particles, full / band | volume, full / band | eta RMS, max / mean | wall s, full / band |"
             + (" eta RMS, full reseeded, max / mean |" if reseeded else ""),
             "| --- | --- | --- | --- | --- |" + (" --- |" if reseeded else "")]  # fmt: skip
    for r in rows:
        f, b = r["full"], r["band"]
        particles = f"{f['particles'][1] / 1e6:.2f}M / {b['particles'][0] / 1e6:.2f}-{b['particles'][1] / 1e6:.2f}M"
        volume = f"{f['volume_drift_pct']:+.2f} / {b['volume_drift_pct']:+.2f} %"
        eta = f"{r['eta_rms_mm']['max']:.1f} / {r['eta_rms_mm']['mean']:.1f} mm"
        line = f"| `{r['scene']}` | {particles} | {volume} | {eta} | {f['wall_s']} / {b['wall_s']} |"
        if "eta_rms_reseeded_mm" in r:
            line += f" {r['eta_rms_reseeded_mm']['max']:.1f} / {r['eta_rms_reseeded_mm']['mean']:.1f} mm |"
        lines.append(line)
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for band_study.json and band_study.md")
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), help="case names in cases/")
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the first GPU, else the CPU)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="case override, for all runs")
    parser.add_argument("--until", type=float, help="simulated seconds (default: each case's duration)")
    parser.add_argument("--reseeded", action="store_true",
                        help="also run full FLIP seeded anew, for the eta difference particle noise alone makes")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene in args.scenes:
        rows.append(compare(scene, args.device, args.set, args.until, args.reseeded))
        print(json.dumps(rows[-1]), flush=True)
        # written after every scene: what has run is kept
        (out / "band_study.json").write_text(json.dumps(rows, indent=1))
        (out / "band_study.md").write_text(markdown(rows))
    print(markdown(rows))


if __name__ == "__main__":
    main()
