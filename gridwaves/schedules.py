"""When a callback runs: every N steps, every T seconds of simulated time, or every N frames.

A schedule is asked after every step whether it is due. Time schedules also say when
they are next due, and the simulation shortens steps to land on those times exactly,
as it does for output frames (so a callback every 0.1 s sees t = 0.1, 0.2, ...). Every
schedule is due at the start of a simulation (step 0, t = 0, frame 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import UserError


def tolerance(t):
    """How close two simulated times (s) must be to count as the same time."""
    return 1e-9 * max(1.0, abs(t))


@dataclass(frozen=True)
class _Every:
    """Due at every ``n``-th of something counted (steps, frames); lands no steps."""

    n: int = 1
    unit = ""

    def __post_init__(self):
        if isinstance(self.n, bool) or not (isinstance(self.n, int) and self.n >= 1):
            raise UserError(f"every {self.n!r} {self.unit}: give a whole number of {self.unit} >= 1")

    def next_time(self, t):
        return math.inf


class Steps(_Every):
    """Due after every ``n``-th step (step_index a multiple of n)."""

    unit = "steps"

    def due(self, sim, previous_time):
        return sim.step_index % self.n == 0


@dataclass(frozen=True)
class Seconds:
    """Due at every multiple of ``interval`` seconds of simulated time; steps land on them."""

    interval: float

    def __post_init__(self):
        if not (self.interval > 0 and math.isfinite(self.interval)):
            raise UserError(f"every {self.interval!r} s: give a positive, finite interval")

    def due(self, sim, previous_time):
        # a multiple of the interval in (previous_time, time], both ends within the tolerance
        t = sim.time
        k = math.floor((t + tolerance(t)) / self.interval)
        return k * self.interval > previous_time + tolerance(previous_time)

    def next_time(self, t):
        """The first multiple of the interval after t (s)."""
        k = math.floor((t + tolerance(t)) / self.interval) + 1
        return k * self.interval


class Frames(_Every):
    """Due at every ``n``-th frame of the simulation's frame clock (the case's output.interval),
    whose own times land the steps."""

    unit = "frames"

    def due(self, sim, previous_time):
        return sim.at_frame and sim.frame_index % self.n == 0


def as_schedule(every):
    """A schedule from what ``Simulation.add_callback(every=...)`` accepts.

    Args:
        every: "step", "frame", an int (steps), a float (seconds of simulated time), or a
            ``Steps``, ``Seconds`` or ``Frames``.

    Raises:
        UserError: anything else, naming what is accepted.
    """
    if isinstance(every, (Steps, Seconds, Frames)):
        return every
    if every == "step":
        return Steps(1)
    if every == "frame":
        return Frames(1)
    if isinstance(every, bool):
        pass
    elif isinstance(every, int):
        return Steps(every)
    elif isinstance(every, float):
        return Seconds(every)
    raise UserError(f"every={every!r}: give 'step', 'frame', a number of steps (int), seconds of simulated "
                     "time (float), or gridwaves.schedules.Steps/Seconds/Frames")
