"""Each input curve as a clamped cubic B-spline: the fit, and the noisy-input estimate."""
