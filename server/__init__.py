"""Vantage: multi-robot exploration for RGB-D panoramas with angle-enhanced occupancy grids."""

__version__ = "0.1.0"
