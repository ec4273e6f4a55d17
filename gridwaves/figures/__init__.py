"""Figures drawn with matplotlib (off-screen): forcing, previews, charts."""

import matplotlib

matplotlib.use("Agg")
