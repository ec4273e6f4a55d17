"""Errors a user can cause, and the exit status each one maps to.

The command line catches these and prints their message alone (no traceback):
``UserError`` exits with 2, ``SimulationUnstable`` with 3. Anything else is a bug
in gridwaves and exits with 1.
"""

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_UNSTABLE = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 128 + 13  # as a process ended by SIGPIPE reports it


class UserError(Exception):
    """Bad input: a case file, a command-line value, a path. Exit status 2."""

    exit_status = EXIT_BAD_INPUT


class OutputError(UserError):
    """Writing the output file failed; the run stops with the frames it wrote (exit status 2).

    ``checkpoint`` is the checkpoint the time loop saved to resume from, or None.
    """

    checkpoint = None


class NotAvailable(Exception):
    """A feature that this installation cannot run (exit status 1)."""

    exit_status = EXIT_INTERNAL


class SimulationUnstable(Exception):
    """The solver state went bad (NaN/Inf, runaway speed, lost particles). Exit status 3.

    Args:
        cause: what went wrong, in words.
        time: simulated time of the failed step (s).
        step: index of the failed step.
        location: (x, y, z) where it was found, in m, or None.
    """

    exit_status = EXIT_UNSTABLE

    def __init__(self, cause, time, step, location=None):
        self.cause = cause
        self.time = time
        self.step = step
        self.location = location
        where = ""
        if location is not None:
            where = " at (x, y, z) = (" + ", ".join(f"{c:.4g}" for c in location) + ") m"
        super().__init__(f"simulation unstable at t = {time:.6g} s, step {step}{where}: {cause}")
