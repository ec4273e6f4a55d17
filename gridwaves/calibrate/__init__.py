"""``gridwaves calibrate``: wave parameters whose runs meet targets (docs/calibrate.md).

- ``targets``: the ``--target`` texts, parsed and checked against the case;
- ``limits``: targets no setting reaches, refused before any run, with their bound;
- ``parameters``: which wave parameter each target moves, its bounds, setting it;
- ``first_guess``: a start from a response-map sweep's summary (``--from``);
- ``search``: the bounded search (Brent's method, least squares, a breaker scan);
- ``runs``: the short runs, as sweep members, here or on dask workers;
- ``commands``: the command itself.
"""
