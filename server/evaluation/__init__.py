"""Evaluation: coverage and the paper's image-quality metric."""
