"""Measures of a curve and a run: metrics, fairness bound, tube, acceptance, validation."""
