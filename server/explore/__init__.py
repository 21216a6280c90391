"""The pure exploration engine: grids, ray traversal, CSQMI, planning and baselines.

Numpy arrays and frozen dataclasses in and out, numba inside; no web, database,
viewer or file I/O (tests/explore/test_purity.py enforces it).
"""
