"""The ``gridwaves`` logger: every status line of the library and the command line.

Library code logs through ``logging.getLogger("gridwaves")`` (``LOG``) and never prints;
an application embedding gridwaves configures that logger as it likes. The command line
calls ``configure`` once per invocation: INFO and DEBUG lines go to standard output,
warnings and errors to standard error, each prefixed ``gridwaves: `` as before.
``--quiet`` keeps warnings and errors only, ``--verbose`` adds DEBUG lines.
"""

from __future__ import annotations

import logging
import sys

LOG = logging.getLogger("gridwaves")

LEVELS = {"quiet": logging.WARNING, "normal": logging.INFO, "verbose": logging.DEBUG}


class _ConsoleHandler(logging.Handler):
    """Writes to the ``sys.stdout`` / ``sys.stderr`` of the moment of each record, so a
    redirected stream (pytest's capture, a notebook) gets the lines."""

    def emit(self, record):
        try:
            stream = sys.stderr if record.levelno >= logging.WARNING else sys.stdout
            stream.write(self.format(record) + "\n")
            stream.flush()
        except Exception:  # logging must never take the run down
            self.handleError(record)


def configure(verbosity="normal"):
    """Send the ``gridwaves`` logger's records to the console at the level of ``verbosity``.

    Args:
        verbosity: "quiet", "normal" or "verbose".

    Returns:
        The logger.
    """
    for handler in [h for h in LOG.handlers if isinstance(h, _ConsoleHandler)]:
        LOG.removeHandler(handler)
    handler = _ConsoleHandler()
    handler.setFormatter(logging.Formatter("gridwaves: %(message)s"))
    LOG.addHandler(handler)
    LOG.setLevel(LEVELS[verbosity])
    LOG.propagate = False  # the console handler is the one place these lines appear
    return LOG
