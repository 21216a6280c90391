"""Vantage: multi-robot exploration for RGB-D panoramas with angle-enhanced occupancy grids."""

from server import numba_cache  # noqa: F401  (locks numba's kernel cache across processes)

__version__ = "0.1.0"
