"""Each free-form input curve as a clamped B-spline within a tolerance, noisy inputs too."""
