"""Benchmarks behind `vantage bench`: each measures a target as a ratio taken in one run."""
