"""Studies over runs: Monte Carlo campaigns and the navigation consistency check."""
