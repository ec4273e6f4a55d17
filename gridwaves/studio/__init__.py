"""``gridwaves studio``: the seed paper's interactive wave editor, in the browser, on a live run.

- ``session``: the run itself, in its own thread: play, pause, one frame, restart, wave
  edits checked by the case schema, export of the replay case, recording to NetCDF;
- ``scene``: the tank and the water drawn into a viser scene;
- ``panels``: the controls of each wave, built from the case schema;
- ``app``: the viser server, the page's controls and the view thread.

docs/studio.md describes the page.
"""
