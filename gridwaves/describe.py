"""What ``gridwaves check`` prints: the resolved case and the quantities derived from it."""

from __future__ import annotations

import math

from .case import solitary_celerity
from .case_checks import case_warnings
from .geometry import water_volume_estimate
from .waves import load_waves


def regime_notes(wave):
    """The seed paper's guidance on a wave's parameters (section 3.2 and 4.2), as warnings."""
    notes = []
    c = abs(wave.celerity)
    if wave.height > 0.5:
        notes.append("H > 0.5 m: the paper's SPH runs exploded above this height")
    if c > 100.0:
        notes.append("c > 100 m/s (the paper's omega > 0.1): unrealistically fast")
    if wave.lambda_x * wave.celerity < 0:
        notes.append("lambda_x and the celerity have opposite signs: the push opposes the crest's travel")
    return notes


def wave_kind(wave):
    """The paper's reading of a celerity at d = 0.2 m (section 3.2), scaled by sqrt(d / 0.2)."""
    c = abs(wave.celerity) / math.sqrt(wave.depth / 0.2)
    if c <= 2.0:
        return "plunging breaker"
    if c <= 3.0:
        return "surging breaker"
    return "swell / choppy"


def describe_case(case) -> str:
    spec = case.spec
    dom = spec.domain
    nx, ny, nz = dom.shape
    lines = [f"case {case.path}: {spec.title or case.name}"]
    size = f"{dom.length} x {dom.height} m" if dom.dimensions == 2 else f"{dom.length} x {dom.width} x {dom.height} m"
    cells = nx * nz if dom.dimensions == 2 else nx * ny * nz
    grid = f"{nx} x {nz}" if dom.dimensions == 2 else f"{nx} x {ny} x {nz}"
    lines.append(f"  domain      {dom.dimensions}D, {size}, cells {grid} = {cells:,} of {dom.cell_size} m")
    volume = water_volume_estimate(case)
    unit = "m^2" if dom.dimensions == 2 else "m^3"
    ppc = case.particles_per_cell
    fluid_cells = volume / dom.cell_size**dom.dimensions
    lines.append(f"  water       level {spec.water.level} m, volume {volume:.4g} {unit} ({fluid_cells:,.0f} cells)")
    spacing = case.sph_spacing
    lines.append(
        f"  particles   grid: about {fluid_cells * ppc:,.0f} FLIP particles ({ppc} per cell); "
        f"sph: about {volume / spacing**dom.dimensions:,.0f} at spacing {spacing} m"
    )
    lines.append(f"  memory      grid: about {_grid_memory(case) / 2**30:.3g} GiB on the device")
    lines.append(f"  solids      bed profile {len(spec.bed.profile)} point(s), {len(spec.block)} block(s), "
                 f"{len(spec.sponge)} sponge(s)")  # fmt: skip
    lines.append(f"  time        {spec.time.duration} s, CFL {spec.time.cfl}, max dt {spec.time.max_dt} s; "
                 f"frames every {spec.output.interval} s, {len(spec.output.gauges)} gauge(s)")  # fmt: skip
    for o in spec.outputs:
        where = "region" if o.region else f"slice {o.slice.axis[0]} = {o.slice.axis[1]} m" if o.slice else "whole tank"
        lines.append(f"  output      <out stem>_{o.name}.nc: {', '.join(o.fields)} every {o.interval} s, {where}"
                     + (", time means" if o.average else ""))  # fmt: skip
    from .solvers import backend_notes

    lines += [f"  {note}" for note in backend_notes(case)]
    for w in load_waves(case):
        tb = w.breaking_time()
        lines.append(f"  wave {w.name}")
        lines.append(f"    H {w.height} m, d {w.depth:.4g} m, c {w.celerity:.4g} m/s "
                     f"(solitary sqrt(g (d + H)) = {solitary_celerity(w.gravity, w.depth, w.height):.4g} m/s)")  # fmt: skip
        lines.append(f"    lambda_x {w.lambda_x}, lambda_z {w.lambda_z}, direction {w.direction} deg, "
                     f"origin {tuple(w.origin)}, starts at {w.start_time} s")  # fmt: skip
        lines.append(f"    A = sqrt(3H/4d^3) = {w.shape_factor:.4g} 1/m; peak a_x {w.peak_ax:.4g} m/s^2 "
                     f"at dz = asinh(1)/A = {math.asinh(1.0) / w.shape_factor:.4g} m; peak a_z {w.peak_az:.4g} m/s^2")  # fmt: skip
        brk = "never" if not math.isfinite(tb) else f"x_break {w.x_break:.4g} m at t = {tb:.4g} s"
        lines.append(f"    shoals at x' = {w.x_shoal} m, breaks: {brk}; paper's class: {wave_kind(w)}")
        if math.isfinite(w.crest_width):
            lines.append(f"    crest width {w.crest_width} m with {w.crest_edge:.3g} m tapers")
        for name, curve in w.curves.items():
            lines.append(f"    time curve {name}: {list(curve)}")
        for note in regime_notes(w):
            lines.append(f"    warning: {note}")
    lines += [f"  warning: {note}" for note in case_warnings(case)]
    return "\n".join(lines)


def _grid_memory(case):
    from .grid import estimate_memory

    return estimate_memory(case)
