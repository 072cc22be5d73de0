"""Constraint rows on control points from a run's state, and the final projection."""
