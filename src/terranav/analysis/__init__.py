"""Accuracy and consistency: comparison with a reference (METRICS.md), NEES/NIS verdicts,
figures and the HTML report."""
